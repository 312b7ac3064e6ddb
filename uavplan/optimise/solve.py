"""The alternation of power and trajectory steps: ``fast`` and ``paper`` methods -> :class:`Solution`.

``paper`` (Tables II and III): for l = 1..L0, the power LP (eq. 6) on the previous
trajectory, then the trajectory subproblem (eq. 2) by bisection on Q over feasibility SOCPs
(eq. 28) from ``[0, U0]``; stop when the relative change of Q is below epsilon.  The plan
returned is the paper's (P^l, c^l).  Two details the tables leave open are fixed as:
U0 uses the smallest possible UAV-ship distance ``z_min - z_ship`` (the paper writes
``z_min``, which is not an upper bound when the ship's antenna is above sea level), and the
bisection returns its largest *feasible* Q (step 7 would otherwise return an untested
midpoint).

``fast`` (docs/MODEL.md §3): closed-form power step and one convex program per trajectory
step (no bisection), from several feasible starts; an iterate is accepted only if it
improves the min SNR (monotone), and the best run wins.  The trajectory step is either the
the fixed-power "minimise r" SOCP (``trajectory_step="fixed_power"``; provably the
same optimum as the paper's bisection for the same power) or, by default, the joint step
of :class:`~uavplan.optimise.trajectory.JointStep`, which lets the power follow the trajectory
inside the step and so does not stall where the alternation of two blocks does.  The power
of the returned plan is the closed-form optimum on the returned trajectory, so backhaul,
interference, power and energy hold exactly.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Callable

import numpy as np

from uavplan.errors import SolverError
from uavplan.model.channel import LinkModel
from uavplan.model.kinematics import Trajectory, kinematic_residuals
from uavplan.optimise.power import PowerAllocation, PowerLP, closed_form_power
from uavplan.optimise.starts import balanced_blend, blend_start
from uavplan.optimise.trajectory import JointStep, TrajectoryStep

if TYPE_CHECKING:
    from uavplan.optimise.flown import FlownRepresentation
    from uavplan.optimise.waypoints import Waypoints

__all__ = ["SOLVER_OPTS", "Run", "Solution", "solve_fast", "solve_paper", "evaluate_power",
           "baseline_runs", "KINEMATIC_TOL"]

SOLVER_OPTS = {"solver": "CLARABEL"}   # cvxpy.CLARABEL
"""Solver settings shared by every convex problem of both methods (Clarabel defaults)."""

KINEMATIC_TOL = 1e-6
"""Relative kinematic residual above which a solver iterate is rejected."""


def evaluate_power(model: LinkModel, traj: Trajectory) -> PowerAllocation:
    """Closed-form optimal power on a fixed trajectory."""
    return closed_form_power(model.access_gain(traj.pos_m), model.power_caps_w(traj.pos_m),
                             energy_budget_j=model.energy_budget_j, slot_s=model.slot_s)


@dataclass(kw_only=True)
class Run:
    """One alternation from one start.

    name : str — which start ("blend 0.50", "fly-over", ...)
    trajectory : Trajectory — best trajectory found
    power_w : (T,) float — its power schedule [W]
    min_snr : float — its min SNR (linear)
    history_min_snr : list of float — min SNR after each outer iteration (index 0 = start)
    iterations : int — outer iterations performed
    """

    name: str
    trajectory: Trajectory | Waypoints      # Waypoints: the autopilot model's (uavplan.optimise.flyable)
    power_w: np.ndarray
    min_snr: float
    history_min_snr: list[float] = field(default_factory=list)
    iterations: int = 0
    statuses: list[str] = field(default_factory=list)


@dataclass(kw_only=True)
class Solution:
    """Output of a solve: the winning run plus bookkeeping of the whole solve."""

    method: str
    best: Run
    runs: list[Run]
    baselines: dict[str, Run]
    solve_time_s: float
    baselines_time_s: float
    solver_calls: int
    representation: FlownRepresentation | None = None   # the autopilot model's (uavplan.optimise.flown)


def _improves(new: float, old: float) -> bool:
    return new > old * (1.0 + 1e-12)


def monotone_sca(run: Run, q: float, solve: Callable[[], Any], candidate: Callable[[Any], tuple[Any, float] | None],
                 keep: Callable[[Any, float], None], *, max_iterations: int, tolerance: float, progress=None) -> float:
    """The SCA's outer loop, for every formulation: up to ``max_iterations`` steps, each ``solve()`` (its outcome
    has ``.ok`` and ``.status``, recorded in ``run``), then ``candidate(outcome)`` — the step's point and its min
    SNR, or None when it is not feasible — kept (``keep(point, q)``, the history grows) only when it improves the
    min SNR; stops at the first failed, infeasible or non-improving step, or when the relative gain falls below
    ``tolerance``.  Returns the last min SNR kept (``q`` when none was)."""
    for _ in range(max_iterations):
        out = solve()
        run.statuses.append(out.status)
        run.iterations += 1
        if progress is not None:
            progress(1)
        if not out.ok:
            break
        cand = candidate(out)
        if cand is None:
            break
        point, cand_q = cand
        if not _improves(cand_q, q):
            break
        gain = (cand_q - q) / cand_q
        q = cand_q
        keep(point, q)
        run.history_min_snr.append(q)
        if gain < tolerance:
            break
    return q


def _feasible(model: LinkModel, traj: Trajectory) -> bool:
    return max(kinematic_residuals(model, traj).values()) <= KINEMATIC_TOL


def _sca_fast(model: LinkModel, step, start: Trajectory, name: str, *,
              max_iterations: int, tolerance: float, fixed_power_w: np.ndarray | None = None,
              progress=None) -> Run:
    """Monotone SCA from ``start`` with the closed-form power step after every trajectory step.

    ``step`` is a :class:`JointStep` or a minmax :class:`TrajectoryStep`.  With
    ``fixed_power_w`` the power never changes (trajectory-only baseline).
    """
    traj = start

    def power_of(t: Trajectory) -> tuple[np.ndarray, float]:
        if fixed_power_w is not None:
            return fixed_power_w, float(np.min(fixed_power_w * model.access_gain(t.pos_m)))
        alloc = evaluate_power(model, t)
        return alloc.power_w, alloc.min_snr

    power_w, q = power_of(traj)
    run = Run(name=name, trajectory=traj, power_w=power_w, min_snr=q, history_min_snr=[q])

    def solve():
        return step.solve(run.trajectory, run.min_snr) if isinstance(step, JointStep) else \
            step.solve_minmax(run.trajectory, run.power_w)

    def candidate(out):
        if not _feasible(model, out.trajectory):
            return None
        cand_power_w, cand_q = power_of(out.trajectory)
        return (out.trajectory, cand_power_w), cand_q

    def keep(point, cand_q: float) -> None:
        run.trajectory, run.power_w = point
        run.min_snr = cand_q

    monotone_sca(run, q, solve, candidate, keep, max_iterations=max_iterations, tolerance=tolerance,
                 progress=progress)
    return run


def baseline_runs(model: LinkModel, *, initial_blend: float, max_iterations: int, tolerance: float,
                  step: TrajectoryStep | None = None) -> dict[str, Run]:
    """The comparison baselines (docs/MODEL.md §3).

    * ``flyover`` — above the ship at z_min, optimal power;
    * ``power_only`` — the initial trajectory, optimal power;
    * ``trajectory_only`` — the constant power ``min(P_max, E0/(T*dt))``, lowered to the
      largest constant that the initial trajectory's backhaul and interference caps allow,
      with the trajectory optimised by the fast SCA.
    """
    step = step or TrajectoryStep(model, mode="minmax", linearization="norm", solver_opts=SOLVER_OPTS)
    out: dict[str, Run] = {}
    for name, fraction in (("flyover", 1.0), ("power_only", initial_blend)):
        traj = blend_start(model, fraction, solver_opts=SOLVER_OPTS)
        alloc = evaluate_power(model, traj)
        out[name] = Run(name=name, trajectory=traj, power_w=alloc.power_w, min_snr=alloc.min_snr,
                        history_min_snr=[alloc.min_snr])
    start = blend_start(model, initial_blend, solver_opts=SOLVER_OPTS)
    caps = model.power_caps_w(start.pos_m)
    const_w = min(model.max_power_w, model.energy_budget_j / (model.slots * model.slot_s),
                  float(np.min(caps["backhaul"])), float(np.min(caps["interference"])))
    out["trajectory_only"] = _sca_fast(model, step, start, "trajectory_only", max_iterations=max_iterations,
                                       tolerance=tolerance, fixed_power_w=np.full(model.slots, const_w))
    return out


def candidate_starts(model: LinkModel, *, initial_blend: float) -> list[tuple[str, Trajectory]]:
    """The fast method's feasible candidate starts (docs/MODEL.md §3): the paper's initial
    trajectory, the fly-over, blends 3/4 and 1/2, and the blend that balances access and
    backhaul SNR."""
    fractions = {initial_blend: f"blend {initial_blend:.2f}", 1.0: "fly-over", 0.75: "blend 0.75",
                 0.5: "blend 0.50"}
    balanced = balanced_blend(model)
    if all(abs(balanced - f) > 0.02 for f in fractions):
        fractions[balanced] = f"balanced blend {balanced:.2f}"
    return [(name, blend_start(model, f, solver_opts=SOLVER_OPTS)) for f, name in fractions.items()]


def solve_fast(model: LinkModel, *, initial_blend: float = 0.5, max_iterations: int = 50,
               tolerance: float = 1e-3, trajectory_step: str = "joint", starts: int = 2,
               single_start: bool = False, extra_starts=(), progress=None) -> Solution:
    """The fast method: closed-form power step, one SOCP per trajectory step, multi-start.

    Every candidate start (see :func:`candidate_starts`, plus the trajectory-only baseline's
    result and ``extra_starts``) is evaluated with the closed-form power; the SCA runs from
    the ``starts`` best of them, and the best plan over all candidates and runs is returned
    — so the result is never worse than any baseline.  ``single_start=True`` runs from the
    initial trajectory alone (for comparisons with the paper's method from the same start).
    """
    tb = time.perf_counter()
    fixed = TrajectoryStep(model, mode="minmax", linearization="norm", solver_opts=SOLVER_OPTS)
    baselines = baseline_runs(model, initial_blend=initial_blend, max_iterations=max_iterations,
                              tolerance=tolerance, step=fixed)
    t0 = time.perf_counter()
    step: JointStep | TrajectoryStep
    if trajectory_step == "joint":
        step = JointStep(model, solver_opts=SOLVER_OPTS)
    elif trajectory_step == "fixed_power":
        step = fixed
    else:
        raise ValueError(f"trajectory_step = {trajectory_step!r}: use 'joint' or 'fixed_power'")
    calls_before = fixed.solves
    cands = candidate_starts(model, initial_blend=initial_blend)
    if single_start:
        cands, starts = cands[:1], 1
    else:
        trajectory_only = baselines["trajectory_only"].trajectory
        assert isinstance(trajectory_only, Trajectory)      # (the paper model's baselines)
        cands.append(("trajectory-only result", trajectory_only))
        cands.extend(extra_starts)
    scored = []
    for name, traj in cands:
        alloc = evaluate_power(model, traj)
        scored.append(Run(name=name, trajectory=traj, power_w=alloc.power_w, min_snr=alloc.min_snr,
                          history_min_snr=[alloc.min_snr]))
    order = sorted(range(len(scored)), key=lambda i: -scored[i].min_snr)
    runs = list(scored)
    for i in order[:starts]:
        runs[i] = _sca_fast(model, step, cands[i][1], scored[i].name, max_iterations=max_iterations,
                            tolerance=tolerance, progress=progress)
    best = max(runs, key=lambda r: r.min_snr)
    calls = step.solves if step is not fixed else fixed.solves - calls_before
    return Solution(method="fast", best=best, runs=runs, baselines=baselines,
                    solve_time_s=time.perf_counter() - t0, baselines_time_s=t0 - tb, solver_calls=calls)


def _bisection(model: LinkModel, step: TrajectoryStep, traj: Trajectory, power_w: np.ndarray, *,
               steps: int, tolerance: float, statuses: list[str]):
    """Table III: the largest Q in [0, U0] whose feasibility SOCP (eq. 28) is solvable."""
    z_gap_m = np.maximum(model.altitude_min_m - model.ship_m[:, 2], 1e-3)
    upper = float(np.min(power_w * model.access_coef * z_gap_m ** -model.exponent))
    lower = 0.0
    best = None
    for _ in range(steps):
        target = 0.5 * (upper + lower)
        out = step.solve_feasibility(traj, power_w, target)
        statuses.append(out.status)
        cand = out.trajectory if out.ok else None
        if cand is not None and _feasible(model, cand):
            lower, best = target, cand
        else:
            upper = target
        if lower > 0 and (upper - lower) / lower < tolerance:
            break
    return best, lower


def solve_paper(model: LinkModel, *, initial_blend: float = 0.5, max_iterations: int = 50,
                tolerance: float = 1e-3, bisection_steps: int = 50, progress=None) -> Solution:
    """The seed paper's algorithm (Tables II and III), with the same solver settings."""
    tb = time.perf_counter()
    baselines = baseline_runs(model, initial_blend=initial_blend, max_iterations=max_iterations,
                              tolerance=tolerance)
    t0 = time.perf_counter()
    step = TrajectoryStep(model, mode="feasibility", linearization="squared", solver_opts=SOLVER_OPTS)
    lp = PowerLP(model.slots, energy_budget_j=model.energy_budget_j, slot_s=model.slot_s,
                 solver_opts=SOLVER_OPTS)
    traj = blend_start(model, initial_blend, solver_opts=SOLVER_OPTS)
    run = Run(name=f"blend {initial_blend:.2f}", trajectory=traj, power_w=np.zeros(model.slots), min_snr=0.0)
    q_prev = 0.0
    for _ in range(max_iterations):
        run.iterations += 1
        power_w = lp.solve(model.access_gain(traj.pos_m), model.power_caps_w(traj.pos_m))
        new_traj, q = _bisection(model, step, traj, power_w, steps=bisection_steps, tolerance=tolerance,
                                 statuses=run.statuses)
        if progress is not None:
            progress(1)
        if new_traj is None:  # no feasible Q found: the previous trajectory stays (it is feasible)
            new_traj, q = traj, float(np.min(power_w * model.access_gain(traj.pos_m)))
        traj = new_traj
        run.trajectory, run.power_w = traj, power_w
        run.min_snr = float(np.min(power_w * model.access_gain(traj.pos_m)))
        run.history_min_snr.append(run.min_snr)
        if q > 0 and abs(q - q_prev) / q < tolerance:
            break
        q_prev = q
    if run.min_snr <= 0:
        raise SolverError("paper method: no feasible iterate was found")
    return Solution(method="paper", best=run, runs=[run], baselines=baselines,
                    solve_time_s=time.perf_counter() - t0, baselines_time_s=t0 - tb,
                    solver_calls=step.solves + lp.solves)
