"""MAVLink links: one per endpoint, read by one thread, every message routed by (sysid, compid).

pymavlink's connections lock onto the first vehicle they hear and mix vehicles that share an
endpoint (MAVLINK.md, pitfalls). So gcs uses a pymavlink connection only as a transport (its
``recv``/``write`` know ``udpin:``, ``udpout:`` and ``tcp:``), parses and encodes with
pymavlink's MAVLink objects itself, and routes each message to the vehicle whose system id sent
it. One reader thread serves every link through a selector; it only parses and hands messages
over: all state changes and all sending happen on the control loop's thread.
"""

from __future__ import annotations

import contextlib
import selectors
import threading
from collections import deque
from collections.abc import Callable
from typing import Any

from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink

GCS_SYSTEM_ID = 255
GCS_COMPONENT_ID = mavlink.MAV_COMP_ID_MISSIONPLANNER  # 190: a ground station

Handler = Callable[[Any], None]


class Link:
    """One MAVLink endpoint (a pymavlink connection string), shared by the vehicles on it."""

    def __init__(self, url: str, source_system: int = GCS_SYSTEM_ID, source_component: int = GCS_COMPONENT_ID) -> None:
        self.url = url
        self.conn = mavutil.mavlink_connection(
            url,
            source_system=source_system,
            source_component=source_component,
            dialect="ardupilotmega",
            autoreconnect=True,
        )
        self._encoder = mavlink.MAVLink(None, srcSystem=source_system, srcComponent=source_component)
        self._parser = mavlink.MAVLink(None)
        self._parser.robust_parsing = True
        self._lock = threading.Lock()
        self.bytes_in = self.bytes_out = 0
        self.bad_data = 0

    def fileno(self) -> int:
        return self.conn.port.fileno()

    def read(self) -> list[Any]:
        """Every whole message in what has arrived (never blocks: the selector said there is data)."""
        data = self.conn.recv()
        if not data:
            return []
        self.bytes_in += len(data)
        messages = self._parser.parse_buffer(bytes(data) if not isinstance(data, bytes) else data) or []
        good = [m for m in messages if m.get_type() != "BAD_DATA"]
        self.bad_data += len(messages) - len(good)
        return good

    def send(self, message: Any) -> None:
        """Encode with gcs's own system id and a fresh sequence number, and write."""
        with self._lock:
            buf = message.pack(self._encoder)
            self._encoder.seq = (self._encoder.seq + 1) % 256
            self.conn.write(buf)
            self.bytes_out += len(buf)

    @property
    def encoder(self) -> mavlink.MAVLink:
        """For building messages (``link.encoder.command_long_encode(...)``); send them with ``send``."""
        return self._encoder

    def close(self) -> None:
        with contextlib.suppress(OSError):
            self.conn.close()


class LinkHub:
    """Reads every link in one thread and hands each message to the handler of its sender."""

    def __init__(self, links: list[Link]) -> None:
        self.links = links
        self._routes: dict[tuple[int, int], Handler] = {}  # (link index, sysid) -> handler
        self.unknown: deque[tuple[str, int, int]] = deque(maxlen=64)  # (url, sysid, compid) heard but not ours
        self._seen_unknown: set[tuple[int, int]] = set()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="mavlink-reader", daemon=True)
        self.messages = 0

    def route(self, link: Link, sysid: int, handler: Handler) -> None:
        self._routes[(self.links.index(link), sysid)] = handler

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=2.0)

    def _run(self) -> None:
        selector = selectors.DefaultSelector()
        registered: dict[int, int] = {}
        for index, link in enumerate(self.links):
            registered[index] = link.fileno()
            selector.register(registered[index], selectors.EVENT_READ, index)
        while not self._stop.is_set():
            for key, _ in selector.select(timeout=0.2):
                index = key.data
                link = self.links[index]
                try:
                    messages = link.read()
                except OSError:
                    messages = []
                for message in messages:
                    self._dispatch(index, link, message)
                fd = link.fileno()  # a TCP link that reconnected has a new socket
                if fd != registered[index]:
                    selector.unregister(registered[index])
                    selector.register(fd, selectors.EVENT_READ, index)
                    registered[index] = fd
        selector.close()

    def _dispatch(self, index: int, link: Link, message: Any) -> None:
        self.messages += 1
        sysid = message.get_srcSystem()
        handler = self._routes.get((index, sysid))
        if handler is not None:
            handler(message)
        elif (index, sysid) not in self._seen_unknown and sysid != GCS_SYSTEM_ID:
            self._seen_unknown.add((index, sysid))
            self.unknown.append((link.url, sysid, message.get_srcComponent()))
