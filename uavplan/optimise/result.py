"""The plan result: :class:`~uavplan.optimise.solve.Solution` -> ``result.json`` (schema ``uavplan.result/1``) and back.

``result.json`` is a contract (docs/MODEL.md §9): other tools (``uavplan export``, ``uavplan
check``) read it.  It carries the full scenario, so a result file is self-contained.

Top-level keys: ``schema``, ``uavplan_version``, ``method``, ``min_snr_db``,
``min_rate_bps_hz``, ``min_throughput_mbit_s``, ``iterations``, ``history_min_snr_db``,
``solve_time_s``, ``baselines_time_s``, ``solver_calls``, ``slot_s``, ``start``, ``starts``,
``energy_used_j``, ``slots`` (one object per slot: ``index``, ``t_s``, ``uav_m``,
``uav_velocity_m_s``, ``ship_m``, ``power_w``, ``power_dbm``, ``snr_db``, ``rate_bps_hz``,
``backhaul_snr_db``, ``interference_dbm``, ``binding``), ``uav_acceleration_m_s2`` (T-1
rows), ``baselines`` (``flyover``, ``power_only``, ``trajectory_only``: ``min_snr_db``,
``min_rate_bps_hz``), ``constraints`` (max relative violation per constraint family, the
tolerance, and ``satisfied``), ``flight`` (informative: the minimum speed between slot
samples) and ``scenario``.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from uavplan import __version__
from uavplan.errors import InputError, ScenarioError, read_text_file
from uavplan.model.channel import LinkModel
from uavplan.model.kinematics import Trajectory, kinematic_residuals
from uavplan.model.rate import ergodic_rate
from uavplan.model.scenario import Scenario, scenario_from_dict, scenario_to_dict
from uavplan.model.vehicle import AutopilotParams, airspeed_sensor, check_param_table
from uavplan.optimise.power import combined_cap
from uavplan.optimise.solve import Solution
from uavplan.optimise.waypoints import leg_residuals
from uavplan.output import dump_json
from uavplan.units import lin_to_db, w_to_dbm
from uavplan.voyage.tracks import datetime_text

__all__ = ["SCHEMA", "CONSTRAINT_TOL", "constraint_residuals", "result_dict", "write_result",
           "PlanResult", "read_result", "min_speed_between_slots_m_s"]

SCHEMA = "uavplan.result/1"
CONSTRAINT_TOL = 1e-6
"""Largest relative constraint violation a returned plan may have."""

BASELINE_DESCRIPTIONS = {
    "flyover": "UAV above the ship at z_min, optimal power",
    "power_only": "initial trajectory, optimal power",
    "operator_loop": "what an operator would fly: following the ship at the lowest allowed altitude (above it, or a "
                     "loop drifting with it or S-turns along its track when it is slower than the speed floor), "
                     "optimal power, the same guarantee",
    "trajectory_only": "constant power min(P_max, E0/(T*dt)) (capped on the initial trajectory), "
                       "optimised trajectory",
}


def constraint_residuals(model: LinkModel, traj: Trajectory, power_w: np.ndarray) -> dict[str, float]:
    """Max relative violation of every constraint family of the paper's problem (eq. 22)."""
    res = kinematic_residuals(model, traj)
    snr = model.snr(traj.pos_m, power_w)
    res["power_max"] = float(max(0.0, np.max(power_w) / model.max_power_w - 1.0))
    res["power_nonnegative"] = float(max(0.0, -np.min(power_w) / model.max_power_w))
    res["energy"] = float(max(0.0, np.sum(power_w) * model.slot_s / model.energy_budget_j - 1.0))
    res["backhaul"] = float(max(0.0, np.max(snr / model.backhaul_snr(traj.pos_m)) - 1.0))
    res["interference"] = float(max(0.0, np.max(model.interference_w(traj.pos_m, power_w))
                                    / model.interference_limit_w - 1.0))
    return res


def min_speed_between_slots_m_s(traj: Trajectory, slot_s: float) -> float:
    """Minimum of ||v_t + a_t*tau|| over tau in [0, dt] and all slots [m/s].

    The optimizer constrains the speed at the slot samples; under constant acceleration the
    speed between samples can dip below both ends.  Reported, not constrained.
    """
    v, a = traj.vel_m_s[:-1], traj.acc_m_s2
    aa = np.sum(a * a, axis=1)
    tau = np.where(aa > 0, -np.sum(v * a, axis=1) / np.where(aa > 0, aa, 1.0), 0.0)
    tau = np.clip(tau, 0.0, slot_s)
    inner = np.linalg.norm(v + a * tau[:, None], axis=1)
    return float(min(np.min(inner, initial=np.inf), np.min(np.linalg.norm(traj.vel_m_s, axis=1))))


