"""The ``autopilot`` flight model's solver: flyable waypoints and power with guarantees on the flown path.

Same shape as the ``fast`` method (:mod:`uavplan.optimise.solve`): closed-form power on a fixed
trajectory, one convex program per trajectory step, several flyable starts, monotone
acceptance — but on the waypoint representation of :mod:`uavplan.optimise.flown`, whose exact robust
bounds score every iterate.  The returned minimum SNR is the one *guaranteed* along the
flown path (every instant, arrivals up to tau off plan, the path within eps of the legs).
"""

from __future__ import annotations

import threading
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from uavplan.arduplane.envelope import FlightEnvelope
from uavplan.errors import InfeasibleError
from uavplan.model.channel import LinkModel
from uavplan.optimise.fence import zone_scale_m
from uavplan.optimise.flown import FlownRepresentation, ship_position_at
from uavplan.optimise.legstep import Entry, LegJointStep, LegJointStepCvxpy
from uavplan.optimise.power import PowerAllocation, closed_form_power
from uavplan.optimise.solve import SOLVER_OPTS, Run, Solution, monotone_sca
from uavplan.optimise.starts import balanced_blend
from uavplan.optimise.waypoints import LEG_TOL, Waypoints, leg_residuals, waypoint_starts
from uavplan.parallel import workers

__all__ = ["solve_flyable", "evaluate_flown_power", "entry_residual", "fence_violation", "fence_refusal"]


def evaluate_flown_power(rep: FlownRepresentation, pos_m: np.ndarray) -> PowerAllocation:
    """Closed-form optimal power on the flown representation of waypoints ``pos_m`` (T+1, 3)."""
    m = rep.model
    return closed_form_power(rep.gain(pos_m), rep.power_caps_w(pos_m), energy_budget_j=m.energy_budget_j,
                             slot_s=m.slot_s)


def _run(name: str, rep: FlownRepresentation, pos: np.ndarray) -> Run:
    alloc = evaluate_flown_power(rep, pos)
    return Run(name=name, trajectory=Waypoints(pos_m=pos), power_w=alloc.power_w, min_snr=alloc.min_snr,
               history_min_snr=[alloc.min_snr])


BACKTRACK_STEPS = 8
"""Halvings of a step that leaves the leg limits before the step is given up."""


def fence_violation(rep: FlownRepresentation, pos_m: np.ndarray, fence) -> float:
    """Relative violation of the airspace by waypoints ``pos_m`` (metres inside the fence's clearance per metre of
    it; 0 = clear), on the flown representation's points."""
    if fence is None:
        return 0.0
    pts, users = fence.densified(rep.points_m(pos_m), rep.user_m, rep.segments)
    return fence.violation_m(pts, users) / max(fence.clearance_m, 1.0)


def _fenced_starts(rep: FlownRepresentation, env: FlightEnvelope, cands: list[Run], fence, entry,
                   want: int) -> list[Run]:
    """The candidates that keep clear of the airspace; when fewer than ``want`` do, each one moved bodily (a
    translation keeps its leg limits in a wind uniform in the horizontal) by half, one, two and four zone sizes in
    eight directions, as many as clear it (the SCA then draws them back as far as the fence allows)."""
    clear = [c for c in cands if fence_violation(rep, c.trajectory.pos_m, fence) <= 1e-6]
    if len(clear) >= want or entry is not None:
        return clear
    scale = zone_scale_m(fence)
    for c in cands:
        if c in clear:
            continue
        moved = [m for m in (_drawn_in(rep, env, c, z, fence) for z in fence.zones if z.inclusion and z.is_circle)
                 if m is not None]
        for f in (0.5, 1.0, 2.0, 4.0):
            for a in np.arange(8) * np.pi / 4:
                pos = c.trajectory.pos_m + np.array([np.cos(a), np.sin(a), 0.0]) * f * scale
                if (fence_violation(rep, pos, fence) <= 1e-6
                        and max(leg_residuals(rep.model, env, pos).values()) <= LEG_TOL):
                    moved.append(_run(f"{c.name}, moved {f * scale:.0f} m clear of the airspace", rep, pos))
            if moved:
                break
        clear += sorted(moved, key=lambda r: -r.min_snr)[:2]
    return clear


