"""When the battery binds: spend it where the rate gains most, before refusing the plan.

A plan whose mission, flown in the forecast wind, does not come home with its reserve
(:func:`uavplan.arduplane.endurance.battery_refusal`) is planned again, economically, in two steps:

1. **The transit at its best-range airspeed**: the airspeed (EAS) in [floor, AIRSPEED_MAX] that draws the least
   charge per metre over the ground along the course from the launch to the service, in the forecast wind there
   (:func:`best_range_eas_m_s`: the energy model's level-flight current over the ground speed); the floor is
   AIRSPEED_MIN, or the airframe's clean airspeed (PERF_CLEAN_AIRSPEED) when it has one, plus 1 m/s.  The service
   is untouched: the rate is the same.  (Only when the user gave no ``--transit-speed``.)
2. **The service's legs capped**: the optimiser plans the service again with its leg airspeeds capped (the flight
   envelope's ceiling, :func:`uavplan.optimise.planner.plan_scenario`'s ``speed_cap_m_s``), the cap bisected
   towards the highest at which the flight fits (the propulsion current rises with the airspeed over the whole
   band of a fixed wing, so a cap bounds every leg's draw: a convex restriction of the energy constraint, solved
   by the same optimiser), and of the caps that fit the one whose plan guarantees most is kept — not always the
   highest: on a long service the SCA stops at its iteration cap, and a capped plan can end better than a faster
   one; a cap whose plan is as good as the refused one ends the search.  The plan trades its rate for the energy
   it has, and the summary says what the battery cost in dB.

If neither fits, the refusal names what was tried.  The recovery's own return (RTL flies AIRSPEED_CRUISE) is not
changed: a lower AIRSPEED_CRUISE, or ``[launch] recovery = "land"`` (flown home at the transit speed), is the
user's to choose, and the refusal says so.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from uavplan.arduplane.energy import current_a
from uavplan.arduplane.tecs import eas2tas
from uavplan.errors import InfeasibleError

__all__ = ["best_range_eas_m_s", "best_range_overrides", "BatteryFit", "fit_to_battery", "CAP_STEPS"]

CAP_STEPS = 6
"""Bisection steps on the service's speed cap (each a plan, an export and a flight): 1/64 of the band."""


def best_range_eas_m_s(params, air, course_en: np.ndarray, alt_amsl_m: float, lo_m_s: float, hi_m_s: float) -> float:
    """The EAS in [lo, hi] that draws the least charge per metre over the ground flying level along ``course_en``
    (a unit vector, east-north) at ``alt_amsl_m`` in the forecast ``air`` (0.05 m/s grid)."""
    eas = np.arange(lo_m_s, hi_m_s + 1e-9, 0.05)
    ratio = eas2tas(params, alt_amsl_m, air)
    tas = eas * ratio
    wind = np.asarray(air.wind_en_m_s(alt_amsl_m), dtype=float) if air is not None else np.zeros(2)
    course = np.asarray(course_en, dtype=float) / max(float(np.hypot(*course_en)), 1e-12)
    along = float(wind @ course)
    cross = float(wind[0] * course[1] - wind[1] * course[0])
    ground = along + np.sqrt(np.maximum(tas * tas - cross * cross, 0.0))
    amps = current_a(params, eas, tas, 0.0, 0.0, 0.0)
    cost = np.where(ground > 0.5, amps / np.maximum(ground, 0.5), np.inf)
    return float(eas[int(np.argmin(cost))])


@dataclass
class BatteryFit:
    """What fitting the plan to the battery chose, and what it cost."""

    export_options: dict
    transit_speed_m_s: float | None = None
    return_speed_m_s: float | None = None
    speed_cap_m_s: float | None = None
    rate_bps_hz: float | None = None               # the fitted plan's guaranteed minimum
    unconstrained_rate_bps_hz: float | None = None # the plan the battery could not fly
    unconstrained_consumed_mah: float | None = None
    tried: list[str] = field(default_factory=list)
    fitted: bool = False
    frugal: Any = None                             # the budget of the attempt that drew the least

    def _saw(self, run) -> None:
        if run is not None and (self.frugal is None or run.endurance.consumed_mah < self.frugal.consumed_mah):
            self.frugal = run.endurance

    def as_dict(self) -> dict[str, Any]:
        return {"limited_by_battery": True, "transit_speed_m_s": self.transit_speed_m_s,
                "return_speed_m_s": self.return_speed_m_s,
                "service_speed_cap_m_s": self.speed_cap_m_s,
                "min_rate_bps_hz": self.rate_bps_hz, "unconstrained_min_rate_bps_hz": self.unconstrained_rate_bps_hz,
                "unconstrained_consumed_mah": self.unconstrained_consumed_mah, "tried": list(self.tried),
                "description": self.describe()}

    def describe(self) -> str:
        parts = []
        if self.transit_speed_m_s is not None:
            parts.append(f"transit at its best-range airspeed {self.transit_speed_m_s:.1f} m/s")
        if self.return_speed_m_s is not None:
            parts.append(f"home in AUTO at {self.return_speed_m_s:.1f} m/s before the RTL")
        if self.speed_cap_m_s is not None:
            cost = ""
            if self.rate_bps_hz is not None and self.unconstrained_rate_bps_hz:
                cost = f" (min rate {self.rate_bps_hz:.3f} against {self.unconstrained_rate_bps_hz:.3f} bit/s/Hz)"
            parts.append(f"service legs capped at {self.speed_cap_m_s:.1f} m/s{cost}")
        return "the battery, not the radio, limited the plan: " + ", ".join(parts)


