"""PX4's events (MAVLink EVENT, message 410): which of its checks fail, and for which modes.

PX4 says why it will not arm through its events interface, not in STATUSTEXT: the text is only
"Arming denied: Resolve system health failures first". Whenever the result of its arming checks
changes it sends a summary (``commander_arming_check_summary``: which flight modes can be armed
in), one event per failing check (its argument: the flight modes it blocks), and a health summary
(``commander_health_summary``) to close the report. pymavlink has no definition of EVENT, so the
frames arrive as unknown messages and are read here from their payload.

An event's id is its component (PX4's autopilot: 1) in the top byte, and the lower 24 bits of the
32-bit FNV-1a hash of its name (PX4's events metadata, ``all_events.json``, lists the names):
the names gcs knows are listed below with what they mean, and their ids follow from them. Others
are said by their id.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field

EVENT_MSG_ID = 410
AUTOPILOT_COMPONENT = 1  # the "px4" namespace of the events metadata
_PAYLOAD = struct.Struct("<IIHBBB")  # id, event_time_boot_ms, sequence, destination comp/sys, log_levels
ARGUMENTS_BYTES = 40


def event_id(name: str, component: int = AUTOPILOT_COMPONENT) -> int:
    """The id PX4 gives the event called ``name``."""
    h = 0x811C9DC5
    for byte in name.encode():
        h = ((h ^ byte) * 0x01000193) & 0xFFFFFFFF
    return (component << 24) | (h & 0xFFFFFF)


# PX4's flight modes by their navigation_mode_group_t bit (pymavlink's names for them).
MODE_GROUPS = {
    "MANUAL": 1 << 0,
    "ALTCTL": 1 << 1,
    "POSCTL": 1 << 2,
    "MISSION": 1 << 3,
    "LOITER": 1 << 4,  # Hold
    "RTL": 1 << 5,
    "ACRO": 1 << 10,
    "OFFBOARD": 1 << 14,
    "STABILIZED": 1 << 15,
    "TAKEOFF": 1 << 17,
    "LAND": 1 << 18,
}

# The arming and health checks gcs names, by event name: what each means for a fleet.
CHECKS = {
    "check_modes_offboard_signal": "no offboard signal (OFFBOARD needs a setpoint stream)",
    "check_modes_global_pos": "no valid global position estimate",
    "check_modes_local_pos": "no valid local position estimate",
    "check_modes_local_alt": "no valid altitude estimate",
    "check_modes_home_position": "no home position",
    "check_modes_mission": "no valid mission",
    "check_modes_manual_control": "no manual control input",
    "check_rc_dl_no_dllink": "no connection to the ground control station",
    "check_estimator_gps_vert_pos_drift_too_high": "GPS vertical position drift too high",
    "check_estimator_gps_hor_pos_drift_too_high": "GPS horizontal position drift too high",
    "check_estimator_gps_hor_speed_drift_too_high": "GPS horizontal speed drift too high",
    "check_estimator_heading_not_stable": "heading estimate not stable",
    "check_battery_unhealthy": "battery unhealthy",
    "check_battery_low": "battery low",
    "check_battery_critical": "battery critical",
}
_CHECK_IDS = {event_id(name): name for name in CHECKS}
ARMING_SUMMARY = event_id("commander_arming_check_summary")
HEALTH_SUMMARY = event_id("commander_health_summary")
ERROR_LEVEL = 3  # an event's external log level (log_levels' low bits), 0 emergency .. 7 debug: errors block


@dataclass(frozen=True)
class Px4Event:
    id: int
    time_boot_ms: int
    sequence: int
    log_levels: int
    arguments: bytes


def decode_event(payload: bytes) -> Px4Event:
    """An EVENT's payload (MAVLink 2 truncates trailing zeros: they are put back)."""
    full = payload + bytes(_PAYLOAD.size + ARGUMENTS_BYTES - len(payload))
    eid, boot_ms, seq, _, _, levels = _PAYLOAD.unpack_from(full)
    return Px4Event(eid, boot_ms, seq, levels, full[_PAYLOAD.size : _PAYLOAD.size + ARGUMENTS_BYTES])


@dataclass
class Px4Checks:
    """The checks PX4 last reported failing (errors, not warnings), each with the flight modes
    it blocks: a report is a summary, its checks, and a health summary; a new report replaces
    the last."""

    failing: dict[int, int] = field(default_factory=dict)  # event id -> mode groups it blocks
    _reporting: dict[int, int] | None = None  # a report under way: the checks so far
    last_sequence: int = -1

    def feed(self, event: Px4Event) -> None:
        if event.sequence == self.last_sequence:  # a duplicate (a lossy link resends nothing, PX4 may)
            return
        self.last_sequence = event.sequence
        if event.id == ARMING_SUMMARY:
            self._reporting = {}
        elif event.id == HEALTH_SUMMARY:
            if self._reporting is not None:
                self.failing, self._reporting = self._reporting, None
        elif self._reporting is not None and event.log_levels & 0x0F <= ERROR_LEVEL:
            # An error: it blocks the modes it names (its warnings and notes block nothing).
            self._reporting[event.id] = int.from_bytes(event.arguments[:4], "little")

    def blocking(self, mode: str) -> list[str]:
        """What the failing checks that block ``mode`` (a pymavlink PX4 mode name) mean."""
        group = MODE_GROUPS.get(mode)
        out = []
        for eid, modes in self.failing.items():
            if group is None or modes & group:
                name = _CHECK_IDS.get(eid)
                out.append(CHECKS[name] if name is not None else f"PX4 check event {eid:#010x}")
        return out
