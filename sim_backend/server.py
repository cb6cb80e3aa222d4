"""``gcs sim``: serve every endpoint of a fleet (``SimSpec``) with MAVLink mock vehicles.

Each endpoint is the other side of what gcs opens: where gcs listens (``udpin:H:P``) the mock
vehicles send to H:P; where gcs sends (``udpout:H:P``) they listen on H:P; where gcs connects
(``tcp:H:P``) they accept. Vehicles that share an endpoint share its socket, as PX4 instances
share a GCS port, and are told apart by system id. One process hosts them all: sockets through
a selector, the plant integrated for all vehicles at once, telemetry sent when it is due.
"""

from __future__ import annotations

import errno
import math
import selectors
import socket
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.battery.energy import PowerModel
from gcs.battery.pads import ChargeModel
from gcs.geodesy import LocalFrame
from sim_backend.autopilots import Readiness, SimAutopilot
from sim_backend.battery import Battery
from sim_backend.boat import ChargingPads
from sim_backend.disturbance import RotatingWind
from sim_backend.faults import FaultEvent, Faults, FaultyLink
from sim_backend.personalities import ArduBoatSim, ArduCopterSim, Px4Sim
from sim_backend.plant import Law, VehiclePlant
from sim_backend.profiles import IDEAL
from sim_backend.spec import SimBoat, SimSpec

ABOARD_RADIUS_M = 5.0  # a UAV that lands this close to the boat's centre has landed on it


@dataclass
class Endpoint:
    """The mock side of one fleet-file endpoint."""

    url: str
    sock: socket.socket
    peer: tuple[str, int] | None  # where to send (None: to whoever last wrote to us)
    listener: socket.socket | None = None  # TCP: the listening socket until gcs connects
    parser: Any = field(default_factory=lambda: _parser())
    vehicles: dict[int, SimAutopilot] = field(default_factory=dict)
    tcp: bool = False
    received: int = 0
    sent: int = 0
    refused: int = 0  # messages dropped for their signature (unsigned, or another key's)
    closed_until: float | None = None  # TCP: the port is closed (the instance restarting) until then
    connections: int = 0  # TCP connections accepted
    claim: socket.socket | None = None  # udpin: held while this process serves the endpoint
    inbound: FaultyLink | None = None  # injected faults on what gcs sends ...
    outbound: FaultyLink | None = None  # ... and on what the vehicles send

    def write(self, data: bytes) -> None:
        try:
            if self.tcp:
                self.sock.sendall(data)
            elif self.peer is not None:
                self.sock.sendto(data, self.peer)
            self.sent += 1
        except OSError:
            pass  # nobody listening (yet): telemetry is simply lost, as over a radio


def _parser(key: bytes | None = None) -> mavlink.MAVLink:
    parser = mavlink.MAVLink(None)
    parser.robust_parsing = True
    if key is not None:  # MAVLink 2 signing: what is unsigned or signed otherwise is refused
        parser.signing.secret_key = key
        parser.signing.timestamp = signing_timestamp()
        parser.signing.allow_unsigned_callback = lambda _mav, _message_id: False
    return parser


def signing_timestamp() -> int:
    """MAVLink 2 signing's clock: 10 us units since 2015-01-01."""
    return int(max(0.0, time.time() - 1_420_070_400) * 100_000)


def _host_port(text: str) -> tuple[str, int]:
    host, _, port = text.rpartition(":")
    return host or "127.0.0.1", int(port)


def _claim(url: str) -> socket.socket | None:
    """Hold ``url`` for this process, so that a second ``gcs sim`` on it fails at start.

    Where gcs listens the mock sends from an ephemeral port, so no bind would collide: a
    leftover sim would fly a second set of vehicles with the same system ids into gcs's port.
    A Linux abstract socket named after the endpoint is the lock (freed when the process dies,
    however it dies); elsewhere there is none.
    """
    if not sys.platform.startswith("linux"):
        return None
    lock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    try:
        lock.bind(f"\0gcs-sim {url}")
    except OSError:
        lock.close()
        raise OSError(errno.EADDRINUSE, f"another gcs sim serves {url} already") from None
    return lock


