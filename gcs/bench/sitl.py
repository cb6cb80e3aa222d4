"""``gcs bench sitl``: fleet files flown on real ArduCopter, ArduRover and PX4 SIH SITL, each
beside its ``--mock`` prediction (the same file without its wind, which real SITL does not get).

``launch_fleet`` starts one autopilot per UAV of a fleet file (and an ArduRover motorboat where
``usv.endpoint`` is set), each with its home at the UAV's ``start`` in the file's frame, and gives
back the file with every endpoint pointing at its instance. ``BoatDriver`` drives the boat at the
file's ``usv.velocity`` through its second client port, as a boat's own crew or autopilot mission
would. ``fly`` runs ``gcs run`` on the result; ``Fault``s happen on the way (an autopilot killed
and restarted, a link cut and restored through ``LinkCutter``).
"""

from __future__ import annotations

import contextlib
import copy
import json
import os
import selectors
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from gcs.bench.sitl_processes import (
    REPO,
    SitlProcess,
    SitlProcesses,
    ardupilot_port,
    home_of,
    port_free,
    px4_ports,
)
from gcs.geodesy import LocalFrame

PX4_FIRST_INSTANCE = 0
ARDUPILOT_FIRST_INSTANCE = 0
BOAT_INSTANCE = 30  # TCP 6060: well away from the copters'
BOAT_SYSID = 250


def free_udp_port(start: int) -> int:
    """The first UDP port from ``start`` up that nobody holds."""
    port = start
    while not port_free(port, socket.SOCK_DGRAM):
        port += 1
    return port


def _origin(data: dict[str, Any]) -> LocalFrame:
    origin = data.get("origin") or {}
    return LocalFrame(float(origin["lat"]), float(origin["lon"]), float(origin.get("alt", 0.0)))


def launch_fleet(
    data: dict[str, Any], processes: SitlProcesses, px4_port: int | None = None
) -> tuple[dict[str, Any], dict[str, SitlProcess]]:
    """Start an autopilot for every UAV of ``data`` (a fleet file's mapping) and the boat where
    ``usv.endpoint`` is set; the file rewritten onto them, and each id's process."""
    flown = copy.deepcopy(data)
    frame = _origin(flown)
    defaults = flown.get("uav_defaults") or {}
    started: dict[str, SitlProcess] = {}
    copter, px4 = ARDUPILOT_FIRST_INSTANCE, PX4_FIRST_INSTANCE
    px4_port = px4_port if px4_port is not None else free_udp_port(24550)
    for uav in flown["uavs"]:
        east, north = (float(v) for v in uav["start"][:2])
        lat, lon, alt = home_of(frame, east, north)
        kind = uav.get("autopilot") or defaults.get("autopilot", "ardupilot")
        if kind == "px4":
            while not all(port_free(p, socket.SOCK_DGRAM) for p in px4_ports(px4)):
                px4 += 1
            process = processes.px4(px4, lat, lon, px4_port)
            px4 += 1
        else:
            while not port_free(ardupilot_port(copter)):
                copter += 1
            process = processes.ardupilot("arducopter", copter, copter + 1, (lat, lon, alt, 0.0))
            copter += 1
        uav["endpoint"], uav["sysid"] = process.endpoint, process.sysid
        started[uav["id"]] = process
    usv = flown.get("usv") or {}
    if usv.get("endpoint"):
        lat, lon, alt = home_of(frame, *(float(v) for v in usv.get("start", (0.0, 0.0))[:2]))
        boat = BOAT_INSTANCE
        while not (port_free(ardupilot_port(boat)) and port_free(ardupilot_port(boat, 2))):
            boat += 1
        sysid = int(usv.get("sysid", BOAT_SYSID))
        started["usv"] = processes.ardupilot("ardurover", boat, sysid, (lat, lon, alt, 0.0), second_client=True)
        usv["endpoint"], usv["sysid"] = started["usv"].endpoint, sysid
    return flown, started