def _binding(model: LinkModel, traj: Trajectory, power_w: np.ndarray) -> list[str]:
    """Which constraint limits each slot's power: a cap name, "energy" or "none"."""
    cap_w, which = combined_cap(model.power_caps_w(traj.pos_m))
    return [str(w) if p >= c * (1 - 1e-6) else "energy" for p, c, w in zip(power_w, cap_w, which)]


def _r(x: float | np.floating | np.ndarray, digits: int = 6) -> float:
    return float(round(float(x), digits))


def _baselines_doc(model: LinkModel, plan: Solution) -> dict[str, Any]:
    out = {}
    for name, run in plan.baselines.items():
        out[name] = {
            "min_snr_db": _r(lin_to_db(run.min_snr)) if run.min_snr > 0 else None,
            "min_rate_bps_hz": _r(ergodic_rate(run.min_snr, model.rician_k)),
            "description": BASELINE_DESCRIPTIONS.get(name, name),
        }
    return out


def _flyable_result(scenario: Scenario, model: LinkModel, plan: Solution, params, envelope) -> dict[str, Any]:
    """The document of an ``autopilot``-model plan: waypoints, guaranteed and per-sample minima."""
    rep = plan.representation
    assert rep is not None              # an autopilot-model plan has its flown representation
    best = plan.best
    wp = best.trajectory.pos_m
    power_w = best.power_w
    dt = model.slot_s
    snr = power_w * rep.gain(wp)                             # guaranteed access SNR, per slot
    bh = rep.backhaul_snr(wp)
    end_to_end = rep.guaranteed_snr(wp, power_w)
    rate = ergodic_rate(end_to_end, model.rician_k)
    sample_snr = power_w * model.access_coef * np.linalg.norm(wp[:-1] - model.ship_m, axis=1) ** -model.exponent
    sample_bh = (model.backhaul_coef * np.linalg.norm(wp[:-1] - model.tbs_m, axis=1) ** -model.exponent
                 if model.backhaul_kind == "tbs" else np.full(model.slots, model.satellite_backhaul_snr))
    sample_e2e = np.minimum(sample_snr, sample_bh)
    interference_w = rep.worst_interference_w(wp, power_w)
    cap_w, which = combined_cap(rep.power_caps_w(wp))
    binding = [str(w) if p >= c * (1 - 1e-6) else "energy" for p, c, w in zip(power_w, cap_w, which)]
    vel = np.diff(wp, axis=0) / dt
    acc = np.diff(vel, axis=0) / dt
    res = leg_residuals(model, envelope, wp)
    res["power_max"] = float(max(0.0, np.max(power_w) / model.max_power_w - 1.0))
    res["power_nonnegative"] = float(max(0.0, -np.min(power_w) / model.max_power_w))
    res["energy"] = float(max(0.0, np.sum(power_w) * dt / model.energy_budget_j - 1.0))
    res["backhaul"] = float(max(0.0, np.max(snr / bh) - 1.0))
    res["interference"] = float(max(0.0, np.max(interference_w) / model.interference_limit_w - 1.0))
    slots = []
    for k in range(model.slots):
        slots.append({
            "index": k, "t_s": _r(k * dt), "uav_m": [_r(x, 4) for x in wp[k]],
            "uav_velocity_m_s": [_r(x, 6) for x in vel[k]], "ship_m": [_r(x, 4) for x in model.ship_m[k]],
            "satellite_users_m": [[_r(x, 4) for x in p] for p in model.satellite_m[k]],
            "power_w": float(power_w[k]), "power_dbm": _r(w_to_dbm(power_w[k])),
            "snr_db": _r(lin_to_db(snr[k])), "rate_bps_hz": _r(rate[k]),
            "snr_at_waypoint_db": _r(lin_to_db(sample_snr[k])),
            "backhaul_snr_db": _r(lin_to_db(bh[k])), "interference_dbm": _r(w_to_dbm(interference_w[k])),
            "binding": binding[k],
        })
    q = float(np.min(end_to_end))
    q_sample = float(np.min(sample_e2e))
    worst = max(res.values())
    return {
        "schema": SCHEMA, "uavplan_version": __version__, "method": plan.method,
        "min_snr_db": _r(lin_to_db(q)),
        "min_rate_bps_hz": _r(ergodic_rate(q, model.rician_k)),
        "min_snr_at_samples_db": _r(lin_to_db(q_sample)),
        "min_rate_at_samples_bps_hz": _r(ergodic_rate(q_sample, model.rician_k)),
        "min_throughput_mbit_s": _r(ergodic_rate(q, model.rician_k) * scenario.channel.bandwidth_hz / 1e6),
        "iterations": best.iterations,
        "history_min_snr_db": [_r(lin_to_db(x)) for x in best.history_min_snr],
        "solve_time_s": _r(plan.solve_time_s, 4), "baselines_time_s": _r(plan.baselines_time_s, 4),
        "solver_calls": plan.solver_calls, "slot_s": dt, "start": best.name,
        "starts": [{"name": r.name, "min_snr_db": _r(lin_to_db(r.min_snr)) if r.min_snr > 0 else None,
                    "iterations": r.iterations} for r in plan.runs],
        "energy_used_j": _r(np.sum(power_w) * dt),
        "slots": slots,
        "end_waypoint_m": [_r(x, 4) for x in wp[-1]],
        "uav_acceleration_m_s2": [[_r(x, 6) for x in row] for row in acc],
        "baselines": {name: {**b, "flyable": bool(max(leg_residuals(model, envelope,
                                                                    plan.baselines[name].trajectory.pos_m).values())
                                                  <= CONSTRAINT_TOL)}
                      for name, b in _baselines_doc(model, plan).items()},
        "constraints": {**{k: float(v) for k, v in res.items()}, "tolerance": CONSTRAINT_TOL,
                        "satisfied": bool(worst <= CONSTRAINT_TOL)},
        "flight": {
            "model": "autopilot",
            "guarantee": ("min over every instant of every slot of min(access, backhaul) SNR, for waypoint "
                          "arrivals up to timing_margin_s off plan and the flown path within position_margin_m "
                          "of the straight legs"),
            "envelope": {k: _r(v, 4) for k, v in envelope.as_dict().items()},
            "ship_speed_m_s": _r(rep.ship_speed_m_s, 4),
            "window_points": rep.n_points,
            "parameters": params.as_dict() if params is not None else None,
            "airspeed_sensor": airspeed_sensor(params) if params is not None else None,
        },
        "scenario": scenario_to_dict(scenario),
    }