def open_endpoint(url: str) -> Endpoint:
    """The mock side of a gcs connection string. OSError: the port, or the endpoint, is taken."""
    scheme, _, rest = url.partition(":")
    if scheme in ("udpin", "udp"):  # gcs listens: send to it from an ephemeral port
        claim = _claim(url)
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.bind(("127.0.0.1" if _host_port(rest)[0] in ("127.0.0.1", "localhost", "0.0.0.0") else "", 0))
        sock.setblocking(False)
        host, port = _host_port(rest)
        return Endpoint(url, sock, ("127.0.0.1" if host in ("0.0.0.0", "") else host, port), claim=claim)
    if scheme == "udpout":  # gcs sends to us: listen there (exclusively), answer whoever wrote
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.bind(_host_port(rest))
        sock.setblocking(False)
        return Endpoint(url, sock, None)
    if scheme in ("tcp", "tcpout"):  # gcs connects: accept
        listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        listener.bind(_host_port(rest))
        listener.listen(1)
        listener.setblocking(False)
        return Endpoint(url, listener, None, listener=listener, tcp=True)
    raise ValueError(f"{url!r}: the mock vehicles serve udpin:, udpout: and tcp: endpoints")


class SimFleet:
    """Every mock vehicle of a fleet file, their sockets, and the loop that runs them."""

    def __init__(
        self,
        spec: SimSpec,
        fast: bool = False,
        clock: Callable[[], float] = time.monotonic,
        faults: Faults | None = None,
    ) -> None:
        """``faults``: what to inject (None: the spec's). ValueError: faults naming an endpoint or
        a UAV the fleet does not have; OSError: a port is taken."""
        faults = faults if faults is not None else spec.faults
        self.signing_key = spec.signing_key  # the fleet file's, as gcs uses it
        self.clock = clock
        self.frame = LocalFrame(*spec.origin)
        fast = fast or spec.fast
        ready = spec.readiness
        readiness = Readiness(
            heartbeat_s=min(ready.heartbeat_s, 0.2) if fast else ready.heartbeat_s,
            arming_s=min(ready.arming_s, 0.5) if fast else ready.arming_s,
            gps_s=min(ready.gps_s, 1.0) if fast else ready.gps_s,
        )
        starts = [[*uav.start, 0.0] for uav in spec.uavs]
        if spec.boat is not None:
            starts.append([*spec.boat.start, 0.0])
        self.plant = VehiclePlant(
            np.array(starts, dtype=float).reshape(-1, 3),
            [uav.profile for uav in spec.uavs] + ([IDEAL] if spec.boat is not None else []),  # the boat cruises
            wind=RotatingWind(*spec.wind),
            physics_hz=spec.physics_hz,
        )
        self.physics_dt = 1.0 / spec.physics_hz
        self.endpoints: dict[str, Endpoint] = {}
        self.vehicles: list[SimAutopilot] = []
        self.by_uav: dict[str, SimAutopilot] = {}
        self.started = started = clock()
        self._add_uavs(spec, readiness, started)
        self.boat: SimAutopilot | None = None
        if spec.boat is not None:
            self._add_boat(spec.boat, len(spec.uavs), readiness, started)
        self.pads = ChargingPads(spec.pads)
        self._add_faults(faults or Faults())
        self.selector = selectors.DefaultSelector()
        for endpoint in self.endpoints.values():
            self.selector.register(endpoint.sock, selectors.EVENT_READ, endpoint)
        self.t_sim = started
        self.steps = 0
        # close_port from another thread (a test's) is done by the sim's own, between two steps:
        # the socket must not be closed under its select or recv.
        self._requests: list[tuple[str, float, threading.Event]] = []
        self._running = False
        for endpoint in self.endpoints.values():  # with signing on, what comes in is checked
            endpoint.parser = _parser(self.signing_key)

    def _add_uavs(self, spec: SimSpec, readiness: Readiness, started: float) -> None:
        """The UAVs served on an endpoint, each on its row of the plant."""
        for index, uav in enumerate(spec.uavs):
            if not uav.endpoint:
                continue
            kind = Px4Sim if uav.autopilot == "px4" else ArduCopterSim
            vehicle = kind(
                uav.sysid,
                index,
                self.plant,
                self.frame,
                Battery(spec.power, spec.charge, soc=uav.soc),
                readiness,
                started,
                guided_timeout_s=spec.guided_timeout_s,
                offboard_loss_s=spec.offboard_loss_s,
            )
            self._endpoint(uav.endpoint).vehicles[vehicle.sysid] = vehicle
            self.vehicles.append(vehicle)
            self.by_uav[uav.id] = vehicle
            self._sign(vehicle)

    def _add_boat(self, boat: SimBoat, row: int, readiness: Readiness, started: float) -> None:
        """The boat (an ArduRover), cruising on the plant's last row."""
        self.plant.cruise[row, :2] = boat.velocity
        self.boat = ArduBoatSim(
            boat.sysid,
            row,
            self.plant,
            self.frame,
            Battery(PowerModel(1000.0, 50.0, 0.0), ChargeModel()),
            readiness,
            started,
        )
        self._endpoint(boat.endpoint).vehicles[self.boat.sysid] = self.boat
        self.vehicles.append(self.boat)
        self._sign(self.boat)

    def _add_faults(self, faults: Faults) -> None:
        """What to inject: checked against the fleet, each link's faults seeded per direction."""
        self.faults = faults
        self._fault_events = sorted(self.faults.events, key=lambda e: e.at)
        self.faults_done: list[tuple[float, FaultEvent]] = []  # (when, what) of every fault applied
        self._floods: list[list[Any]] = []  # statustext_flood under way: [vehicle, encoder, count, per s, began, sent]
        self._check_faults()
        for index, (url, endpoint) in enumerate(self.endpoints.items()):
            link = self.faults.for_endpoint(url)
            if link is not None:
                seed = 2 * (1000 * self.faults.seed + index)  # each direction of each link its own draws
                endpoint.inbound = FaultyLink(link, endpoint.tcp, seed=seed)
                endpoint.outbound = FaultyLink(link, endpoint.tcp, seed=seed + 1)

    def _sign(self, vehicle: SimAutopilot) -> None:
        """With a key, the vehicle signs all it sends (its own link id, as each autopilot has)."""
        if self.signing_key is None:
            return
        signing = vehicle.mav.signing
        signing.secret_key = self.signing_key
        signing.sign_outgoing = True
        signing.link_id = vehicle.sysid & 0xFF
        signing.timestamp = signing_timestamp()

    def _check_faults(self) -> None:
        for link in self.faults.links:
            if link.endpoint != "*" and link.endpoint not in self.endpoints:
                raise ValueError(f"faults: endpoint {link.endpoint!r} is not one of the fleet file's")
        for event in self._fault_events:
            if event.uav is not None and event.uav not in self.by_uav:
                raise ValueError(f"faults: uav {event.uav!r} is not a MAVLink UAV of the fleet file")
            if event.fault == "boat_stop" and self.boat is None:
                raise ValueError("faults: boat_stop, but the fleet file has no MAVLink boat (usv.endpoint)")

    def _apply_faults(self, now: float) -> None:
        """The vehicle faults whose time has come (seconds after the sim started)."""
        while self._fault_events and now - self.started >= self._fault_events[0].at:
            event = self._fault_events.pop(0)
            self.faults_done.append((now, event))
            vehicle = self.by_uav.get(event.uav or "")
            if event.fault == "boat_stop" and self.boat is not None:
                self.plant.cruise[self.boat.row] = 0.0
            elif vehicle is None:
                continue
            elif event.fault == "kill":
                vehicle.kill(now)
            elif event.fault == "restart":
                vehicle.restart(now)
            elif event.fault == "gps_glitch":
                vehicle.gps_glitch = (now + event.for_s, *event.offset_m)
            elif event.fault == "refuse_mode":
                vehicle.refuse_modes_until = now + event.for_s
            elif event.fault == "battery":
                vehicle.battery.soc = event.soc
            elif event.fault == "statustext_flood":
                sender = mavlink.MAVLink(None, srcSystem=vehicle.sysid, srcComponent=event.component)
                if self.signing_key is not None:  # a component of the vehicle: it holds the key too
                    sender.signing.secret_key = self.signing_key
                    sender.signing.sign_outgoing = True
                    sender.signing.link_id = event.component
                    sender.signing.timestamp = signing_timestamp()
                self._floods.append([vehicle, sender, event.count, event.count / event.for_s, now, 0])
        self._flood_due(now)

    def _flood_due(self, now: float) -> None:
        """The STATUSTEXT of each flood under way that are due by now, into its vehicle's outbox."""
        for flood in list(self._floods):
            vehicle, sender, count, per_s, began, sent = flood
            due = min(count, int((now - began) * per_s) + 1)
            for k in range(sent, due):
                text = f"companion: fault {k}".encode()
                vehicle.outbox.append(sender.statustext_encode(mavlink.MAV_SEVERITY_WARNING, text).pack(sender))
                sender.seq = (sender.seq + 1) % 256
            flood[5] = due
            if due >= count:
                self._floods.remove(flood)

    def _endpoint(self, url: str) -> Endpoint:
        if url not in self.endpoints:
            self.endpoints[url] = open_endpoint(url)
        return self.endpoints[url]

    def _receive(self, endpoint: Endpoint, now: float) -> None:
        if endpoint.listener is not None and endpoint.sock is endpoint.listener:
            # SITL's TCP port serves one client: the next waits in the backlog until it leaves.
            try:
                conn, _ = endpoint.listener.accept()
            except BlockingIOError:
                return
            conn.setblocking(False)
            self.selector.unregister(endpoint.listener)
            endpoint.sock = conn
            endpoint.connections += 1
            self.selector.register(conn, selectors.EVENT_READ, endpoint)
            return
        try:
            if endpoint.tcp:
                try:
                    data = endpoint.sock.recv(65536)
                except ConnectionResetError:
                    data = b""
                if not data:  # gcs went away: wait for it to connect again
                    self.selector.unregister(endpoint.sock)
                    endpoint.sock.close()
                    endpoint.sock = endpoint.listener
                    self.selector.register(endpoint.listener, selectors.EVENT_READ, endpoint)
                    return
            else:
                data, peer = endpoint.sock.recvfrom(65536)
                if endpoint.peer is None or endpoint.url.startswith("udpout"):
                    endpoint.peer = peer
        except (BlockingIOError, ConnectionRefusedError, ConnectionResetError):
            return
        if endpoint.inbound is not None:  # a bad link: it arrives later, or never
            endpoint.inbound.put(data, now)
            return
        self._deliver(endpoint, data, now)

    def _deliver(self, endpoint: Endpoint, data: bytes, now: float) -> None:
        if not endpoint.tcp:  # a datagram holds whole frames: a truncated one must not spill over
            endpoint.parser = _parser(self.signing_key)
        for message in endpoint.parser.parse_buffer(data) or []:
            if message.get_type() == "BAD_DATA":
                endpoint.refused += "signature" in str(getattr(message, "reason", "")).lower()
                continue
            endpoint.received += 1
            target = getattr(message, "target_system", 0)
            for sysid, vehicle in endpoint.vehicles.items():
                if target in (0, sysid):
                    vehicle.receive(message, now)

    def run_once(self, now: float) -> None:
        """Receive until the next physics step is due; then integrate and send what is due."""
        while self._requests:
            url, seconds, done = self._requests.pop(0)
            self._close_port(url, seconds)
            done.set()
        self._run_once(now)

    def _run_once(self, now: float) -> None:
        next_step = self.t_sim + self.physics_dt
        while True:
            timeout = next_step - self.clock()
            if timeout <= 0:
                break
            for key, _ in self.selector.select(timeout=timeout):
                self._receive(key.data, self.clock())
        now = self.clock()
        steps = 0
        while self.t_sim + self.physics_dt <= now:
            before = self.plant.position.copy()
            self._deck()
            self.plant.advance(self.t_sim, self.physics_dt, wind_t=self.t_sim - self._t0)
            self.t_sim += self.physics_dt
            self._aboard_step(before)
            for vehicle in self.vehicles:
                vehicle.step(self.t_sim, self.physics_dt)
            self.steps += 1
            steps += 1
            if steps > 10:  # fell far behind (a stall): skip ahead rather than race to catch up
                self.t_sim = now
        self._reopen_due()
        self._apply_faults(now)
        for endpoint in self.endpoints.values():
            if endpoint.inbound is not None:
                for data in endpoint.inbound.due(now):
                    self._deliver(endpoint, data, now)
        for vehicle in self.vehicles:
            vehicle.due(now)
        for endpoint in self.endpoints.values():
            closed = endpoint.closed_until is not None
            for vehicle in endpoint.vehicles.values():
                if closed:  # nobody can hear it
                    vehicle.outbox.clear()
                while vehicle.outbox:
                    data = vehicle.outbox.popleft()
                    if endpoint.outbound is not None:
                        endpoint.outbound.put(data, now)
                    else:
                        endpoint.write(data)
            if endpoint.outbound is not None:
                if closed:
                    endpoint.outbound.clear()
                for data in endpoint.outbound.due(now):
                    endpoint.write(data)

    def _aboard_step(self, before: NDArray[np.float64]) -> None:
        """UAVs landed on the USV ride on it, and its pads charge them (see sim_backend.boat)."""
        uavs = [v for v in self.vehicles if v is not self.boat]
        if not uavs:
            return
        rows = np.array([v.row for v in uavs])
        plant = self.plant
        grounded = plant.law[rows] == Law.GROUND
        if self.boat is None:  # no boat vehicle: wherever a UAV lands is the USV
            aboard = grounded
        else:
            boat = self.boat.row
            gap = np.hypot(*(plant.position[rows, :2] - before[boat, :2]).T)
            aboard = grounded & (gap <= ABOARD_RADIUS_M)
            if aboard.any():  # the deck carries them
                plant.carry(rows[aboard], plant.position[boat, :2] - before[boat, :2])
        on_pad = self.pads.allocate(aboard, np.array([v.battery.soc for v in uavs]), plant.landed[rows])
        for vehicle, charging in zip(uavs, on_pad.tolist(), strict=True):
            vehicle.on_pad = charging

    def _deck(self) -> None:
        """UAVs down on the boat's deck, not yet declared landed, move with it (sim_backend.plant)."""
        plant = self.plant
        plant.surface_velocity[:] = 0.0
        if self.boat is None:
            return
        boat = self.boat.row
        gap = np.hypot(*(plant.position[:, :2] - plant.position[boat, :2]).T)
        on_deck = plant.on_ground & (gap <= ABOARD_RADIUS_M)
        on_deck[boat] = False
        plant.surface_velocity[on_deck] = plant.ground_velocity[boat, :2]

    @property
    def _t0(self) -> float:
        return self.vehicles[0].started if self.vehicles else 0.0

    def run(self, stop: Callable[[], bool], until: float = math.inf) -> None:
        self._running = True
        try:
            while not stop() and self.clock() < until:
                self.run_once(self.clock())
        finally:
            self._running = False

    def close_port(self, url: str, seconds: float) -> None:
        """A TCP endpoint closes, as SITL's port does when its instance stops or restarts: the
        connection and the listening socket go, and come back ``seconds`` later with the vehicles'
        stream requests forgotten (a GCS must ask again)."""
        if not self._running:
            self._close_port(url, seconds)
            return
        done = threading.Event()
        self._requests.append((url, seconds, done))  # done by the sim's thread, at its next step
        if not done.wait(timeout=10.0):
            raise TimeoutError(f"{url}: the sim did not close the port within 10 s")

    def _close_port(self, url: str, seconds: float) -> None:
        endpoint = self.endpoints[url]
        if not endpoint.tcp or endpoint.listener is None:
            raise ValueError(f"{url}: only a TCP endpoint closes its port")
        self.selector.unregister(endpoint.sock)
        if endpoint.sock is not endpoint.listener:
            endpoint.sock.close()
        endpoint.listener.close()
        endpoint.closed_until = self.clock() + seconds
        for vehicle in endpoint.vehicles.values():
            vehicle.outbox.clear()
            vehicle.streams = dict(vehicle.default_streams)
            vehicle._next_due.clear()

    def _reopen_due(self) -> None:
        for endpoint in self.endpoints.values():
            if endpoint.closed_until is not None and self.clock() >= endpoint.closed_until:
                endpoint.closed_until = None
                reopened = open_endpoint(endpoint.url)
                endpoint.sock = endpoint.listener = reopened.listener
                endpoint.parser = _parser(self.signing_key)
                self.selector.register(endpoint.sock, selectors.EVENT_READ, endpoint)

    def silence(self, sysid: int, seconds: float) -> None:
        """A radio outage of one vehicle: it sends and hears nothing for ``seconds``."""
        for vehicle in self.vehicles:
            if vehicle.sysid == sysid:
                vehicle.silent_until = self.clock() + seconds
                vehicle.outbox.clear()

    def vehicle(self, sysid: int) -> SimAutopilot:
        return next(v for v in self.vehicles if v.sysid == sysid and v is not self.boat)

    def close(self) -> None:
        for endpoint in self.endpoints.values():
            if endpoint.closed_until is not None:
                continue  # its sockets are closed already
            endpoint.sock.close()
            if endpoint.listener is not None and endpoint.listener is not endpoint.sock:
                endpoint.listener.close()
            if endpoint.claim is not None:
                endpoint.claim.close()
        self.selector.close()

    def describe(self) -> list[str]:
        lines = []
        for url, endpoint in self.endpoints.items():
            who = ", ".join(
                f"sysid {v.sysid} ({type(v).__name__.removesuffix('Sim')})" for v in endpoint.vehicles.values()
            )
            lines.append(f"{url}: {who}")
        return lines


def serve(
    spec: SimSpec,
    fast: bool,
    stop: Callable[[], bool],
    report: Callable[[str], None],
    faults: Faults | None = None,
) -> None:
    """Run the mock vehicles of ``spec`` until ``stop()`` says so (``gcs sim``)."""
    fleet = SimFleet(spec, fast=fast, faults=faults)
    if fleet.faults.links or fleet.faults.events:
        report(f"faults: {len(fleet.faults.links)} on links, {len(fleet.faults.events)} on vehicles")
    for line in fleet.describe():
        report(line)
    try:
        fleet.run(stop)
    finally:
        fleet.close()


__all__ = ["Endpoint", "Law", "SimFleet", "open_endpoint", "serve"]
