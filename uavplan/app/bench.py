"""Solver benchmark: the paper's bisection method vs the fast reformulation, side by side.

Each row solves the paper preset at a given slot count T (dt = 600 s / T, so the service
time stays 600 s) with both methods in the same process and prints wall time, min SNR,
iterations and solver calls, and the speed ratio paper/fast.  Times exclude the baselines,
which both methods compute identically.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Sequence

from uavplan.app.pipeline import run_pipeline
from uavplan.arduplane.flight import fly_mission
from uavplan.arduplane.mission import Mission, MissionItem, home_item
from uavplan.model.channel import link_model
from uavplan.model.rate import ergodic_rate, ergodic_rate_mc
from uavplan.model.scenario import PRESETS, Scenario
from uavplan.model.vehicle import params_for
from uavplan.optimise.solve import solve_fast, solve_paper
from uavplan.units import db_to_lin, lin_to_db

__all__ = ["bench_solvers", "format_solver_bench", "bench_flyable", "format_flyable_bench", "plan_and_fly"]


@dataclass(frozen=True)
class SolverRow:
    slots: int
    variant: str
    time_s: float
    min_snr_db: float
    iterations: int
    solver_calls: int


VARIANTS = {
    "paper": lambda m: solve_paper(m),
    "fast": lambda m: solve_fast(m),
    "fast, 1 start": lambda m: solve_fast(m, single_start=True),
    "fast, fixed-power step, 1 start": lambda m: solve_fast(m, trajectory_step="fixed_power", single_start=True),
}


def bench_solvers(slot_counts=(10, 100, 600), *, paper_max_slots: int = 600, repeats: int = 1,
                  scenario=None, progress=print) -> list[SolverRow]:
    """Run every variant at every T; the paper method only up to ``paper_max_slots``."""
    base = scenario or PRESETS["paper"]
    rows = []
    for n in slot_counts:
        sc = base.replace(**{"time.slots": n, "time.slot_s": base.duration_s / n})
        model = link_model(sc)
        for name, fn in VARIANTS.items():
            if name == "paper" and n > paper_max_slots:
                continue
            best = None
            for _ in range(repeats):
                t0 = time.perf_counter()
                plan = fn(model)
                wall = time.perf_counter() - t0
                t = min(plan.solve_time_s, wall)
                if best is None or t < best[0]:
                    best = (t, plan)
            assert best is not None             # (repeats >= 1)
            t, plan = best
            rows.append(SolverRow(n, name, t, float(lin_to_db(plan.best.min_snr)), plan.best.iterations,
                                  plan.solver_calls))
            if progress:
                progress(f"  T = {n:4d}  {name:<32s} {t:8.3f} s")
    return rows


def format_solver_bench(rows: list[SolverRow]) -> str:
    lines = [f"{'T':>5s} {'method':<32s} {'time [s]':>9s} {'min SNR [dB]':>13s} {'iters':>6s} {'calls':>6s} "
             f"{'paper/this':>11s}"]
    for r in rows:
        paper = next((p for p in rows if p.slots == r.slots and p.variant == "paper"), None)
        ratio = f"{paper.time_s / r.time_s:10.1f}x" if paper else "         --"
        lines.append(f"{r.slots:5d} {r.variant:<32s} {r.time_s:9.3f} {r.min_snr_db:13.3f} {r.iterations:6d} "
                     f"{r.solver_calls:6d} {ratio}")
    return "\n".join(lines)


def bench_rate(n_values: int = 2000, *, k: float = 31.3) -> list[tuple[str, float, float]]:
    """(method, seconds per 1000 evaluations, max |difference| vs the series [bit/s/Hz])."""
    import numpy as np
    from scipy import integrate, stats

    snr = db_to_lin(np.linspace(-10.0, 45.0, n_values))
    t0 = time.perf_counter()
    ergodic_rate(snr, k)
    t_series = (time.perf_counter() - t0) / n_values * 1000
    sub = snr[:: max(1, n_values // 40)]
    scale = 2 * (1 + k)

    def quad(s):
        f = lambda x: np.log2(1 + s * x) * scale * stats.ncx2.pdf(scale * x, 2, 2 * k)  # noqa: E731
        return integrate.quad(f, 0, 5, limit=200)[0] + integrate.quad(f, 5, np.inf, limit=200)[0]

    t0 = time.perf_counter()
    q = np.array([quad(s) for s in sub])
    t_quad = (time.perf_counter() - t0) / sub.size * 1000
    t0 = time.perf_counter()
    mc, _ = ergodic_rate_mc(sub, k, rounds=1000, rng=1)
    t_mc = (time.perf_counter() - t0) / sub.size * 1000
    ref = ergodic_rate(sub, k)
    return [("series (uavplan.model.rate)", t_series, 0.0),
            ("adaptive quadrature (scipy)", t_quad, float(np.max(np.abs(q - ref)))),
            ("Monte Carlo, 1000 rounds (the paper)", t_mc, float(np.max(np.abs(mc - ref))))]


def bench_sim() -> list[tuple[str, float, int, float]]:
    """(flight, simulated seconds, steps, wall seconds) of a 600 s timed mission at 50 Hz."""

    sc = PRESETS["paper"]
    frame = sc.frame
    items = [MissionItem(command=178, frame=2, param2=30.0, param3=-1.0)]
    for k in range(20):
        lat, lon, _ = frame.local_to_geodetic(900.0 * (k + 1), 150.0 * (k % 2), 0.0)
        items.append(MissionItem(command=16, frame=3, latitude_deg=float(lat), longitude_deg=float(lon),
                                 altitude_m=0.0))
    mission = Mission(items=tuple(items), home=home_item(sc.origin.lat_deg, sc.origin.lon_deg, 0.0))
    params = params_for(sc, overrides={"AIRSPEED_CRUISE": 30.0})
    best = None
    for _ in range(3):
        t0 = time.perf_counter()
        track = fly_mission(mission, frame, params, dt_s=0.02)
        wall = time.perf_counter() - t0
        best = wall if best is None else min(best, wall)
    assert best is not None
    return [("600 s timed mission, 20 waypoints, 50 Hz", float(track.t_s[-1]), track.steps, best)]


def run_all(*, quick: bool = False, progress=print) -> str:
    """The full benchmark report: solvers, ergodic rate, simulator — ratios side by side."""
    import os
    import platform

    lines = [f"uavplan bench — {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}", "",
             "solvers (paper preset, 600 s service, dt = 600 s / T; times exclude the shared baselines):"]
    rows = bench_solvers((10, 100) if quick else (10, 100, 600), repeats=1 if quick else 3, progress=progress)
    lines.append(format_solver_bench(rows))
    lines += ["", "ergodic rate, K = 31.3, SNR -10..45 dB:",
              f"{'method':<40s} {'ms / 1000 evaluations':>22s} {'max |diff| vs series':>22s} "
              f"{'slower than series':>19s}"]
    rate_rows = bench_rate(500 if quick else 2000)
    for name, t, err in rate_rows:
        lines.append(f"{name:<40s} {t * 1e3:22.2f} {err:22.2e} {t / rate_rows[0][1]:18.0f}x")
    lines += ["", "simulator:", f"{'flight':<42s} {'sim [s]':>8s} {'steps':>7s} {'wall [s]':>9s} {'x real time':>12s}"]
    for name, sim_s, steps, wall in bench_sim():
        lines.append(f"{name:<42s} {sim_s:8.1f} {steps:7d} {wall:9.3f} {sim_s / wall:12.0f}")
    lines += ["", "the cost of the guarantee (min SNR: the paper's model at its samples vs the autopilot model's "
              "guaranteed minimum along the flown path; seeded random scenes):"]
    lines.append(format_flyable_bench(bench_flyable(2 if quick else 10, progress=progress)))
    return "\n".join(lines)


@dataclass(frozen=True)
class FlyableRow:
    """One scenario planned on both flight models (and optionally flown by the simulator)."""

    name: str
    model: str
    min_snr_samples_db: float
    min_snr_guaranteed_db: float | None
    rate_planned_bps_hz: float
    rate_flown_bps_hz: float | None
    worst_timing_s: float | None
    verdict: str | None
    plan_s: float
    check_s: float | None


def plan_and_fly(scenario, name: str, *, fly: bool = True) -> FlyableRow:
    """Plan ``scenario`` (its own [flight] model), export it and, with ``fly``, run the check."""
    run = run_pipeline(scenario, params=params_for(scenario), check=fly, export=fly)
    doc = run.outcome.doc
    flyable = doc["flight"]["model"] == "autopilot"
    samples = doc["min_snr_at_samples_db"] if flyable else doc["min_snr_db"]
    row = dict(name=name, model=doc["flight"]["model"], min_snr_samples_db=samples,
               min_snr_guaranteed_db=doc["min_snr_db"] if flyable else None,
               rate_planned_bps_hz=doc["min_rate_bps_hz"], rate_flown_bps_hz=None, worst_timing_s=None, verdict=None,
               plan_s=run.wall_s["plan"], check_s=None)
    if fly:
        assert run.check is not None            # (flown)
        d = run.check.doc
        errs = [w["error_s"] for w in d["waypoints"] if w["error_s"] is not None]
        row.update(rate_flown_bps_hz=d["min_rate_flown_bps_hz"], worst_timing_s=max(errs, key=abs) if errs else None,
                   verdict=d["verdict"], check_s=run.wall_s["check"], rate_planned_bps_hz=d["min_rate_planned_bps_hz"])
    return FlyableRow(**row)


def small_uav_scenes(n: int, base: Scenario) -> list[tuple[str, Scenario]]:
    """``n`` seeded small-UAV scenes from ``base`` (the small-UAV example): slow ships (6-12 m/s, below its 14 m/s
    speed floor), short slots (10-20 s, 15-25 of them) and close protected users (0.8-2 km, alternating sides)."""
    import numpy as np

    rng = np.random.default_rng(2026)
    out = []
    for k in range(n):
        speed, slot = rng.uniform(6.0, 12.0), float(rng.choice([10.0, 15.0, 20.0]))
        slots = int(rng.integers(15, 26))
        heading = rng.uniform(0.0, 2 * np.pi)
        start = np.array([3000.0, 500.0, 5.0])
        end = start + np.array([np.cos(heading), np.sin(heading), 0.0]) * speed * (slots - 1) * slot
        out.append((f"seed {k}", base.replace(**{"time.slots": slots, "time.slot_s": slot,
                                                 "satellite_users.offset_m": float(rng.uniform(800.0, 2000.0)),
                                                 "ship.start_m": start.tolist(), "ship.end_m": end.tolist()})))
    return out


def bench_flyable(scenes: int = 10, *, fly: bool = False, progress=print,
                  extra: Sequence[tuple[str, Scenario]] = ()) -> list[tuple[FlyableRow, FlyableRow]]:
    """The cost of the guarantee: each scene on the paper's model and on the autopilot model.

    Scenes: the default scenario, then ``scenes`` seeded random scenes of the paper's Fig. 8
    kind (a protected user 8 km away in a random direction per slot; P_max and I0 drawn), then the
    ``extra`` (name, scenario) pairs.  With ``fly`` both plans are exported and flown by the simulator as well.
    """
    import numpy as np

    rng = np.random.default_rng(2026)
    cases = [("default", PRESETS["paper"])]
    for k in range(scenes):
        cases.append((f"scene {k + 1}", PRESETS["paper"].replace(**{
            "satellite_users.pattern": "random", "solver.seed": int(rng.integers(1, 10_000)),
            "uav.max_tx_power_dbm": float(rng.choice([26.0, 30.0, 34.0, 38.0])),
            "channel.interference_limit_dbm": float(rng.choice([-60.0, -55.0, -50.0]))})))
    cases += list(extra)
    out = []
    for name, sc in cases:
        progress(f"  {name}")
        paper = plan_and_fly(sc.replace(**{"flight.model": "paper"}), name, fly=fly)
        flyable = plan_and_fly(sc, name, fly=fly)
        out.append((paper, flyable))
    return out


def format_flyable_bench(rows: list[tuple[FlyableRow, FlyableRow]]) -> str:
    flown = rows and rows[0][0].verdict is not None
    head = (f"{'scene':<10s} {'paper model [dB]':>16s} {'autopilot, samples':>18s} {'guaranteed [dB]':>15s} "
            f"{'cost [dB]':>9s} {'plan paper [s]':>14s} {'plan autopilot [s]':>18s} {'ratio':>6s}")
    if flown:
        head += f"  {'flown - planned [bit/s/Hz], paper / autopilot':>46s}"
    lines = [head]
    costs = []
    for paper, fly in rows:
        assert fly.min_snr_guaranteed_db is not None        # (the autopilot model's)
        cost = paper.min_snr_samples_db - fly.min_snr_guaranteed_db
        costs.append(cost)
        line = (f"{paper.name:<10s} {paper.min_snr_samples_db:16.3f} {fly.min_snr_samples_db:18.3f} "
                f"{fly.min_snr_guaranteed_db:15.3f} {cost:9.3f} {paper.plan_s:14.2f} {fly.plan_s:18.2f} "
                f"{fly.plan_s / paper.plan_s:5.1f}x")
        if flown:
            assert paper.rate_flown_bps_hz is not None and fly.rate_flown_bps_hz is not None
            gp = paper.rate_flown_bps_hz - paper.rate_planned_bps_hz
            gf = fly.rate_flown_bps_hz - fly.rate_planned_bps_hz
            line += f"  {gp:+10.3f} {paper.verdict:<4s} / {gf:+7.3f} {fly.verdict:<4s}"
        lines.append(line)
    lines.append(f"{'mean':<10s} {'':16s} {'':18s} {'':15s} {sum(costs) / len(costs):9.3f}")
    if flown:
        passes = sum(f.verdict == "PASS" for _, f in rows)
        lines.append(f"autopilot-model plans passing the check: {passes} of {len(rows)}; paper-model plans: "
                     f"{sum(p.verdict == 'PASS' for p, _ in rows)} of {len(rows)}")
    return "\n".join(lines)
