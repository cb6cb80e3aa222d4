"""MAVLink links: one per endpoint, read by one thread, every message routed by (sysid, compid).

pymavlink's connections lock onto the first vehicle they hear and mix vehicles that share an
endpoint (MAVLINK.md, pitfalls). So gcs uses a transport only to move bytes, parses and encodes
with pymavlink's MAVLink objects itself, and routes each message to the vehicle whose system id
sent it. One reader thread serves every link; it only parses and hands messages over: all state
changes and all sending happen on the control loop's thread.

UDP and TCP transports are gcs's own. UDP (``UdpTransport``): pymavlink's ``udpin`` binds
with SO_REUSEADDR (two programs on one port) and grows its set of senders on one thread while
another iterates it to send; and each datagram is parsed from a clean state, so a truncated
frame cannot swallow the next datagram's. TCP (``TcpTransport``): ArduPilot SITL's TCP port
takes one client, is not listening until the instance has started, and closes when the
instance stops or restarts, so a refused or closed connection is a link to try again, in the
background, with backoff; pymavlink's TCP transport retries by sleeping in the caller's
thread and breaks when the peer goes away.

Only the fleet is heard and spoken to (docs/safety.md): a fleet system id is bound to the first
address it is heard from on a UDP link (on a ``udpout`` link, to the address gcs sends to), and
what another address sends under that id is dropped and counted, until the bound one has been
silent for ``rebind_after_s`` (a vehicle restarted on a new port). Every vehicle's messages go to
its bound address only; a system id not in the fleet gets nothing. With a signing key, every
message out is signed (MAVLink 2) and what comes in unsigned or wrongly signed is dropped and
counted.
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import os
import select
import socket
import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

GCS_SYSTEM_ID = 255
GCS_COMPONENT_ID = mavlink.MAV_COMP_ID_MISSIONPLANNER  # 190: a ground station

Handler = Callable[[Any], None]

RETRY_FIRST_S = 0.5  # a refused or closed TCP connection is tried again after this...
RETRY_MAX_S = 5.0  # ... doubling up to this
OUTBOX_MAX_BYTES = 1 << 16  # a TCP peer that does not read: what is queued beyond this is dropped
REBIND_AFTER_S = 10.0  # a bound address silent this long may be replaced (default; the backend's: the link timeout)
MAX_FOREIGN_SOURCES = 256  # (sysid, address) pairs counted one by one; beyond, only the total
READ_BATCH = 256  # datagrams read per wake-up, so one flooded link cannot starve the others
SIGNING_EPOCH = 1_420_070_400  # MAVLink 2 signing's timestamps count 10 us units from 2015-01-01

Address = tuple[str, int]


def _host_port(text: str, url: str) -> tuple[str, int]:
    host, sep, port = text.rpartition(":")
    if not sep or not port.isdigit() or not 0 < int(port) < 65536:
        raise ValueError(f"{url!r}: expected HOST:PORT after the scheme")
    return host or "127.0.0.1", int(port)


class TcpTransport:
    """A TCP client that connects, and reconnects, in the background (non-blocking throughout).

    The reader thread drives it: ``poll`` starts a connection attempt when one is due,
    ``on_writable`` completes it, ``read`` returns what arrived (and notices a closed peer).
    ``write`` is called from the control thread; bytes written while down are dropped, as over
    a radio that is out of range.
    """

    def __init__(self, url: str, clock: Callable[[], float] = time.monotonic) -> None:
        self.address = _host_port(url.partition(":")[2], url)
        self.clock = clock
        self._lock = threading.Lock()
        self.sock: socket.socket | None = None
        self.state = "down"  # down (next attempt at _retry_at) | connecting | up
        self.reason = "not connected yet"
        self._retry_at = clock()
        self._backoff = RETRY_FIRST_S
        self._outbox = bytearray()
        self.generation = 0  # bumped on every new connection: its parser must start afresh
        self.events: deque[tuple[str, str]] = deque(maxlen=64)  # ("up" | "down", why)
        self.dropped_bytes = 0

    @property
    def up(self) -> bool:
        return self.state == "up"

    def fileno(self) -> int | None:
        sock = self.sock
        return sock.fileno() if sock is not None and self.state != "down" else None

    @property
    def wants_write(self) -> bool:
        return self.state == "connecting"

    def next_attempt_in(self, now: float) -> float:
        return max(0.0, self._retry_at - now) if self.state == "down" else float("inf")

    def poll(self, now: float) -> None:
        """Start a connection attempt if one is due."""
        if self.state != "down" or now < self._retry_at:
            return
        with self._lock:
            sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            sock.setblocking(False)
            code = sock.connect_ex(self.address)
            self.sock = sock
            if code == 0:
                self._connected()
            elif code in (errno.EINPROGRESS, errno.EWOULDBLOCK, errno.EAGAIN):
                self.state = "connecting"
            else:
                self._failed(os.strerror(code).lower())

    def on_writable(self) -> None:
        """A connection attempt has finished (select says the socket is writable)."""
        with self._lock:
            if self.state != "connecting" or self.sock is None:
                return
            code = self.sock.getsockopt(socket.SOL_SOCKET, socket.SO_ERROR)
            if code == 0:
                self._connected()
            else:
                self._failed(os.strerror(code).lower())

    def _connected(self) -> None:
        assert self.sock is not None
        with contextlib.suppress(OSError):
            self.sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.state = "up"
        self.reason = ""
        self._backoff = RETRY_FIRST_S
        self._outbox.clear()
        self.generation += 1
        self.events.append(("up", f"connected to {self.address[0]}:{self.address[1]}"))

    def _failed(self, why: str) -> None:
        """Close and schedule the next attempt (called with the lock held)."""
        was_up = self.state == "up"
        if self.sock is not None:
            with contextlib.suppress(OSError):
                self.sock.close()
        self.sock = None
        self.state = "down"
        self.reason = why
        self._outbox.clear()
        if was_up:
            self._backoff = RETRY_FIRST_S  # it was there a moment ago: try again soon
            self.events.append(("down", why))
        self._retry_at = self.clock() + self._backoff
        self._backoff = min(RETRY_MAX_S, self._backoff * 2.0)

    def read(self) -> bytes:
        with self._lock:
            if self.state != "up" or self.sock is None:
                return b""
            try:
                data = self.sock.recv(65536)
            except (BlockingIOError, InterruptedError):
                return b""
            except OSError as exc:
                self._failed(f"connection lost ({exc.strerror or exc})")
                return b""
            if not data:
                self._failed("closed by the vehicle")
            return data

    def write(self, buf: bytes) -> None:
        with self._lock:
            if self.state != "up" or self.sock is None:
                self.dropped_bytes += len(buf)
                return
            self._outbox += buf
            try:
                sent = self.sock.send(self._outbox)
            except (BlockingIOError, InterruptedError):
                sent = 0
            except OSError as exc:
                self._failed(f"connection lost ({exc.strerror or exc})")
                return
            del self._outbox[:sent]
            if len(self._outbox) > OUTBOX_MAX_BYTES:  # the peer does not read: keep the newest
                self.dropped_bytes += len(self._outbox)
                self._outbox.clear()

    def close(self) -> None:
        with self._lock:
            if self.sock is not None:
                with contextlib.suppress(OSError):
                    self.sock.close()
            self.sock = None
            self.state = "closed"


class UdpTransport:
    """A UDP socket of gcs's own: ``udpin:`` listens, ``udpout:`` sends to one address. Always up.

    pymavlink's UDP transports do not fit a ground station: ``udpin`` binds with SO_REUSEADDR,
    so a second program on the port takes the first one's vehicles, and it sends to every
    address it ever heard, from a set the reader thread grows while the control thread iterates
    it. Here the socket is bound exclusively (a port in use is an error at start), each datagram
    comes with its sender, and a write goes to the addresses given (``Link`` says which: those
    its vehicles are bound to).
    """

    generation = 0
    wants_write = False
    up = True
    state = "up"
    reason = ""
    datagrams = True  # every read is whole datagrams: a frame never continues in the next one

    def __init__(self, url: str, clock: Callable[[], float] = time.monotonic) -> None:
        scheme, _, rest = url.partition(":")
        host, port = _host_port(rest, url)
        self.clock = clock
        self.listening = scheme in ("udpin", "udp")
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            if self.listening:
                self.sock.bind((host, port))
                self.fixed: Address | None = None
            else:
                self.sock.bind(("0.0.0.0", 0))
                self.fixed = (socket.gethostbyname(host), port)
        except OSError:
            self.sock.close()
            raise
        self.sock.setblocking(False)
        self.events: deque[tuple[str, str]] = deque(maxlen=1)
        self.dropped_datagrams = 0

    def fileno(self) -> int | None:
        return self.sock.fileno()

    def next_attempt_in(self, now: float) -> float:
        return float("inf")

    def poll(self, now: float) -> None:
        """Nothing to connect."""

    def on_writable(self) -> None:
        """Never asked for."""

    def read_datagrams(self) -> list[tuple[bytes, Address]]:
        """Every datagram waiting (at most READ_BATCH), each with its sender."""
        out: list[tuple[bytes, Address]] = []
        for _ in range(READ_BATCH):
            try:
                data, address = self.sock.recvfrom(65536)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:  # an ICMP "port unreachable" from an earlier send: nothing to read
                break
            out.append((data, address))
        return out

    def read(self) -> bytes:
        return b"".join(data for data, _ in self.read_datagrams())

    def write(self, buf: bytes, addresses: Sequence[Address] = ()) -> None:
        """To the fixed address (udpout), or to each of ``addresses`` (udpin)."""
        for address in [self.fixed] if self.fixed is not None else addresses:
            try:
                self.sock.sendto(buf, address)
            except OSError:  # a full buffer, an unreachable peer: lost, as over a radio
                self.dropped_datagrams += 1

    def close(self) -> None:
        with contextlib.suppress(OSError):
            self.sock.close()


def open_transport(url: str) -> TcpTransport | UdpTransport:
    """The transport of a connection string. ValueError: not one gcs knows; OSError: cannot bind."""
    scheme = url.partition(":")[0]
    if scheme in ("tcp", "tcpout"):
        return TcpTransport(url)
    if scheme in ("udpin", "udpout", "udp"):
        _host_port(url.partition(":")[2], url)
        return UdpTransport(url)
    raise ValueError(f"{url!r}: gcs flies udpin:, udpout: and tcp: endpoints")


def signing_timestamp(now: float | None = None) -> int:
    """MAVLink 2 signing's clock: 10 us units since 2015-01-01 (from the wall clock)."""
    return int(max(0.0, (time.time() if now is None else now) - SIGNING_EPOCH) * 100_000)


