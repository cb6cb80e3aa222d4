"""Real autopilots to fly: ArduCopter, ArduRover and PX4 SIH SITL processes, started and ended.

The binaries come from ``$GCS_SITL`` or, where it is not set, ``../shared/sitl`` beside the
repository (its README says how each is started); ``find_sitl`` says why when they are absent,
so that the real-SITL tests skip with the reason and ``gcs bench sitl`` refuses clearly.

Each instance runs in its own directory (its parameters, eeprom and logs), on its own instance
number and so its own ports, and is ended by its PID alone: ``SitlProcesses`` is a context
manager that ends what it started, whatever happened, and nothing else.

- ArduCopter / ArduRover instance N: MAVLink on TCP 5760 + 10 N, one client (``--serial1`` adds
  a second on 5762 + 10 N); its clock starts when a client connects.
- PX4 instance i (system id i + 1): its GCS link sends from UDP 18570 + i to ``gcs_port`` (all
  instances to one port, told apart by system id), its API link from 14580 + i to 14540 + i.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import socket
import subprocess
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType

from gcs.geodesy import LocalFrame

ENV_VAR = "GCS_SITL"
REPO = Path(__file__).resolve().parents[2]
DEFAULT_DIR = REPO.parent / "shared" / "sitl"
STOP_WAIT_S = 5.0  # after SIGTERM, then SIGKILL


@dataclass(frozen=True)
class SitlBinaries:
    """Where the autopilots are: ``root`` holds ardupilot/{bin,params} and px4/{bin,etc,rc-override}."""

    root: Path

    @property
    def arducopter(self) -> Path:
        return self.root / "ardupilot" / "bin" / "arducopter"

    @property
    def ardurover(self) -> Path:
        return self.root / "ardupilot" / "bin" / "ardurover"

    @property
    def params(self) -> Path:
        return self.root / "ardupilot" / "params"

    @property
    def px4(self) -> Path:
        return self.root / "px4" / "bin" / "px4"

    def missing(self, *kinds: str) -> list[str]:
        """The binaries of ``kinds`` (arducopter, ardurover, px4) that are not there or not runnable."""
        paths = {"arducopter": self.arducopter, "ardurover": self.ardurover, "px4": self.px4}
        return [str(paths[k]) for k in kinds if not os.access(paths[k], os.X_OK)]


def find_sitl(*kinds: str) -> tuple[SitlBinaries | None, str]:
    """The SITL binaries (``$GCS_SITL``, else ../shared/sitl), or None and why not."""
    given = os.environ.get(ENV_VAR)
    root = Path(given).expanduser() if given else DEFAULT_DIR
    if not root.is_dir():
        where = f"${ENV_VAR}={given}" if given else f"{root} (set ${ENV_VAR} to the SITL folder)"
        return None, f"no SITL binaries: {where} is not a directory"
    binaries = SitlBinaries(root.resolve())
    missing = binaries.missing(*(kinds or ("arducopter", "ardurover", "px4")))
    if missing:
        return None, f"SITL binaries missing or not executable: {', '.join(missing)}"
    return binaries, ""


def _die_with_parent() -> None:
    """In the child, before exec: SIGTERM when the process that started it dies (Linux), so that
    a killed test or bench leaves no autopilot running."""
    with contextlib.suppress(OSError, AttributeError):
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG


def ardupilot_port(instance: int, serial: int = 0) -> int:
    """TCP port of an ArduPilot SITL instance's SERIAL0 (serial 0) or SERIAL1 (serial 2)."""
    return 5760 + 10 * instance + serial


def px4_ports(instance: int) -> tuple[int, ...]:
    """The UDP ports a PX4 SITL instance binds (its GCS, API and onboard links)."""
    return (18570 + instance, 14580 + instance, 14280 + instance, 13030 + instance)


def port_free(port: int, kind: int = socket.SOCK_STREAM) -> bool:
    """Whether ``port`` can be bound on loopback, as the autopilot binds it (TCP with
    SO_REUSEADDR: a port in TIME_WAIT after a stop is free to it)."""
    with socket.socket(socket.AF_INET, kind) as s:
        if kind == socket.SOCK_STREAM:
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


