"""How long a sortie can stay on station, from a flight's battery budget: pure arithmetic.

A sortie spends its usable charge (capacity less the reserve) on three things: what does not depend on where the
ship is (takeoff, climb, the landing circuit), the flight out to its station and back (a charge per metre of the
launch site's distance to where the UAV serves from when the sortie starts and when it ends: the campaign predicts
it on the line from the TBS to the ship), and the service (a current on station).  A measured budget — the campaign's
probe plan, or a sortie the battery refused — gives the three, and the
sortie from any slot is then as long as its own distances allow: a ship sailing away shortens the sorties as it
goes, one coming back lengthens them again, instead of one length for the whole window.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Sequence

__all__ = ["SortieSizer", "MIN_TRANSIT_M"]

MIN_TRANSIT_M = 1000.0
"""Below this distance to the ship the budget's transit says little of the charge per metre: the service's
current at the cruise airspeed is taken instead."""


@dataclass(frozen=True)
class SortieSizer:
    """``slots(first)``: the longest sortie (planned slots, its handover included) on station from slot ``first``
    whose flight comes home with the reserve, x ``spare``."""

    usable_mah: float
    base_mah: float
    per_m_mah: float
    service_mah_s: float
    distance_m: tuple[float, ...]         # the launch site to the ship, per slot of the window
    slot_s: float
    spare: float

    @classmethod
    def from_budget(cls, budget: dict, distance_m: Sequence[float], first: int, last: int, slot_s: float, *,
                    spare: float, cruise_m_s: float, out_back_m: tuple[float, float] | None = None) -> "SortieSizer":
        """The sizer a budget (``EnduranceBudget.as_dict()``) of a flight serving slots ``first .. last`` implies
        (``out_back_m``: the flight's own distances out and back, when known; else ``distance_m`` there)."""
        phases, span = budget["phases_mah"], budget["phases_s"]["service"]
        service_mah_s = phases["service"] / max(span[1] - span[0], 1e-6)
        d_out, d_back = out_back_m or (float(distance_m[first]), float(distance_m[last]))
        per_m = (phases["transit"] / d_out if d_out >= MIN_TRANSIT_M
                 else service_mah_s / max(cruise_m_s, 1.0))
        fixed = budget["consumed_mah"] - phases["service"]
        if fixed - per_m * (d_out + d_back) < 0.0:     # the transit's rate over-counts: the whole flight's instead
            per_m = fixed / max(d_out + d_back, 1e-9)
        return cls(usable_mah=budget["capacity_mah"] - budget["reserve_mah"],
                   base_mah=max(0.0, fixed - per_m * (d_out + d_back)), per_m_mah=per_m,
                   service_mah_s=max(service_mah_s, 1e-9), distance_m=tuple(float(d) for d in distance_m),
                   slot_s=slot_s, spare=spare)

    def refitted(self, flights: Sequence[tuple[dict, float]]) -> "SortieSizer":
        """This sizer fitted to the budgets of sorties planned so far, each with its distance out and back [m]
        (``(budget, out_and_back_m)``): the flight there and back as a straight line in that distance (least
        squares, once the distances differ by MIN_TRANSIT_M — one point says nothing of the slope), the service's
        mean current."""
        if not flights:
            return self
        x = [float(d) for _, d in flights]
        y = [bud["consumed_mah"] - bud["phases_mah"]["service"] for bud, _ in flights]
        service_mah = sum(bud["phases_mah"]["service"] for bud, _ in flights)
        service_s = sum(bud["phases_s"]["service"][1] - bud["phases_s"]["service"][0] for bud, _ in flights)
        per_m = self.per_m_mah
        mean_x, mean_y = sum(x) / len(x), sum(y) / len(y)
        spread = sum((v - mean_x) ** 2 for v in x)
        if max(x) - min(x) >= MIN_TRANSIT_M and spread > 0:
            per_m = max(0.0, sum((a - mean_x) * (b - mean_y) for a, b in zip(x, y)) / spread)
        base = mean_y - per_m * mean_x
        if base < 0.0:                     # a line below the origin: the charge through it (no negative fixed part)
            base, per_m = 0.0, sum(a * b for a, b in zip(x, y)) / max(sum(a * a for a in x), 1e-9)
        return replace(self, base_mah=base, per_m_mah=per_m,
                       service_mah_s=max(service_mah / max(service_s, 1e-6), 1e-9))

    def at(self, distance_m: Sequence[float]) -> "SortieSizer":
        """The same battery flown from another site: ``distance_m`` that site's distance to the ship per slot."""
        return replace(self, distance_m=tuple(float(d) for d in distance_m))

    def there_and_back_mah(self, first: int, last: int) -> float:
        return self.base_mah + self.per_m_mah * (self.distance_m[first] + self.distance_m[last])

    def slots(self, first: int) -> int:
        """Planned slots from ``first`` (capped by the window's end); 0 when not even one fits."""
        n = len(self.distance_m)
        most = (self.usable_mah - self.base_mah) / self.service_mah_s * self.spare / self.slot_s
        for count in range(min(n - first, max(0, math.floor(most))), 0, -1):
            room = self.usable_mah - self.there_and_back_mah(first, first + count - 1)
            if count * self.slot_s <= room / self.service_mah_s * self.spare:
                return count
        return 0

    def describe(self) -> str:
        return (f"{self.usable_mah:.0f} mAh usable; {self.base_mah:.0f} mAh takeoff and landing, "
                f"{self.per_m_mah * 1000:.1f} mAh a km out and back, {self.service_mah_s * 60:.1f} mAh a minute on "
                f"station; {self.spare:.0%} of what is left")