def utc_text(scenario: Scenario, t_s: float | None) -> str | None:
    """ISO 8601 UTC of ``t_s`` seconds after the service start (None without ``[time] start_utc``)."""
    if scenario.start_unix_s is None or t_s is None:
        return None

    return datetime_text(scenario.start_unix_s + float(t_s))


def _with_utc(doc: dict[str, Any], scenario: Scenario) -> dict[str, Any]:
    """``start_utc``/``end_utc`` and each slot's ``utc`` (null without ``[time] start_utc``)."""
    doc["start_utc"] = utc_text(scenario, 0.0)
    doc["end_utc"] = utc_text(scenario, scenario.duration_s)
    for slot in doc["slots"]:
        slot["utc"] = utc_text(scenario, slot["t_s"])
    return doc


def result_dict(scenario: Scenario, model: LinkModel, plan: Solution, *, params=None, envelope=None) -> dict[str, Any]:
    """The ``uavplan.result/1`` document of a plan; with a ``[weather]`` other than still air at ISA, its
    ``weather`` records the air the plan was made for (wind layers, temperature, uncertainty, source)."""
    doc = _with_utc(_result_dict(scenario, model, plan, params=params, envelope=envelope), scenario)
    if not scenario.weather.still_isa:
        air = scenario.weather.air()
        doc["weather"] = {**air.as_dict(), "description": air.describe()}
    return doc


