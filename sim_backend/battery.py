"""A simulated vehicle's battery: it drains in the air by the fleet's power model, charges on a pad."""

from __future__ import annotations

from dataclasses import dataclass

from gcs.battery.energy import PowerModel
from gcs.battery.pads import ChargeModel


@dataclass
class Battery:
    """A battery that drains in the air (the fleet's power model) and charges on the ground."""

    power: PowerModel
    charge: ChargeModel
    soc: float = 1.0
    charging: bool = False
    _on_pad_s: float = 0.0

    def step(self, dt: float, airborne: bool, speed: float, charging: bool = False) -> None:
        """Drain in the air; charge on a pad of the USV (``charging``); on the deck, neither."""
        if airborne:
            used = float(self.power.energy_wh(dt, speed)) / self.power.capacity_wh
            self.soc = max(0.0, self.soc - used)
        self.charging = charging and not airborne
        if not self.charging:
            self._on_pad_s = 0.0
            return
        self._on_pad_s += dt
        if self.charge.swap_time_s is not None:
            if self._on_pad_s >= self.charge.swap_time_s:
                self.soc = 1.0
        else:
            self.soc = self.charge.soc_after(self.soc, dt)

    @property
    def capacity_wh(self) -> float:
        return self.power.capacity_wh

    @property
    def energy_wh(self) -> float:
        return self.soc * self.power.capacity_wh

    @property
    def remaining(self) -> float:
        return self.soc

    @property
    def voltage(self) -> float:
        return 10.5 + 2.1 * self.soc  # a 3S pack, 12.6 V full

    def current(self, airborne: bool) -> float:
        if airborne:
            return self.power.hover_w / self.voltage
        if not self.charging or self.soc >= 1.0:
            return 0.0
        return -self.power.capacity_wh * 3600.0 / self.charge.charge_time_s / self.voltage
