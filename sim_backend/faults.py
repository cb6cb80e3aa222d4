"""Faults ``gcs sim`` injects: what real links and real vehicles do to a ground station.

Per link (a fleet-file endpoint, or every one): datagrams lost, delayed with jitter, duplicated
and reordered, in both directions. Per vehicle, at given times (seconds after ``gcs sim``
started): killed, restarted, a GPS glitch, mode changes refused, a battery jump, a flood of
STATUSTEXT from another component of the vehicle (a companion computer gone wrong); and the boat
stopping. Given in the fleet file (``sim.faults``) or a file of its own (``gcs sim --faults``).

A TCP endpoint is a stream: it neither loses nor reorders, so it takes the latency alone.
"""

from __future__ import annotations

import heapq
import itertools
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

MAX_DELAY_S = 10.0  # a latency, a jitter, a fault's duration: at most this (so the queues stay bounded)
MAX_FAULT_EVENTS = 1000
MAX_FAULTS_FILE_BYTES = 1 << 20

Probability = Annotated[float, Field(ge=0.0, lt=1.0)]
Delay = Annotated[float, Field(ge=0.0, le=MAX_DELAY_S)]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class LinkFaults(_Strict):
    endpoint: str = Field(default="*", description="the fleet file's endpoint this applies to; '*': every one")
    loss: Probability = Field(default=0.0, description="fraction of datagrams lost, each way")
    latency_s: Delay = Field(default=0.0, description="one-way delay, s")
    jitter_s: Delay = Field(default=0.0, description="the delay varies uniformly by this much either way, s")
    duplicate: Probability = Field(default=0.0, description="fraction of datagrams delivered twice")
    reorder: Probability = Field(default=0.0, description="fraction held back behind the ones after them")


FaultKind = Literal["kill", "restart", "gps_glitch", "refuse_mode", "battery", "boat_stop", "statustext_flood"]
MAX_FLOOD_MESSAGES = 1_000_000


class FaultEvent(_Strict):
    at: Annotated[float, Field(ge=0.0, le=7 * 86400.0)] = Field(description="s after gcs sim started")
    fault: FaultKind
    uav: str | None = Field(default=None, description="the fleet file's UAV id (every fault but boat_stop)")
    for_s: Annotated[float, Field(gt=0.0, le=3600.0)] = Field(default=5.0, description="gps_glitch, refuse_mode: s")
    offset_m: Annotated[list[float], Field(min_length=2, max_length=2)] = Field(
        default=[50.0, 0.0], description="gps_glitch: [east, north] m the reported position jumps by"
    )
    soc: Annotated[float, Field(ge=0.0, le=1.0)] = Field(default=0.3, description="battery: the charge it jumps to")
    count: Annotated[int, Field(ge=1, le=MAX_FLOOD_MESSAGES)] = Field(
        default=10_000, description="statustext_flood: how many STATUSTEXT (sent evenly over for_s)"
    )
    component: Annotated[int, Field(ge=1, le=255)] = Field(
        default=191, description="statustext_flood: the component id they come from (191: a companion computer)"
    )

    @model_validator(mode="after")
    def _names_a_uav(self) -> FaultEvent:
        if self.fault != "boat_stop" and not self.uav:
            raise ValueError(f"fault {self.fault} needs a uav")
        for value in self.offset_m:
            if abs(value) > 1e5:
                raise ValueError("offset_m: at most 100 km")
        return self


class Faults(_Strict):
    seed: int = Field(default=0, ge=0, le=2**31, description="seed of the links' random draws")
    links: list[LinkFaults] = Field(default_factory=list, max_length=256)
    events: list[FaultEvent] = Field(default_factory=list, max_length=MAX_FAULT_EVENTS)

    def for_endpoint(self, url: str) -> LinkFaults | None:
        """The link faults of an endpoint: its own entry, else the '*' one, else none."""
        own = [f for f in self.links if f.endpoint == url]
        every = [f for f in self.links if f.endpoint == "*"]
        return (own or every or [None])[0]


def load_faults(path: Path) -> Faults:
    """A faults file (the ``sim.faults`` section on its own). ValueError: what is wrong with it."""
    if not path.is_file():
        raise ValueError(f"{path}: no such file")
    if path.stat().st_size > MAX_FAULTS_FILE_BYTES:
        raise ValueError(f"{path}: larger than {MAX_FAULTS_FILE_BYTES} bytes")
    try:
        data = yaml.safe_load(path.read_text()) or {}
        return Faults.model_validate(data)
    except yaml.YAMLError as exc:
        raise ValueError(f"{path}: not YAML: {exc}") from None
    except ValidationError as exc:
        first = exc.errors()[0]
        where = ".".join(str(p) for p in first["loc"])
        raise ValueError(f"{path}: {where}: {first['msg']}") from None


class FaultyLink:
    """Datagrams through a bad link: each is lost, or delivered (once or twice) when it is due."""

    def __init__(self, faults: LinkFaults, stream: bool, seed: int) -> None:
        self.faults = faults
        self.stream = stream  # TCP: in order and whole, late only
        self.rng = np.random.default_rng(seed)
        self._queue: list[tuple[float, int, bytes]] = []
        self._order = itertools.count()
        self._last_due = -np.inf
        self.lost = self.duplicated = self.reordered = 0

    def put(self, data: bytes, now: float) -> None:
        f = self.faults
        if self.stream:
            due = max(now + f.latency_s, self._last_due)  # a stream keeps its order
            self._last_due = due
            heapq.heappush(self._queue, (due, next(self._order), data))
            return
        draw = self.rng.random(3)
        if draw[0] < f.loss:
            self.lost += 1
            return
        copies = 2 if draw[1] < f.duplicate else 1
        self.duplicated += copies - 1
        for copy in range(copies):
            jitter = f.jitter_s * (2.0 * self.rng.random() - 1.0)
            due = now + max(0.0, f.latency_s + jitter)
            if copy == 0 and draw[2] < f.reorder:  # held back: the next ones overtake it
                due += max(0.02, 2.0 * f.jitter_s)
                self.reordered += 1
            heapq.heappush(self._queue, (due, next(self._order), data))

    def due(self, now: float) -> list[bytes]:
        """What has arrived by ``now``, in arrival order."""
        out = []
        while self._queue and self._queue[0][0] <= now:
            out.append(heapq.heappop(self._queue)[2])
        return out

    def clear(self) -> None:
        self._queue.clear()