def _drawn_in(rep: FlownRepresentation, env: FlightEnvelope, c: Run, zone, fence) -> Run | None:
    """Candidate ``c`` moved bodily towards the centre of an inclusion circle until its farthest point is inside it
    by the fence's clearance (a reach from the launch site: the ship's pattern flown nearer home); None when it
    does not fit or still breaks the fence."""
    pts = rep.points_m(c.trajectory.pos_m)[:, :2]
    centre = np.asarray(zone.center_m, dtype=float)
    mean = pts.mean(axis=0)
    far = float(np.max(np.linalg.norm(pts - centre, axis=1)))
    room = zone.radius_m - fence.clearance_m
    if far <= room:
        return None
    offset = mean - centre
    dist = float(np.hypot(*offset))
    if dist < 1e-6:
        return None
    unit = offset / dist
    lo, hi = 0.0, dist                 # the shortest pull along the line to the centre that fits (bisection)
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        if float(np.max(np.linalg.norm(pts - mid * unit - centre, axis=1))) <= room:
            hi = mid
        else:
            lo = mid
    shift = np.array([-unit[0] * hi, -unit[1] * hi, 0.0])
    pos = c.trajectory.pos_m + shift
    if fence_violation(rep, pos, fence) > 1e-6 or max(leg_residuals(rep.model, env, pos).values()) > LEG_TOL:
        return None
    return _run(f"{c.name}, drawn {hi:.0f} m in towards the launch site", rep, pos)


def fence_refusal(rep: FlownRepresentation, fence, starts) -> str:
    """Why no start is flyable inside the airspace: the zone the best of them enters most, for exit 3."""
    worst = []
    for name, pos in starts:
        least, zone = fence.least(rep.points_m(pos), rep.user_m)
        worst.append((least, zone, name))
    least, zone, name = max(worst, default=(float("-inf"), "", ""))
    return (f"infeasible: [airspace] leaves no flyable start — every pattern that follows the ship enters "
            f"{zone or 'a zone'} (the best, {name}, comes within {least:.0f} m of its boundary, "
            f"{fence.clearance_m:.0f} m kept); the service area is unservable inside this fence: widen the operating "
            "area or move the keep-out zones")


START_TOL = 10.0 * LEG_TOL
"""A re-plan's given start is kept when it breaks no leg limit by more than this (relative): see solve_flyable."""


def entry_residual(model: LinkModel, env: FlightEnvelope, pos_m: np.ndarray, entry: Entry | None) -> float:
    """The largest relative leg-limit violation of waypoints ``pos_m`` — with an ``entry``, of the leg into them
    too (its turn and speed change at the first waypoint) and of the pin (the first waypoint off it, per metre)."""
    if entry is None:
        return max(leg_residuals(model, env, pos_m).values())
    pin = float(np.linalg.norm(np.asarray(pos_m[0], dtype=float) - entry.first_m))
    full = np.vstack([entry.prev_m, np.asarray(pos_m, dtype=float)])
    return max(max(leg_residuals(model, env, full).values()), 0.0 if pin < 0.01 else pin)


def _within_limits(rep: FlownRepresentation, env: FlightEnvelope, ref_m: np.ndarray, step_m: np.ndarray,
                   entry: Entry | None = None, fence=None) -> np.ndarray | None:
    """The step if it keeps every leg limit exactly, else the longest of its halvings towards the (feasible)
    reference that does, None when none of BACKTRACK_STEPS does.  The SCA step bounds each leg's air displacement
    with the wind at the *reference's* altitudes; where the wind changes with altitude a step that climbs or
    sinks meets a slightly different wind, and the exact check can fail by a hair — a sheared forecast stalled
    every start at the first step (the small UAV 3.8 dB below a constant wind of the same speed)."""
    cand = step_m
    for _ in range(BACKTRACK_STEPS + 1):
        if entry_residual(rep.model, env, cand, entry) <= LEG_TOL and fence_violation(rep, cand, fence) <= 1e-6:
            return cand
        if not env.windy and fence is None:
            return None          # in still air the step's limits are exact: a violation is the solver's, not a wind's
        cand = 0.5 * (ref_m + cand)
    return None