class _Parser(mavlink.MAVLink):
    """pymavlink's parser, but a wrongly signed message leaves the stream's timestamp alone.

    pymavlink stores a signed message's timestamp for replay protection before it checks the
    signature: one forged frame with a timestamp far ahead would make every genuine message of
    that (link, system, component) stream look like a replay.
    """

    def check_signature(self, msgbuf: bytearray, srcSystem: int, srcComponent: int) -> bool:
        key = (msgbuf[-13], srcSystem, srcComponent)
        streams = self.signing.stream_timestamps
        before = streams.get(key)
        ok = bool(super().check_signature(msgbuf, srcSystem, srcComponent))
        if not ok:
            if before is None:
                streams.pop(key, None)
            else:
                streams[key] = before
        return ok


class Link:
    """One MAVLink endpoint (a connection string), shared by the vehicles on it."""

    def __init__(
        self,
        url: str,
        source_system: int = GCS_SYSTEM_ID,
        source_component: int = GCS_COMPONENT_ID,
        signing_key: bytes | None = None,
        rebind_after_s: float = REBIND_AFTER_S,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.url = url
        self.transport = open_transport(url)
        self.clock = clock
        self.signing_key = signing_key
        self.rebind_after_s = rebind_after_s
        self._encoder = mavlink.MAVLink(None, srcSystem=source_system, srcComponent=source_component)
        if signing_key is not None:
            self._encoder.signing.secret_key = signing_key
            self._encoder.signing.sign_outgoing = True
            # The link id tells gcs's links apart to a vehicle's replay protection.
            self._encoder.signing.link_id = int(hashlib.sha256(url.encode()).digest()[0])
            self._encoder.signing.timestamp = signing_timestamp()
        self.unsigned = 0  # messages dropped for coming unsigned while signing is on
        self.bad_signatures = 0  # ... or signed with another key (or replayed)
        self._parser = self._new_parser()
        self._generation = self.transport.generation
        self._lock = threading.Lock()
        self._bound: dict[int, list[Any]] = {}  # sysid -> [address, last heard]
        self.foreign_sources: dict[tuple[int, Address], int] = {}  # (sysid, address) -> messages dropped
        self.foreign_source_total = 0
        self.notices: deque[tuple[int, str, str]] = deque(maxlen=256)  # (sysid, kind, detail) to report
        self.bytes_in = self.bytes_out = 0
        self.bad_data = 0

    def _new_parser(self) -> mavlink.MAVLink:
        parser = _Parser(None)
        parser.robust_parsing = True
        if self.signing_key is not None:
            parser.signing.secret_key = self.signing_key
            parser.signing.timestamp = signing_timestamp()  # a new stream far older is a replay
            parser.signing.allow_unsigned_callback = self._refuse_unsigned
        return parser

    def _refuse_unsigned(self, parser: Any, message_id: int) -> bool:
        # pymavlink asks this for an unsigned message, and for a wrongly signed one too.
        return False

    @property
    def up(self) -> bool:
        """Connected (always, for UDP)."""
        return self.transport.up

    def read(self) -> list[Any]:
        """Every whole message in what has arrived (never blocks: the selector said there is data)."""
        return [message for _, message in self.read_from()]

    def read_from(self) -> list[tuple[Address | None, Any]]:
        """Every whole message that has arrived, with its sender's address (None over TCP)."""
        if isinstance(self.transport, UdpTransport):
            messages: list[tuple[Address | None, Any]] = []
            for datagram, address in self.transport.read_datagrams():
                # A datagram holds whole frames: what a truncated one leaves must not swallow
                # the start of the next datagram, so every datagram is parsed from a clean state.
                self.bytes_in += len(datagram)
                messages += [(address, m) for m in self._parse(datagram)]
                if self._parser.buf_len() > 0:
                    self.bad_data += 1
                    self._reset_parser()
            return messages
        data = self.transport.read()
        if self.transport.generation != self._generation:  # a new connection: no half message
            self._generation = self.transport.generation
            self._parser = self._new_parser()
        if not data:
            return []
        self.bytes_in += len(data)
        return [(None, m) for m in self._parse(data)]

    def _parse(self, data: bytes) -> list[Any]:
        signing = self._parser.signing
        bad_before = signing.badsig_count
        messages = self._parser.parse_buffer(data) or []
        good = [_with_header(m) for m in messages if m.get_type() != "BAD_DATA"]
        refused = sum(1 for m in messages if m.get_type() == "BAD_DATA" and "signature" in str(m.reason).lower())
        bad_signatures = signing.badsig_count - bad_before
        self.bad_signatures += bad_signatures
        self.unsigned += max(0, refused - bad_signatures)
        self.bad_data += len(messages) - len(good) - refused
        return good

    def _reset_parser(self) -> None:
        parser = self._parser
        parser.buf = bytearray()
        parser.buf_index = 0
        parser.expected_length = mavlink.HEADER_LEN_V1 + 2
        parser.have_prefix_error = False

    def admit(self, sysid: int, address: Address | None, now: float | None = None) -> bool:
        """May a message from ``address`` speak for fleet system ``sysid``? Binds the id to its
        first address (udpout: only the address gcs sends to); counts and reports the others."""
        if address is None:  # TCP: the one peer gcs connected to
            return True
        now = self.clock() if now is None else now
        fixed = getattr(self.transport, "fixed", None)
        with self._lock:
            bound = self._bound.get(sysid)
            if fixed is not None:
                ok = address == fixed
            elif bound is None or bound[0] == address:
                ok = True
            elif now - bound[1] > self.rebind_after_s:  # the old one is gone: a restart on a new port
                self.notices.append((sysid, "rebound", f"now {_text(address)} (was {_text(bound[0])}, silent)"))
                ok = True
            else:
                ok = False
            if ok:
                if bound is None or bound[0] != address:
                    self._bound[sysid] = [address, now]
                else:
                    bound[1] = now
                return True
            self.foreign_source_total += 1
            key = (sysid, address)
            if key in self.foreign_sources or len(self.foreign_sources) < MAX_FOREIGN_SOURCES:
                count = self.foreign_sources.get(key, 0) + 1
                self.foreign_sources[key] = count
                if count == 1:
                    owner = _text(fixed if fixed is not None else self._bound[sysid][0])
                    self.notices.append(
                        (sysid, "foreign_source", f"{_text(address)} claims sysid {sysid} (bound to {owner}): ignored")
                    )
            return False

    def bound_address(self, sysid: int) -> Address | None:
        with self._lock:
            bound = self._bound.get(sysid)
            return None if bound is None else bound[0]

    def send(self, message: Any, sysid: int | None = None) -> None:
        """Encode with gcs's own system id and a fresh sequence number, and write: to the
        address ``sysid`` is bound to (nowhere while it is not), or to every bound one."""
        with self._lock:
            if sysid is not None:
                bound = self._bound.get(sysid)
                addresses = [] if bound is None else [bound[0]]
            else:
                addresses = list(dict.fromkeys(b[0] for b in self._bound.values()))
            buf = message.pack(self._encoder)
            self._encoder.seq = (self._encoder.seq + 1) % 256
            if isinstance(self.transport, UdpTransport):
                self.transport.write(buf, addresses)
            else:
                self.transport.write(buf)
            self.bytes_out += len(buf)

    @property
    def encoder(self) -> mavlink.MAVLink:
        """For building messages (``link.encoder.command_long_encode(...)``); send them with ``send``."""
        return self._encoder

    def close(self) -> None:
        self.transport.close()


def _with_header(message: Any) -> Any:
    """A message pymavlink has no definition of (PX4's EVENT) comes without its header: who sent
    it is read from its frame (MAVLink 2: system and component at bytes 5 and 6), so that it is
    routed to its vehicle like any other."""
    if message.get_type().startswith("UNKNOWN_"):
        frame = message.get_msgbuf()
        if len(frame) >= 10 and frame[0] == mavlink.PROTOCOL_MARKER_V2:
            msg_id = frame[7] | frame[8] << 8 | frame[9] << 16
            message._header = mavlink.MAVLink_header(msg_id, frame[2], frame[3], frame[1], frame[4], frame[5], frame[6])
    return message


def _text(address: Address) -> str:
    return f"{address[0]}:{address[1]}"


class LinkHub:
    """Reads every link in one thread and hands each message to the handler of its sender."""

    def __init__(self, links: list[Link]) -> None:
        self.links = links
        self._routes: dict[tuple[int, int], Handler] = {}  # (link index, sysid) -> handler
        self.unknown: deque[tuple[str, int, int]] = deque(maxlen=64)  # (url, sysid, compid) heard but not ours
        self._seen_unknown: set[tuple[int, int]] = set()
        self.foreign: dict[tuple[int, int], int] = {}  # (link index, sysid not in the fleet) -> messages ignored
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="mavlink-reader", daemon=True)
        self.messages = 0
        self.errors: deque[str] = deque(maxlen=16)  # what went wrong in the reader, for the record

    def route(self, link: Link, sysid: int, handler: Handler) -> None:
        self._routes[(self.links.index(link), sysid)] = handler

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=2.0)

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                self._once()
            except Exception as exc:  # never let a bad moment end the reader: note it, go on
                self.errors.append(f"{type(exc).__name__}: {exc}")
                time.sleep(0.05)

    def _once(self) -> None:
        now = time.monotonic()
        readable: dict[int, int] = {}
        writable: dict[int, int] = {}
        wait = 0.2
        for index, link in enumerate(self.links):
            transport = link.transport
            transport.poll(now)
            wait = min(wait, transport.next_attempt_in(now))
            fd = transport.fileno()
            if fd is None:
                continue
            (writable if transport.wants_write else readable)[fd] = index
        if not readable and not writable:
            time.sleep(max(0.01, wait))
            return
        ready_r, ready_w, _ = select.select(list(readable), list(writable), [], max(0.0, wait))
        for fd in ready_w:
            self.links[writable[fd]].transport.on_writable()
        for fd in ready_r:
            index = readable[fd]
            link = self.links[index]
            for address, message in link.read_from():
                self._dispatch(index, link, message, address)

    def _dispatch(self, index: int, link: Link, message: Any, address: Address | None = None) -> None:
        self.messages += 1
        sysid = message.get_srcSystem()
        handler = self._routes.get((index, sysid))
        if handler is not None:
            if link.admit(sysid, address):
                handler(message)
            return
        if sysid == GCS_SYSTEM_ID:  # another ground station: not a vehicle, and not ours to answer
            return
        key = (index, sysid)
        if key in self.foreign or len(self.foreign) < MAX_FOREIGN_SOURCES:
            self.foreign[key] = self.foreign.get(key, 0) + 1
        if key not in self._seen_unknown:
            self._seen_unknown.add(key)
            self.unknown.append((link.url, sysid, message.get_srcComponent()))