@dataclass
class SitlProcess:
    """One running autopilot: what it is, where it runs, and its endpoint for the fleet file."""

    kind: str  # arducopter, ardurover, px4
    instance: int
    sysid: int
    endpoint: str
    workdir: Path
    process: subprocess.Popen[bytes]
    log: Path
    argv: list[str] = field(default_factory=list)
    env: dict[str, str] | None = None
    started_at: float = field(default_factory=time.monotonic)

    @property
    def pid(self) -> int:
        return self.process.pid

    def alive(self) -> bool:
        return self.process.poll() is None

    def stop(self, kill: bool = False) -> None:
        """End it by its PID: SIGTERM (SIGKILL with ``kill``, or after STOP_WAIT_S)."""
        if not self.alive():
            return
        with contextlib.suppress(ProcessLookupError):
            os.kill(self.pid, signal.SIGKILL if kill else signal.SIGTERM)
        try:
            self.process.wait(STOP_WAIT_S)
        except subprocess.TimeoutExpired:
            with contextlib.suppress(ProcessLookupError):
                os.kill(self.pid, signal.SIGKILL)
            self.process.wait(STOP_WAIT_S)

    def tail(self, lines: int = 20) -> str:
        """The end of its console output, for a failure's message."""
        try:
            return "\n".join(self.log.read_text(errors="replace").splitlines()[-lines:])
        except OSError:
            return ""