class LinkCutter:
    """A relay between gcs and an autopilot that can go silent: a link lost and found again.

    ``udp``: the autopilots send to ``listen`` (point their GCS port at it); each sender gets its
    own socket towards gcs at ``to`` (so that gcs still tells them apart by address), and what
    gcs sends back goes to that sender. ``tcp``: gcs connects to ``listen``, the relay to ``to``.
    While ``cut``, nothing passes either way (bytes are dropped: a radio out of range, not a
    closed socket). ``tap``, if given, sees every datagram or chunk from the autopilots.
    """

    def __init__(self, kind: str, listen: int, to: int, tap: Callable[[bytes], None] | None = None) -> None:
        if kind not in ("udp", "tcp"):
            raise ValueError(f"a relay is udp or tcp, not {kind!r}")
        self.kind, self.listen, self.to, self.tap = kind, listen, to, tap
        self.cut = False
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run_udp if kind == "udp" else self._run_tcp, daemon=True)
        self._ready = threading.Event()

    def __enter__(self) -> LinkCutter:
        self._thread.start()
        self._ready.wait(5.0)
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join(5.0)

    def _run_udp(self) -> None:
        front = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        front.bind(("127.0.0.1", self.listen))
        front.setblocking(False)
        towards: dict[tuple[str, int], socket.socket] = {}  # autopilot address -> its socket to gcs
        back_of: dict[socket.socket, tuple[str, int]] = {}
        sel = selectors.DefaultSelector()
        sel.register(front, selectors.EVENT_READ)
        self._ready.set()
        try:
            for sock in self._readable(sel):
                with contextlib.suppress(BlockingIOError, ConnectionRefusedError):
                    data, source = sock.recvfrom(65536)
                    if sock is front:
                        if source not in towards:
                            out = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                            out.bind(("127.0.0.1", 0))
                            out.setblocking(False)
                            towards[source], back_of[out] = out, source
                            sel.register(out, selectors.EVENT_READ)
                        if self.tap is not None:
                            self.tap(data)
                        if not self.cut:
                            towards[source].sendto(data, ("127.0.0.1", self.to))
                    elif not self.cut:
                        front.sendto(data, back_of[sock])
        finally:
            for sock in [front, *towards.values()]:
                sock.close()

    def _run_tcp(self) -> None:
        server = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        server.bind(("127.0.0.1", self.listen))
        server.listen(1)
        server.setblocking(False)
        sel = selectors.DefaultSelector()
        sel.register(server, selectors.EVENT_READ)
        pair: dict[socket.socket, socket.socket] = {}
        upstreams: set[socket.socket] = set()  # the relay's connections to the autopilot
        self._ready.set()
        try:
            for sock in self._readable(sel):
                if sock is server:
                    client, _ = server.accept()
                    upstream = socket.create_connection(("127.0.0.1", self.to), timeout=5.0)
                    for s in (client, upstream):
                        s.setblocking(False)
                        sel.register(s, selectors.EVENT_READ)
                    pair[client], pair[upstream] = upstream, client
                    upstreams.add(upstream)
                    continue
                if sock not in pair:  # closed with its pair earlier in this batch
                    continue
                try:
                    data = sock.recv(65536)
                except OSError:  # would block, reset: the next select says
                    continue
                if not data:  # one side closed: close both; gcs reconnects
                    other = pair.pop(sock)
                    pair.pop(other, None)
                    for s in (sock, other):
                        upstreams.discard(s)
                        sel.unregister(s)
                        s.close()
                    continue
                if self.tap is not None and sock in upstreams:
                    self.tap(data)
                if not self.cut:
                    with contextlib.suppress(BlockingIOError, ConnectionError):
                        pair[sock].sendall(data)
        finally:
            for s in [server, *pair]:
                s.close()

    def _readable(self, sel: selectors.BaseSelector) -> Iterator[socket.socket]:
        """The sockets with something to read, as they come, until the relay is stopped."""
        while not self._stop.is_set():
            for key, _ in sel.select(0.1):
                sock = key.fileobj
                assert isinstance(sock, socket.socket)
                yield sock