def _result_dict(scenario: Scenario, model: LinkModel, plan: Solution, *, params=None, envelope=None) -> dict[str, Any]:
    if plan.representation is not None:
        return _flyable_result(scenario, model, plan, params, envelope)
    best = plan.best
    traj = best.trajectory
    assert isinstance(traj, Trajectory)     # the paper model's (a flyable plan has its representation)
    power_w = best.power_w
    snr = model.snr(traj.pos_m, power_w)
    rate = ergodic_rate(snr, model.rician_k)
    backhaul = model.backhaul_snr(traj.pos_m)
    interference_w = np.max(model.interference_w(traj.pos_m, power_w), axis=1)
    binding = _binding(model, traj, power_w)
    residuals = constraint_residuals(model, traj, power_w)
    min_snr = float(np.min(snr))
    slots = []
    for k in range(model.slots):
        slots.append({
            "index": k,
            "t_s": _r(model.times_s[k]),
            "uav_m": [_r(x, 4) for x in traj.pos_m[k]],
            "uav_velocity_m_s": [_r(x, 6) for x in traj.vel_m_s[k]],
            "ship_m": [_r(x, 4) for x in model.ship_m[k]],
            "satellite_users_m": [[_r(x, 4) for x in p] for p in model.satellite_m[k]],
            "power_w": float(power_w[k]),
            "power_dbm": _r(w_to_dbm(power_w[k])),
            "snr_db": _r(lin_to_db(snr[k])),
            "rate_bps_hz": _r(rate[k]),
            "backhaul_snr_db": _r(lin_to_db(backhaul[k])),
            "interference_dbm": _r(w_to_dbm(interference_w[k])),
            "binding": binding[k],
        })
    baselines = _baselines_doc(model, plan)
    worst = max(residuals.values())
    return {
        "schema": SCHEMA,
        "uavplan_version": __version__,
        "method": plan.method,
        "min_snr_db": _r(lin_to_db(min_snr)),
        "min_rate_bps_hz": _r(ergodic_rate(min_snr, model.rician_k)),
        "min_throughput_mbit_s": _r(ergodic_rate(min_snr, model.rician_k) * scenario.channel.bandwidth_hz / 1e6),
        "iterations": best.iterations,
        "history_min_snr_db": [_r(lin_to_db(q)) for q in best.history_min_snr],
        "solve_time_s": _r(plan.solve_time_s, 4),
        "baselines_time_s": _r(plan.baselines_time_s, 4),
        "solver_calls": plan.solver_calls,
        "slot_s": model.slot_s,
        "start": best.name,
        "starts": [{"name": r.name, "min_snr_db": _r(lin_to_db(r.min_snr)), "iterations": r.iterations}
                   for r in plan.runs],
        "energy_used_j": _r(np.sum(power_w) * model.slot_s),
        "slots": slots,
        "uav_acceleration_m_s2": [[_r(x, 6) for x in row] for row in traj.acc_m_s2],
        "baselines": baselines,
        "constraints": {**{k: float(v) for k, v in residuals.items()}, "tolerance": CONSTRAINT_TOL,
                        "satisfied": bool(worst <= CONSTRAINT_TOL)},
        "flight": {"model": "paper",
                   "speed_min_between_slots_m_s": _r(min_speed_between_slots_m_s(traj, model.slot_s))},
        "scenario": scenario_to_dict(scenario),
    }


def write_result(path: Path, doc: dict[str, Any]) -> None:
    """Write ``result.json`` (UTF-8, indented, no NaN)."""
    Path(path).write_text(dump_json(doc, indent=1) + "\n", encoding="utf-8")


@dataclass(frozen=True, kw_only=True)
class PlanResult:
    """A plan read back from ``result.json``.

    scenario : Scenario
    times_s : (T,) float — slot times [s]
    pos_m : (T, 3) float — UAV positions [m], local frame
    vel_m_s : (T, 3) float — UAV velocities [m/s]
    acc_m_s2 : (T-1, 3) float — accelerations [m/s^2]
    power_w : (T,) float — transmit power [W]
    ship_m : (T, 3) float — ship positions [m], local frame
    min_rate_bps_hz, min_snr_db : float
    """

    scenario: Scenario
    times_s: np.ndarray
    pos_m: np.ndarray
    vel_m_s: np.ndarray
    acc_m_s2: np.ndarray
    power_w: np.ndarray
    ship_m: np.ndarray
    min_rate_bps_hz: float
    min_snr_db: float
    method: str
    end_pos_m: np.ndarray | None = None
    flight_model: str = "paper"
    params: AutopilotParams | None = None    # the vehicle an autopilot-model plan was made for
    envelope: dict | None = None    # its flight envelope (result.json's flight.envelope)
    economy: dict | None = None     # the airspeeds a plan fitted to its battery flies home and out at
                                    # (transit_speed_m_s, return_speed_m_s: result.json's endurance.fit), for the
                                    # exporter

    @property
    def waypoints_m(self) -> np.ndarray:
        """(T+1, 3) waypoints of an ``autopilot``-model plan, (T, 3) slot positions of a ``paper`` one."""
        return self.pos_m if self.end_pos_m is None else np.vstack([self.pos_m, self.end_pos_m])

    @property
    def trajectory(self) -> Trajectory:
        return Trajectory(pos_m=self.pos_m, vel_m_s=self.vel_m_s, acc_m_s2=self.acc_m_s2)