TANGENT_LEAD = 4.0
"""How far ahead of the step the second try's leg tangents are taken (:func:`_sca`): the turn of each leg's direction
from the reference to the step, four times over."""
SLOW_GAIN = 0.01
"""The relative gain of a step below which it counts as slow; after SLOW_STEPS slow steps in a row (a crawl, not the
last step or two before convergence), each step is tried a second time with its tangents led."""
SLOW_STEPS = 2


def _air_directions(rep: FlownRepresentation, env: FlightEnvelope, pos_m: np.ndarray) -> np.ndarray:
    """(T, 3) unit directions of the legs of ``pos_m`` through the air (the forecast wind at their altitudes)."""
    legs = np.diff(np.asarray(pos_m, dtype=float), axis=0)
    if env.windy:
        legs = legs - env.leg_winds_m(pos_m, rep.model.slot_s)
    return legs / np.maximum(np.linalg.norm(legs, axis=1), 1e-12)[:, None]


def _sca(rep: FlownRepresentation, env: FlightEnvelope, step: LegJointStep | LegJointStepCvxpy, start: Run, *,
         max_iterations: int,
         tolerance: float, progress=None, entry: Entry | None = None, fence=None) -> Run:
    """The monotone SCA from ``start``.  A leg on the speed floor (``|d| >= v_min dt``, stated by its tangent at the
    reference's direction) turns in a step only as far as flying faster pays for (a turn by phi costs v_min phi^2/2):
    a pattern that must turn many legs a little, as a long sortie's orbit re-shaping round a drifting ship, crawls
    (0.02 dB a step over 50 steps).  So after SLOW_STEPS steps in a row that gain less than SLOW_GAIN, each step is
    tried a second time from the same reference with the tangents taken TANGENT_LEAD times as far along the turn the
    first try made — still a restriction of the same limits, so its answer keeps them — and the better of the two,
    scored by the exact robust bound, is kept (the 279-slot sortie: 0.069 dB from one such step against 0.017).
    While the led try wins, the next step first tries the last step's turn once more (one solve instead of two); two
    led tries in a row that lose end them for the run."""
    run = Run(name=start.name, trajectory=start.trajectory, power_w=start.power_w, min_snr=start.min_snr,
              history_min_snr=[start.min_snr])
    if not start.min_snr > 0:         # a start that guarantees nothing (or NaN): nothing to improve from
        return run
    lead = {"slow": 0, "losses": 0, "prev": None, "momentum": False}

    def scored(pos_m):
        cand = _within_limits(rep, env, run.trajectory.pos_m, pos_m, entry, fence)
        if cand is None:
            return None
        alloc = evaluate_flown_power(rep, cand)
        return (cand, alloc.power_w), alloc.min_snr

    def led_try(ref_m, turn, factor):
        u0 = _air_directions(rep, env, ref_m)
        w = u0 + factor * turn
        out = step.solve(ref_m, run.min_snr, directions=w / np.linalg.norm(w, axis=1)[:, None])
        return scored(out.pos_m) if out.ok else None

    def solve():
        ref_m = run.trajectory.pos_m
        if lead["momentum"] and lead["prev"] is not None:   # the last step's turn once more, from here
            turn = _air_directions(rep, env, ref_m) - _air_directions(rep, env, lead["prev"])
            got = led_try(ref_m, turn, 1.0)
            if got is not None and got[1] > run.min_snr:
                return _Led(got)
            lead["momentum"] = False
        return step.solve(ref_m, run.min_snr)

    def candidate(out):
        ref_m = run.trajectory.pos_m
        if isinstance(out, _Led):
            best = out.best
        else:
            best = scored(out.pos_m)
            if best is not None and lead["slow"] >= SLOW_STEPS and lead["losses"] < 2:
                turn = _air_directions(rep, env, best[0][0]) - _air_directions(rep, env, ref_m)
                second = led_try(ref_m, turn, TANGENT_LEAD)
                if second is not None and second[1] > best[1]:
                    best, lead["losses"], lead["momentum"] = second, 0, True
                else:
                    lead["losses"] += 1
        if best is not None and best[1] > 0:
            slow = (best[1] - run.min_snr) / best[1] < SLOW_GAIN
            lead["slow"] = lead["slow"] + 1 if slow else 0
            lead["prev"] = ref_m
        return best

    def keep(point, q: float) -> None:
        pos, power_w = point
        run.trajectory, run.power_w, run.min_snr = Waypoints(pos_m=pos), power_w, q

    monotone_sca(run, start.min_snr, solve, candidate, keep, max_iterations=max_iterations, tolerance=tolerance,
                 progress=progress)
    return run