def _attempt(fit: BatteryFit, try_plan, label: str, say, *args):
    """One candidate: its run when it fits (recorded in ``fit.tried``), else None."""
    from uavplan.arduplane.endurance import battery_refusal

    try:
        run = try_plan(fit.export_options, *args)
    except InfeasibleError:
        run = None
    fit._saw(run)
    ok = run is not None and battery_refusal(run.endurance) is None
    fit.tried.append(f"{label}: " + ("infeasible" if run is None else
                     f"{run.endurance.consumed_mah:.0f} mAh, {run.outcome.doc['min_rate_bps_hz']:.3f} bit/s/Hz"
                     + (" (fits)" if ok else "")))
    say(f"battery: {label}: " + ("fits" if ok else "does not fit"))
    return run if ok else None


def best_range_overrides(scenario, params, exp) -> dict[str, float]:
    """The transit's (and an RTL recovery's flight home's) best-range airspeeds, as profile overrides."""
    frame, air, datum = scenario.frame, scenario.weather.air(), scenario.origin.alt_amsl_m
    home = np.asarray(frame.geodetic_to_local(*exp.home_geo), dtype=float)
    start = np.asarray(frame.geodetic_to_local(*exp.waypoints_geo[0]), dtype=float)
    end = np.asarray(frame.geodetic_to_local(*exp.waypoints_geo[-1]), dtype=float)
    floor = max(params.AIRSPEED_MIN, params.PERF_CLEAN_AIRSPEED) + 1.0
    out: dict[str, float] = {}
    if floor >= params.AIRSPEED_MAX:
        return out
    if float(np.hypot(*(start[:2] - home[:2]))) > 1.0:
        out["transit_speed_m_s"] = best_range_eas_m_s(params, air, start[:2] - home[:2],
                                                      datum + 0.5 * (home[2] + start[2]), floor, params.AIRSPEED_MAX)
    if scenario.launch.recovery == "rtl" and float(np.hypot(*(end[:2] - home[:2]))) > 1.0:
        out["return_speed_m_s"] = best_range_eas_m_s(params, air, home[:2] - end[:2],
                                                     datum + 0.5 * (end[2] + home[2] + params.RTL_ALTITUDE), floor,
                                                     params.AIRSPEED_MAX)
    return out


def _capped(fit: BatteryFit, first_run, try_plan, say, ceiling_m_s: float | None = None) -> BatteryFit:
    """The service's legs capped: the most frugal cap first (near the envelope's floor), then bisected towards its
    ceiling (the plan the battery could not fly) for the highest cap that still fits."""
    env = first_run.outcome.doc["flight"]["envelope"]
    floor, hi = float(env["speed_min_m_s"]), float(env["speed_max_m_s"])
    if ceiling_m_s is not None:          # the legs already capped (a campaign's service): the fit caps below
        hi = min(hi, float(ceiling_m_s))
    lo = floor + max(0.5, 0.1 * (hi - floor))     # at the very floor the envelope's headroom leaves no leg speed
    best = _attempt(fit, try_plan, f"legs <= {lo:.1f} m/s", say, lo) if lo < hi else None
    if best is None:
        return fit
    cap = lo

    def rate(run) -> float:
        return float(run.outcome.doc["min_rate_bps_hz"])

    for _ in range(CAP_STEPS):
        if hi - lo < 0.25 or rate(best) >= (fit.unconstrained_rate_bps_hz or float("inf")):
            break                  # (a capped plan as good as the one the battery refused: no cap does better)
        mid = 0.5 * (lo + hi)
        got = _attempt(fit, try_plan, f"legs <= {mid:.1f} m/s", say, mid)
        if got is not None:
            lo = mid
            if rate(got) > rate(best):      # the best rate of the caps that fit — a higher cap is not always
                best, cap = got, mid        # better: the SCA of a long service stops at its iteration cap
        else:
            hi = mid
    fit.speed_cap_m_s, fit.rate_bps_hz, fit.fitted = cap, rate(best), True
    return fit


def fit_to_battery(scenario, params, first_run, try_plan: Callable[..., Any], *,
                   export_options: dict | None, say: Callable[[str], None] | None = None,
                   ceiling_m_s: float | None = None) -> BatteryFit:
    """The economical plan of ``scenario`` (see the module docstring); ``fitted`` False when none fits.

    ``first_run`` is the pipeline run the battery could not fly (its export and endurance); ``try_plan(export_options,
    speed_cap_m_s=None)`` plans, exports and flies one candidate in memory and returns its run (it raises
    :class:`InfeasibleError` for a candidate that cannot be planned)."""
    say = say or (lambda text: None)
    fit = BatteryFit(export_options=dict(export_options or {}),
                     unconstrained_rate_bps_hz=first_run.outcome.doc["min_rate_bps_hz"],
                     unconstrained_consumed_mah=first_run.endurance.consumed_mah)
    given = ((export_options or {}).get("profile_overrides") or {}).get("transit_speed_m_s")
    overrides = {} if given is not None else best_range_overrides(scenario, params, first_run.export)
    if overrides:
        fit.transit_speed_m_s = overrides.get("transit_speed_m_s")
        fit.return_speed_m_s = overrides.get("return_speed_m_s")
        out = dict(export_options or {})
        out["profile_overrides"] = {**(out.get("profile_overrides") or {}), **overrides}
        fit.export_options = out
        what = ", ".join(f"{k.split('_')[0]} {v:.1f} m/s" for k, v in overrides.items())
        run = _attempt(fit, try_plan, f"best-range airspeeds ({what})", say)
        if run is not None:
            fit.rate_bps_hz, fit.fitted = run.outcome.doc["min_rate_bps_hz"], True
            return fit
    return _capped(fit, first_run, try_plan, say, ceiling_m_s)
