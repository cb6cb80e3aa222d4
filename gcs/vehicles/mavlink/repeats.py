"""Events said once, then counted while they repeat: a refusal retried every 2 s for a minute is
a few lines with counts, not thirty (the preflight says each thing once with its count; this is
the same for the mission)."""

from __future__ import annotations

from collections.abc import Iterable

Said = tuple[str, str, str]  # (uav id, kind, detail)
REPEAT_WINDOW_S = 10.0  # an event said this recently, said again the same, is counted instead


class Repeats:
    """An event is said at once; the same event (vehicle, kind and detail) again within
    ``window_s`` of when it was last said is counted, not said; the next one after that is said
    with the count. ``flush`` says the counts of repeats still unsaid (at the end of a run)."""

    def __init__(self, window_s: float = REPEAT_WINDOW_S) -> None:
        self.window_s = window_s
        self._said: dict[Said, float] = {}  # when each was last said
        self._unsaid: dict[Said, int] = {}  # repeats counted since

    def filter(self, events: Iterable[Said], now: float) -> list[Said]:
        """What of ``events`` (arrived by ``now``) is said now."""
        out: list[Said] = []
        for event in events:
            said_at = self._said.get(event)
            if said_at is not None and now - said_at < self.window_s:
                self._unsaid[event] = self._unsaid.get(event, 0) + 1
                continue
            out.append(self._counted(event, 1, now, said_at) if event in self._unsaid else event)
            self._unsaid.pop(event, None)
            self._said[event] = now
        for event in [e for e, at in self._said.items() if now - at >= self.window_s and e not in self._unsaid]:
            del self._said[event]  # nothing pending: forgotten (a fleet's events do not pile up)
        return out

    def flush(self, now: float) -> list[Said]:
        """The repeats counted and not yet said, each once with its count."""
        out = [self._counted(event, 0, now, self._said.get(event)) for event in self._unsaid]
        self._unsaid.clear()
        return out

    def _counted(self, event: Said, this: int, now: float, said_at: float | None) -> Said:
        """The event with how often it came (``this``: and once now) since it was last said."""
        n = self._unsaid.get(event, 0) + this
        since = f" in the last {now - said_at:.0f} s" if said_at is not None else ""
        return event[0], event[1], f"{event[2]} (x{n}{since})"