class _Led:
    """A step made with led tangents and already scored (:func:`_sca`): ``best`` is its (point, min SNR)."""

    ok, status = True, "optimal"

    def __init__(self, best) -> None:
        self.best = best


def _baselines(model: LinkModel, rep: FlownRepresentation, env: FlightEnvelope, first: Run,
               cands: list[Run]) -> dict[str, Run]:
    """fly-over (above the ship at z_min, optimal power; not necessarily flyable), power-only
    (the first flyable start, optimal power) and the operator's loop (the better of the flyable starts
    that follow the ship at the lowest allowed altitude — straight above it when the ship is fast
    enough, else a loop drifting with it or S-turns along its track —, optimal power), all scored on
    the flown representation.  It is one of the starts, so the plan is at least as good by construction."""
    t = np.arange(model.slots + 1) * model.slot_s
    over = ship_position_at(model, t)
    over[:, 2] = model.altitude_min_m + env.altitude_margin_m
    fly = _run("flyover", rep, over)
    power_only = Run(name="power_only", trajectory=first.trajectory, power_w=first.power_w, min_snr=first.min_snr,
                     history_min_snr=[first.min_snr])
    out = {"flyover": fly, "power_only": power_only}
    loop = max((c for c in cands if c.name.startswith(("fly-over", "weave"))), key=lambda c: c.min_snr, default=None)
    if loop is not None:
        out["operator_loop"] = Run(name="operator_loop", trajectory=loop.trajectory, power_w=loop.power_w,
                                   min_snr=loop.min_snr, history_min_snr=[loop.min_snr])
    return out