def _economy(doc: dict[str, Any]) -> dict | None:
    """The transit and return airspeeds of a plan fitted to its battery (``endurance.fit``), None otherwise."""
    fit = (doc.get("endurance") or {}).get("fit") or {}
    speeds = {k: float(fit[k]) for k in ("transit_speed_m_s", "return_speed_m_s") if fit.get(k) is not None}
    return speeds or None


def read_result(source: str | Path | dict[str, Any]) -> PlanResult:
    """Read a ``result.json`` file, or a result document in memory (what :func:`write_result` would
    write: it is read through its JSON text, so both give the same plan to the bit); errors name the
    file and the missing or bad key."""
    if isinstance(source, dict):
        p = Path("<result document>")
        doc = json.loads(dump_json(source, indent=1))
    else:
        p = Path(source)
        try:
            doc = json.loads(read_text_file(p, InputError, "result file"))
        except json.JSONDecodeError as exc:
            raise InputError(f"{p}:{exc.lineno}:{exc.colno}: not valid JSON: {exc.msg}") from None
    if not isinstance(doc, dict) or doc.get("schema") != SCHEMA:
        raise InputError(f"{p}: not a uavplan result (expected \"schema\": \"{SCHEMA}\"); "
                         "write one with 'uavplan plan'")
    try:
        scenario = scenario_from_dict(doc["scenario"], source=f"{p} [scenario]")
        slots = doc["slots"]
        times_s = np.array([s["t_s"] for s in slots], dtype=float)
        pos_m = np.array([s["uav_m"] for s in slots], dtype=float)
        vel_m_s = np.array([s["uav_velocity_m_s"] for s in slots], dtype=float)
        power_w = np.array([s["power_w"] for s in slots], dtype=float)
        ship_m = np.array([s["ship_m"] for s in slots], dtype=float)
        acc = np.array(doc["uav_acceleration_m_s2"], dtype=float).reshape(-1, 3)
        end = doc.get("end_waypoint_m")
        end_pos = None if end is None else np.array(end, dtype=float).reshape(3)
        model_name = str(doc.get("flight", {}).get("model", "paper"))
        params = None
        if doc.get("flight", {}).get("parameters"):
            params = AutopilotParams(**check_param_table(doc["flight"]["parameters"], f"{p} [flight] parameters"))
        data = PlanResult(scenario=scenario, times_s=times_s, pos_m=pos_m, vel_m_s=vel_m_s, acc_m_s2=acc,
                          power_w=power_w, ship_m=ship_m, min_rate_bps_hz=float(doc["min_rate_bps_hz"]),
                          min_snr_db=float(doc["min_snr_db"]), method=str(doc["method"]), end_pos_m=end_pos,
                          flight_model=model_name, params=params,
                          envelope=doc.get("flight", {}).get("envelope"),
                          economy=_economy(doc))
    except KeyError as exc:
        raise InputError(f"{p}: missing key {exc.args[0]!r} in result file") from None
    except (TypeError, ValueError) as exc:
        if isinstance(exc, ScenarioError):
            raise
        raise InputError(f"{p}: malformed result file: {exc}") from None
    n = scenario.time.slots
    if pos_m.shape != (n, 3) or vel_m_s.shape != (n, 3) or acc.shape != (n - 1, 3) or power_w.shape != (n,):
        raise InputError(f"{p}: slot arrays do not match [time] slots = {n}")
    if not all(math.isfinite(x) for x in np.concatenate([pos_m.ravel(), vel_m_s.ravel(), power_w])):
        raise InputError(f"{p}: non-finite number in slots")
    return data

