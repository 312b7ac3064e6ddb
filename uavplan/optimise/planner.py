"""Library entry point: scenario -> solved plan -> ``result.json`` document."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from uavplan.arduplane.envelope import flight_envelope
from uavplan.errors import InfeasibleError
from uavplan.model.channel import LinkModel, link_model
from uavplan.model.scenario import Scenario
from uavplan.model.vehicle import params_for
from uavplan.optimise.fence import fence_of
from uavplan.optimise.flyable import solve_flyable
from uavplan.optimise.result import result_dict
from uavplan.optimise.solve import Solution, solve_fast, solve_paper
from uavplan.units import lin_to_db

__all__ = ["PlannerOutput", "plan_scenario"]

_FIX = {
    "max": "[uav] max_tx_power_dbm",
    "backhaul": "[tbs] tx_power_dbm (the backhaul)",
    "interference": "[channel] interference_limit_dbm",
    "energy": "[uav] energy_budget_j",
}


@dataclass(frozen=True, kw_only=True)
class PlannerOutput:
    """What :func:`plan_scenario` returns: the scenario as planned (the method may change its flight model),
    its link model, the optimiser's :class:`~uavplan.optimise.solve.Solution` and the ``result.json``
    document (a *plan*, in the project's one meaning of the word: trajectory and power for a scenario)."""

    scenario: Scenario
    model: LinkModel
    solution: Solution
    doc: dict[str, Any]


def _fenced_altitudes(model: LinkModel, scenario: Scenario) -> LinkModel:
    """The altitude band inside the fence's floor and ceiling ([airspace] floor_m, ceiling_m)."""
    a = scenario.airspace
    lo = max(model.altitude_min_m, a.floor_m) if a.floor_m else model.altitude_min_m
    hi = min(model.altitude_max_m, a.ceiling_m) if a.ceiling_m else model.altitude_max_m
    if not lo < hi:
        raise InfeasibleError(f"infeasible: [airspace] floor_m/ceiling_m leave no altitude of [uav] altitude_min_m .. "
                              f"altitude_max_m ({model.altitude_min_m:g} .. {model.altitude_max_m:g} m)")
    return dataclasses.replace(model, altitude_min_m=lo, altitude_max_m=hi) if (lo, hi) != (
        model.altitude_min_m, model.altitude_max_m) else model


def _airspace_doc(model: LinkModel, envelope, plan: Solution, fence, sv) -> dict[str, Any]:
    """result.json's ``airspace``: the least clearance of the flown representation, whether the fence bound the plan
    — a zone within 1 m of the clearance kept, or the plan worse than the same solve without the fence (a fence
    also binds by ruling out the starts that cross it, the plan then clear of it) — and, if so, what it cost."""
    rep = plan.representation
    assert rep is not None              # (an autopilot-model plan)
    least, zone = fence.least(*fence.densified(rep.points_m(plan.best.trajectory.pos_m), rep.user_m, rep.segments))
    free = solve_flyable(model, envelope, initial_blend=sv.initial_blend, max_iterations=sv.max_iterations,
                         tolerance=sv.tolerance, starts=sv.starts)
    cost_db = float(lin_to_db(free.best.min_snr) - lin_to_db(plan.best.min_snr))
    out: dict[str, Any] = {"zones": [z.name for z in fence.checked] + (
        ["stand-off of the protected vessels"] if fence.standoff_m > 0 else []),
        "clearance_kept_m": round(fence.clearance_m, 2), "least_clearance_m": round(least, 2), "nearest_zone": zone,
        "bound": bool(least <= fence.clearance_m + 1.0 or cost_db > BOUND_COST_DB)}
    if out["bound"]:
        out["unfenced_min_snr_db"] = round(float(lin_to_db(free.best.min_snr)), 4)
        out["cost_db"] = round(cost_db, 4)
    return out


BOUND_COST_DB = 0.01
"""A fence whose plan guarantees this much less than the same solve without it bound the plan."""


def plan_scenario(scenario: Scenario, *, method: str | None = None,
                  progress: Callable[[int], None] | None = None, params=None,
                  speed_cap_m_s: float | None = None, reach_m: float | None = None) -> PlannerOutput:
    """Solve a scenario with its ``[solver]`` settings (``method`` overrides the method).

    With ``[flight] model = "autopilot"`` the plan is made for the vehicle's ArduPilot
    parameters ``params`` (:class:`uavplan.model.vehicle.AutopilotParams`; default: the
    scenario's, on ArduPlane's defaults).  ``method = "paper"`` runs the seed paper's algorithm,
    which is defined on its idealised model: the scenario's flight model becomes ``"paper"``.

    ``speed_cap_m_s`` caps the service's leg airspeeds (true, the envelope's ceiling) below what the scenario and
    the vehicle allow (the battery's economy, :mod:`uavplan.app.battery_fit`); ``reach_m`` keeps the path within
    that horizontal distance of the launch site (a campaign's service flown for the fleet).

    Raises :class:`InfeasibleError` when the best plan's min SNR is below ``[ship] min_snr_db``.
    """
    method = method or scenario.solver.method
    if method != scenario.solver.method:
        scenario = scenario.replace(**{"solver.method": method})
    if method == "paper" and scenario.flight.model != "paper":
        scenario = scenario.replace(**{"flight.model": "paper"})
    model = link_model(scenario)
    sv = scenario.solver
    envelope = fence = None
    if scenario.flight.model == "autopilot":

        params = params or params_for(scenario)
        try:
            envelope = flight_envelope(scenario, params)
        except ValueError as exc:
            raise InfeasibleError(f"infeasible: {exc}; widen [uav] speed_min_m_s/speed_max_m_s or the "
                                  "vehicle's AIRSPEED_MIN/AIRSPEED_MAX") from None
        if speed_cap_m_s is not None and speed_cap_m_s < envelope.speed_max_m_s:
            if not speed_cap_m_s > envelope.speed_min_m_s:
                raise InfeasibleError(f"infeasible: a leg speed cap of {speed_cap_m_s:.1f} m/s is below the envelope's "
                                      f"floor {envelope.speed_min_m_s:.1f} m/s")
            envelope = dataclasses.replace(envelope, speed_max_m_s=float(speed_cap_m_s))
        fence = fence_of(scenario, envelope.position_margin_m, reach_m)
        model = _fenced_altitudes(model, scenario)
        plan = solve_flyable(model, envelope, initial_blend=sv.initial_blend, max_iterations=sv.max_iterations,
                             tolerance=sv.tolerance, starts=sv.starts, progress=progress, fence=fence)
    elif method == "paper":
        plan = solve_paper(model, initial_blend=sv.initial_blend, max_iterations=sv.max_iterations,
                           tolerance=sv.tolerance, bisection_steps=sv.bisection_steps, progress=progress)
    else:
        plan = solve_fast(model, initial_blend=sv.initial_blend, max_iterations=sv.max_iterations,
                          tolerance=sv.tolerance, trajectory_step=sv.trajectory_step, starts=sv.starts,
                          progress=progress)
    doc = result_dict(scenario, model, plan, params=params, envelope=envelope)
    if envelope is not None and fence is not None and scenario.airspace.fenced:
        doc["airspace"] = _airspace_doc(model, envelope, plan, fence, sv)
    if reach_m is not None:
        doc["flight"]["reach_m"] = float(reach_m)
    min_snr = plan.best.min_snr
    if min_snr < model.min_snr:
        worst = int(np.argmin([s["snr_db"] for s in doc["slots"]]))
        slot = doc["slots"][worst]
        limiter = slot["binding"]
        raise InfeasibleError(
            f"infeasible: the best plan reaches a min SNR of {float(lin_to_db(min_snr)):.2f} dB at slot "
            f"{worst} (t = {slot['t_s']:g} s), below [ship] min_snr_db = {scenario.ship.min_snr_db:g} dB; "
            f"the power there is limited by {limiter}: relax {_FIX.get(limiter, limiter)} "
            f"or lower [ship] min_snr_db")
    if envelope is not None and scenario.flight.clean_airspeed_floor:
        doc["flight"]["clean_airspeed_floor"] = _comfort_floor_cost(scenario, doc, params, speed_cap_m_s)
    return PlannerOutput(scenario=scenario, model=model, solution=plan, doc=doc)


def _comfort_floor_cost(scenario: Scenario, doc: dict, params, speed_cap_m_s: float | None) -> dict:
    """What ``[flight] clean_airspeed_floor`` costs this plan: the same scenario planned without the comfort floor
    (legs down to [uav] speed_min_m_s and AIRSPEED_MIN with its margin), its guarantee beside this one's."""
    try:
        free = plan_scenario(scenario.replace(**{"flight.clean_airspeed_floor": False}), params=params,
                             speed_cap_m_s=speed_cap_m_s).doc
    except InfeasibleError as exc:
        return {"cost_db": None, "without": str(exc)}
    return {"cost_db": round(free["min_snr_db"] - doc["min_snr_db"], 4), "min_snr_db_without": free["min_snr_db"],
            "min_rate_bps_hz_without": free["min_rate_bps_hz"],
            "speed_min_m_s_without": free["flight"]["envelope"]["speed_min_m_s"]}
