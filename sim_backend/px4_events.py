"""PX4's events (MAVLink EVENT, 410) as the PX4 mock sends them: its arming checks' reports.

pymavlink has no definition of EVENT: the message is defined here as pymavlink's generated ones
are (its wire layout and CRC extra, 160, checked against a frame of real PX4 SIH). An event's id
is PX4's: its component (1, the autopilot) in the top byte, and the lower 24 bits of the FNV-1a
hash of its name. A report (sent whenever the checks' result changes) is PX4's: a summary of
which modes can be armed in, one event per failing check with the modes it blocks, and a health
summary to close it.
"""

from __future__ import annotations

import struct
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

ERROR, WARNING = 3, 4  # the events' log levels (external and internal alike here)
ALL_MODES = 0xFFFFFFFF


def event_id(name: str) -> int:
    h = 0x811C9DC5
    for byte in name.encode():
        h = ((h ^ byte) * 0x01000193) & 0xFFFFFFFF
    return (1 << 24) | (h & 0xFFFFFF)


class EventMessage(mavlink.MAVLink_message):
    """MAVLink's EVENT, as pymavlink would generate it."""

    id = 410
    msgname = "EVENT"
    fieldnames = (
        "destination_component",
        "destination_system",
        "id",
        "event_time_boot_ms",
        "sequence",
        "log_levels",
        "arguments",
    )
    crc_extra = 160
    unpacker = struct.Struct("<IIHBBB40s")
    instance_field = None
    instance_offset = -1

    def __init__(self, event: int, boot_ms: int, sequence: int, level: int, arguments: bytes) -> None:
        mavlink.MAVLink_message.__init__(self, EventMessage.id, EventMessage.msgname)
        self._fieldnames = list(EventMessage.fieldnames)
        self._instance_field, self._instance_offset = None, -1
        self.destination_component = self.destination_system = 0
        self.event, self.event_time_boot_ms, self.sequence = event, boot_ms, sequence
        self.log_levels = (level << 4) | level
        self.arguments = arguments.ljust(40, b"\0")[:40]

    def pack(self, mav: Any, force_mavlink1: bool = False) -> bytes:
        payload = self.unpacker.pack(
            self.event, self.event_time_boot_ms, self.sequence, 0, 0, self.log_levels, self.arguments
        )
        return self._pack(mav, self.crc_extra, payload, force_mavlink1=force_mavlink1)


def check_report(failing: dict[str, int], boot_ms: int, sequence: int) -> list[EventMessage]:
    """PX4's report of its arming checks: ``failing`` maps each failing check (by event name) to
    the modes it blocks (navigation_mode_group_t bits). Sequence numbers from ``sequence`` on."""
    blocked = 0
    for modes in failing.values():
        blocked |= modes
    can_arm = ALL_MODES & ~blocked
    summary = bytes([0]) + struct.pack("<IIII", 0, 0, can_arm, can_arm)
    out = [EventMessage(event_id("commander_arming_check_summary"), boot_ms, sequence, 6, summary)]
    for name, modes in failing.items():
        out.append(EventMessage(event_id(name), boot_ms, sequence + len(out), ERROR, struct.pack("<IB", modes, 20)))
    health = bytes([0]) + struct.pack("<III", 0, 0, 0)
    out.append(EventMessage(event_id("commander_health_summary"), boot_ms, sequence + len(out), 6, health))
    return out