class BoatDriver:
    """Drives an ArduRover boat at a constant velocity (east, north m/s) through its second
    client port: GUIDED, armed, then velocity setpoints twice a second, from a thread (its
    crew, or its own mission, in the field). ``state`` says where it got to."""

    def __init__(self, port: int, sysid: int, velocity: tuple[float, float]) -> None:
        self.port, self.sysid, self.velocity = port, sysid, velocity
        self.state = "connecting"
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def __enter__(self) -> BoatDriver:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join(5.0)

    def _run(self) -> None:
        from pymavlink import mavutil

        link = None
        while link is None and not self._stop.is_set():
            try:  # its port listens once the instance has started (pymavlink would retry noisily)
                socket.create_connection(("127.0.0.1", self.port), timeout=1.0).close()
                link = mavutil.mavlink_connection(f"tcp:127.0.0.1:{self.port}", source_system=254, source_component=191)
            except OSError:
                self._stop.wait(1.0)
        if link is None:
            return
        mav, modes = link.mav, mavutil.mode_mapping_byname(mavutil.mavlink.MAV_TYPE_SURFACE_BOAT)
        next_try = 0.0
        while not self._stop.is_set():
            with contextlib.suppress(Exception):
                while link.recv_match(blocking=False) is not None:
                    pass
            now = time.monotonic()
            if not link.motors_armed() and now >= next_try:
                next_try = now + 2.0  # GUIDED, then arm, until the EKF lets it (about 40 s)
                mav.command_long_send(self.sysid, 1, 176, 0, 1, modes["GUIDED"], 0, 0, 0, 0, 0)
                mav.command_long_send(self.sysid, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
                self.state = "arming"
            elif link.motors_armed():
                self.state = "driving"
                east, north = self.velocity
                mav.set_position_target_local_ned_send(
                    0, self.sysid, 1, 1, 0x0DC7, 0, 0, 0, north, east, 0, 0, 0, 0, 0, 0
                )
            self._stop.wait(0.5)
        link.close()


@dataclass(frozen=True)
class SitlFlight:
    """A bench flight: a fleet file, the changes made to it, and the faults on the way."""

    name: str
    fleet: str  # relative to the repository
    boat: bool = False  # an ArduRover motorboat as the USV, driven at usv.velocity
    restart: tuple[str, float, float] | None = None  # (uav, mission s it is killed at, s until restarted)


FLIGHTS = (
    SitlFlight("arducopter x4", "examples/fleet-ardupilot-sitl.yaml"),
    SitlFlight("px4 x4", "examples/fleet-px4-sitl.yaml"),
    SitlFlight("arducopter x4 + ardurover boat", "examples/fleet-ardupilot-sitl.yaml", boat=True),
    SitlFlight("arducopter x4, uav1 restarted", "examples/fleet-ardupilot-sitl.yaml", restart=("uav1", 35.0, 10.0)),
)
PHASES = ("leave", "landed", "charged", "launch", "rejoin")


def _load(flight: SitlFlight) -> dict[str, Any]:
    data = yaml.safe_load((REPO / flight.fleet).read_text())
    if flight.boat:
        data.setdefault("usv", {})["endpoint"] = "tcp:127.0.0.1:6060"  # replaced by launch_fleet
    return data


def _gcs_run(path: Path, out: Path, extra: list[str], timeout_s: float) -> tuple[int, dict[str, Any] | None, Path]:
    """``gcs run`` as a user runs it; its exit code, its summary (None: none written)."""
    summary, log = out / "summary.json", out / "gcs.log"
    argv = [sys.executable, "-m", "gcs.cli", "run", "--fleet", str(path), "--summary", str(summary)]
    env = dict(os.environ, RERUN_ANALYTICS="0")
    with open(log, "w") as stdout:
        try:
            code = subprocess.call(
                [*argv, "--rrd", str(out / "run.rrd"), *extra], stdout=stdout, stderr=subprocess.STDOUT,
                env=env, timeout=timeout_s,
            )  # fmt: skip
        except subprocess.TimeoutExpired:
            code = -1
    return code, (json.loads(summary.read_text()) if summary.exists() else None), log


def _figures(code: int, summary: dict[str, Any] | None) -> dict[str, Any]:
    if summary is None:
        return {"exit": code, "settled_rms_m": None}
    events = summary.get("events", [])
    counts = {kind: sum(1 for e in events if e["kind"] == kind) for kind in (*PHASES, "separation_breach", "lost")}
    return {
        "exit": code,
        "settled_rms_m": summary["tracking_error_m"]["settled_rms"],
        "settled_max_m": summary["tracking_error_m"]["settled_max"],
        **counts,
    }


def fly_flight(flight: SitlFlight, binaries: Any, out: Path) -> dict[str, Any]:
    """One bench flight on real SITL, then its ``--mock`` prediction (no fleet-file wind)."""
    data = _load(flight)
    duration = float(data.get("run", {}).get("duration", 100.0))
    real_dir, mock_dir = out / "real", out / "mock"
    for d in (real_dir, mock_dir):
        d.mkdir(parents=True, exist_ok=True)
    with SitlProcesses(binaries, root=out / "sitl") as procs:
        flown, started = launch_fleet(data, procs)
        path = real_dir / "fleet.yaml"
        path.write_text(yaml.safe_dump(flown))
        driver = contextlib.nullcontext()
        if "usv" in started:
            boat, velocity = started["usv"], data.get("usv", {}).get("velocity", [0.0, 0.0])
            driver = BoatDriver(ardupilot_port(boat.instance, 2), boat.sysid, (float(velocity[0]), float(velocity[1])))
        with driver:
            result: dict[str, Any] = {}

            def real_run() -> None:
                code, summary, log = _gcs_run(path, real_dir, [], duration + 400.0)
                result.update(code=code, summary=summary, log=log)

            runner = threading.Thread(target=real_run)
            runner.start()
            if flight.restart is not None:
                fleet_size = len(flown["uavs"])
                _restart_during(flight.restart, started, procs, real_dir / "gcs.log", runner, fleet_size)
            runner.join()
    mock_path = mock_dir / "fleet.yaml"
    mock_path.write_text(yaml.safe_dump(data))
    mock = _gcs_run(mock_path, mock_dir, ["--mock", "--set", "disturbance.amplitude=0"], duration * 5 + 120)
    real_figures, mock_figures = _figures(result["code"], result["summary"]), _figures(mock[0], mock[1])
    ratio = None  # a fault flight's prediction has no fault in it: not comparable
    if flight.restart is None and real_figures["settled_rms_m"] and mock_figures["settled_rms_m"]:
        ratio = real_figures["settled_rms_m"] / mock_figures["settled_rms_m"]
    return {"flight": flight.name, "fleet": flight.fleet, "real": real_figures, "mock": mock_figures, "ratio": ratio}


def _restart_during(
    restart: tuple[str, float, float],
    started: dict[str, SitlProcess],
    procs: SitlProcesses,
    log: Path,
    runner: threading.Thread,
    fleet_size: int,
) -> None:
    """Kill one autopilot ``at`` s into the mission and start it again ``after`` s later. The
    mission starts once every UAV is up: read off gcs's output (a "flying (MODE)" line each)."""
    uav, at, after = restart
    begun = None
    while runner.is_alive() and begun is None:
        with contextlib.suppress(OSError):
            if log.read_text().count(": flying (") >= fleet_size:
                begun = time.monotonic()
        time.sleep(0.5)
    if begun is None:
        return
    time.sleep(max(0.0, begun + at - time.monotonic()))
    started[uav].stop(kill=True)
    time.sleep(after)
    procs.restart(started[uav])


def _table(rows: list[dict[str, Any]]) -> str:
    def cell(v: Any) -> str:
        return "-" if v is None else f"{v:.2f}" if isinstance(v, float) else str(v)

    head = (
        "| flight | real settled rms | --mock settled rms | ratio"
        " | real phases (leave/landed/charged/launch/rejoin) | breaches | exit |"
    )
    lines = [head, "|" + "---|" * 7]
    for r in rows:
        real = r["real"]
        phases = "/".join(cell(real.get(k)) for k in PHASES)
        lines.append(
            f"| {r['flight']} | {cell(real['settled_rms_m'])} m | {cell(r['mock']['settled_rms_m'])} m | "
            f"{cell(r['ratio'])} | {phases} | {cell(real.get('separation_breach'))} | {real['exit']} |"
        )
    return "\n".join(lines)


def bench_sitl(names: list[str], json_path: Path | None, keep: Path | None) -> int:
    """``gcs bench sitl``: each flight on real SITL beside its --mock prediction; a table, JSON."""
    import tempfile

    from gcs.bench.sitl_processes import find_sitl

    binaries, why = find_sitl()
    if binaries is None:
        print(f"gcs bench sitl: {why}", file=sys.stderr)
        return 2
    chosen = [f for f in FLIGHTS if not names or f.name in names]
    unknown = sorted(set(names) - {f.name for f in FLIGHTS})
    if unknown:
        print(f"gcs bench sitl: no flight {unknown[0]!r}; known: {', '.join(f.name for f in FLIGHTS)}", file=sys.stderr)
        return 2
    root = keep if keep is not None else Path(tempfile.mkdtemp(prefix="gcs-bench-sitl-"))
    rows = []
    for k, flight in enumerate(chosen):
        print(f"[{k + 1}/{len(chosen)}] {flight.name}: {flight.fleet} on real SITL, then --mock", flush=True)
        rows.append(fly_flight(flight, binaries, root / f"flight-{k}"))
        print(_table(rows[-1:]).splitlines()[-1], flush=True)
    print(_table(rows))
    if json_path is not None:
        json_path.write_text(json.dumps({"flights": rows}, indent=2))
    return 0 if all(r["real"]["exit"] == 0 for r in rows) else 1