class SitlProcesses:
    """The autopilots of one flight, each in a directory under ``root`` (a temporary one by
    default, removed at the end unless ``keep``); ended by PID when the block ends."""

    def __init__(self, binaries: SitlBinaries, root: Path | None = None, keep: bool = False) -> None:
        self.binaries = binaries
        self._own_root = root is None
        self.root = Path(tempfile.mkdtemp(prefix="gcs-sitl-")) if root is None else Path(root)
        self.root.mkdir(parents=True, exist_ok=True)
        self.keep = keep
        self.processes: list[SitlProcess] = []

    def __enter__(self) -> SitlProcesses:
        return self

    def __exit__(
        self, kind: type[BaseException] | None, error: BaseException | None, trace: TracebackType | None
    ) -> None:
        self.stop_all()
        if self._own_root and not self.keep:
            shutil.rmtree(self.root, ignore_errors=True)

    def stop_all(self) -> None:
        for process in self.processes:
            process.stop()

    def _spawn(
        self, kind: str, instance: int, sysid: int, endpoint: str, argv: list[str], env: dict[str, str] | None = None
    ) -> SitlProcess:
        workdir = self.root / f"{kind}-{instance}"
        workdir.mkdir(parents=True, exist_ok=True)
        log = workdir / "console.log"
        with open(log, "wb") as out:
            process = subprocess.Popen(
                argv,
                cwd=workdir,
                stdin=subprocess.DEVNULL,
                stdout=out,
                stderr=subprocess.STDOUT,
                env=env,
                preexec_fn=_die_with_parent,
            )
        started = SitlProcess(kind, instance, sysid, endpoint, workdir, process, log, argv, env)
        self.processes.append(started)
        return started

    def restart(self, process: SitlProcess, port_wait_s: float = 30.0) -> None:
        """Start a stopped autopilot again, as it was, in its directory (its eeprom kept): a
        vehicle that rebooted. ArduPilot's TCP port can stay taken for a while after a stop."""
        process.stop()
        if process.kind != "px4":
            port, end = ardupilot_port(process.instance), time.monotonic() + port_wait_s
            while not port_free(port) and time.monotonic() < end:
                time.sleep(0.5)
        with open(process.log, "ab") as out:
            process.process = subprocess.Popen(
                process.argv, cwd=process.workdir, stdin=subprocess.DEVNULL, stdout=out, stderr=subprocess.STDOUT,
                env=process.env, preexec_fn=_die_with_parent,
            )  # fmt: skip
        process.started_at = time.monotonic()

    def ardupilot(
        self,
        kind: str,
        instance: int,
        sysid: int,
        home: tuple[float, float, float, float],
        params: tuple[Path, ...] = (),
        second_client: bool = False,
    ) -> SitlProcess:
        """ArduCopter (``kind`` arducopter, model quad) or an ArduRover motorboat (ardurover)."""
        port = ardupilot_port(instance)
        for p in (port, ardupilot_port(instance, 2)) if second_client else (port,):
            if not port_free(p):
                raise RuntimeError(f"{kind} instance {instance}: TCP {p} is in use")
        if kind == "arducopter":
            binary, model, defaults = self.binaries.arducopter, "quad", ("copter.parm",)
        elif kind == "ardurover":
            binary, model, defaults = self.binaries.ardurover, "motorboat", ("rover.parm", "motorboat.parm")
        else:
            raise ValueError(f"not an ArduPilot SITL: {kind!r}")
        files = [str(self.binaries.params / d) for d in defaults] + [str(p) for p in params]
        argv = [
            str(binary), "--model", model, "--speedup", "1", "--defaults", ",".join(files),
            "-I", str(instance), "--sysid", str(sysid), "--home", ",".join(f"{v:.8f}" for v in home),
        ]  # fmt: skip
        if second_client:
            argv += ["--serial1", "tcp:2"]
        return self._spawn(kind, instance, sysid, f"tcp:127.0.0.1:{port}", argv)

    def px4(
        self, instance: int, lat: float, lon: float, gcs_port: int, params: dict[str, float] | None = None
    ) -> SitlProcess:
        """A PX4 SIH quad (airframe 10040) at (lat, lon); its GCS link to UDP ``gcs_port``."""
        for p in px4_ports(instance):
            if not port_free(p, socket.SOCK_DGRAM):
                raise RuntimeError(f"px4 instance {instance}: UDP {p} is in use")
        bin_dir = self._px4_bin_dir()
        env = dict(os.environ)
        env["PATH"] = os.pathsep.join([str(self.binaries.root / "px4" / "rc-override"), str(bin_dir), env["PATH"]])
        env.update(
            PX4_GCS_PORT=str(gcs_port),
            PX4_SYS_AUTOSTART="10040",
            PX4_SIM_MODEL="sihsim_quadx",
            PX4_PARAM_SIH_LOC_LAT0=f"{lat:.7f}",
            PX4_PARAM_SIH_LOC_LON0=f"{lon:.7f}",
        )
        for name, value in (params or {}).items():
            env[f"PX4_PARAM_{name}"] = f"{value:g}"
        argv = [str(bin_dir / "px4"), "-i", str(instance), "-d", str(self.binaries.root / "px4" / "etc")]
        return self._spawn("px4", instance, instance + 1, f"udpin:0.0.0.0:{gcs_port}", argv, env)

    def _px4_bin_dir(self) -> Path:
        """PX4's bin folder as the build makes it: its px4-* module commands are links to px4,
        which the shared copy holds as little text files, so they are linked anew here."""
        bin_dir = self.root / "px4-bin"
        if bin_dir.is_dir():
            return bin_dir
        bin_dir.mkdir()
        source = self.binaries.px4.parent
        for entry in source.iterdir():
            target = bin_dir / entry.name
            if entry.name == "px4":
                target.symlink_to(entry)
            elif entry.name.endswith(".sh"):  # px4-alias.sh is a real file, sourced
                shutil.copy2(entry, target)
            elif entry.name.startswith("px4-"):
                target.symlink_to(source / "px4")
        return bin_dir


def home_of(frame: LocalFrame, east: float, north: float, up: float = 0.0) -> tuple[float, float, float]:
    """Latitude, longitude and altitude of a point of the fleet's frame: a SITL vehicle's home."""
    lat, lon, alt = frame.to_geodetic(east, north, up)
    return float(lat), float(lon), float(alt)