def solve_flyable(model: LinkModel, envelope: FlightEnvelope, *, initial_blend: float = 0.5,
                  max_iterations: int = 50, tolerance: float = 1e-3, starts: int = 2, progress=None,
                  assembly: str = "direct", entry: Entry | None = None,
                  start_points: list[tuple[str, np.ndarray]] | None = None, fence=None) -> Solution:
    """Flyable waypoints and power maximising the guaranteed minimum SNR on the flown path.

    The candidate starts (:func:`uavplan.optimise.waypoints.waypoint_starts`: blends, orbits) are
    scored with the exact robust power; the SCA runs from the ``starts`` best and the best plan
    over all candidates and runs is returned.  ``assembly = "cvxpy"`` takes each step through the cvxpy
    reference formulation (:class:`~uavplan.optimise.legstep.LegJointStepCvxpy`, one run at a time) instead
    of the direct Clarabel assembly — the same plans, for benchmarks and tests.

    A re-plan from a flying vehicle (:mod:`uavplan.optimise.replan`) gives the leg it is on (``entry``: the first
    waypoint pinned, the first leg's turn and speed change against it) and its own candidate starts
    (``start_points``, e.g. the rest of the old plan); the candidates that break a limit are dropped.
    """
    tb = time.perf_counter()
    rep = FlownRepresentation(model, envelope)
    fractions = {initial_blend: f"blend {initial_blend:.2f}", 1.0: "fly-over", 0.75: "blend 0.75", 0.5: "blend 0.50"}
    balanced = balanced_blend(model)
    if all(abs(balanced - f) > 0.02 for f in fractions):
        fractions[balanced] = f"balanced blend {balanced:.2f}"
    if start_points is None:
        cands = [_run(name, rep, pos) for name, pos in waypoint_starts(model, envelope, fractions)]
    else:
        # a start given (the rest of the old plan: flyable when it was planned, to LEG_TOL on its own slots) is kept
        # within START_TOL: its limits recomputed from the leg the vehicle is on differ by rounding (1.009e-6)
        cands = [_run(name, rep, pos) for name, pos in start_points
                 if entry_residual(model, envelope, pos, entry) <= START_TOL]
    if fence is not None:
        cands = _fenced_starts(rep, envelope, cands, fence, entry, starts)
        if not cands:
            raise InfeasibleError(fence_refusal(rep, fence, waypoint_starts(model, envelope, fractions)))
    if not cands and start_points is not None:
        raise InfeasibleError("no flyable start for the re-plan: every candidate breaks a leg limit from the leg the "
                              "vehicle is on")
    if not cands:
        wind = (f" in the forecast wind ({envelope.air.describe()}: no pattern keeps the airspeed in the band "
                "while following the ship over the ground)" if envelope.windy and envelope.air is not None else "")
        raise InfeasibleError(
            "no flyable start: the airframe's speed range, turn and speed-change limits admit no waypoint pattern "
            f"for {model.slot_s:g} s slots (speed {envelope.speed_min_m_s:.1f}-{envelope.speed_max_m_s:.1f} m/s)"
            f"{wind}; widen [uav] speed_min_m_s/speed_max_m_s or the autopilot's AIRSPEED_MIN/MAX")
    baselines = _baselines(model, rep, envelope, cands[0], cands)
    t0 = time.perf_counter()
    if assembly not in ("direct", "cvxpy"):
        raise ValueError(f"assembly = {assembly!r}: 'direct' or 'cvxpy'")
    if (entry is not None or fence is not None) and assembly != "direct":
        raise ValueError("a re-plan's entry leg and the airspace are written for the direct assembly only")
    step = (LegJointStep(model, rep, solver_opts=SOLVER_OPTS, entry=entry, fence=fence) if assembly == "direct" else
            LegJointStepCvxpy(model, rep, solver_opts=SOLVER_OPTS))
    order = sorted(range(len(cands)), key=lambda i: -cands[i].min_snr)
    chosen = order[:starts]
    # the weave behind a slow ship is always refined too: it is the pattern that keeps up with the ship, and
    # the starts chosen by their first score stay as they were (no scene loses a start it had)
    chosen += [i for i, c in enumerate(cands) if c.name.startswith("weave") and i not in chosen]
    runs = list(cands)
    lock = threading.Lock()

    def tick(k: int) -> None:
        if progress is not None:
            with lock:
                progress(k)

    def refine(i: int) -> Run:
        return _sca(rep, envelope, step, cands[i], max_iterations=max_iterations, tolerance=tolerance, progress=tick,
                    entry=entry, fence=fence)

    # the runs from different starts are independent: the same plans one after the other or side by side
    n_workers = min(workers(), len(chosen)) if assembly == "direct" else 1   # cvxpy's parameters are shared state
    if n_workers > 1:
        with ThreadPoolExecutor(max_workers=n_workers, thread_name_prefix="uavplan-sca") as pool:
            for i, run in zip(chosen, pool.map(refine, chosen)):
                runs[i] = run
    else:
        for i in chosen:
            runs[i] = refine(i)
    best = max(runs, key=lambda r: r.min_snr)
    return Solution(method="fast", best=best, runs=runs, baselines=baselines, solve_time_s=time.perf_counter() - t0,
                    baselines_time_s=t0 - tb, solver_calls=step.solves, representation=rep)
