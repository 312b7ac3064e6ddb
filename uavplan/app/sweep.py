"""Sweeps: many plans over scenario variations, in parallel, resumable, as one tidy CSV.

A sweep file (TOML)::

    [sweep]
    name = "fig3"
    base = "scenario.toml"          # optional, relative to the sweep file; default: the paper preset
    methods = ["fast", "paper"]      # default ["fast"]
    check = false                    # also fly each plan in the simulator
    monte_carlo_rounds = 0           # also estimate the min rate by Monte Carlo (the paper used 1000)

    [sweep.set]                      # fixed overrides, dotted scenario keys
    "channel.interference_limit_dbm" = -40.0

    [sweep.grid]                     # Cartesian product
    "uav.max_tx_power_dbm" = [22.0, 26.0, 30.0]

    [sweep.random]                   # seeded random scenes, crossed with the grid
    count = 100                      # scene k gets solver.seed = seed_offset + k
    seed_offset = 0
    seed = 1                         # RNG of the sampled values below
    uniform = { "uav.energy_budget_j" = [500.0, 4000.0] }
    choice = { "channel.interference_limit_dbm" = [-55.0, -40.0] }

Every point is a full ``plan_scenario`` (and optionally a check).  Each finished point is stored
atomically as ``DIR/points/<id>.json`` (the id hashes the overrides and the method), so an
interrupted sweep restarted with the same DIR recomputes nothing already written.  The results
go to ``DIR/results.csv`` — deterministic: the same sweep gives the same bytes on a process pool
or on Dask — and wall times to ``DIR/timings.csv``.
"""

from __future__ import annotations

import csv
import hashlib
import io
import itertools
import json
import math
import os
import tempfile
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from uavplan.app.pipeline import run_pipeline
from uavplan.errors import InfeasibleError, InputError, ScenarioError, read_text_file
from uavplan.model.rate import ergodic_rate_mc
from uavplan.model.scenario import PRESETS, Scenario, load_scenario, scenario_from_dict, scenario_to_dict
from uavplan.output import dump_json
from uavplan.parallel import TaskPool, dask_client
from uavplan.units import db_to_lin

__all__ = ["SweepSpec", "load_sweep", "expand_points", "run_point", "run_sweep", "RESULT_COLUMNS"]

RESULT_COLUMNS = ["point_id", "method", "status", "min_snr_db", "min_rate_bps_hz", "iterations", "solver_calls",
                  "flyover_min_snr_db", "flyover_min_rate_bps_hz", "power_only_min_snr_db",
                  "power_only_min_rate_bps_hz", "trajectory_only_min_snr_db", "trajectory_only_min_rate_bps_hz",
                  "max_constraint_violation", "message"]
CHECK_COLUMNS = ["check_verdict", "min_rate_flown_bps_hz", "min_rate_planned_bps_hz"]
MC_COLUMNS = ["min_rate_mc_bps_hz", "min_rate_mc_se_bps_hz"]


@dataclass(frozen=True)
class SweepSpec:
    """An expanded sweep: the base scenario, the points (dotted-key overrides) and what to run."""

    name: str
    base: Scenario
    points: list[dict[str, Any]]
    methods: tuple[str, ...] = ("fast",)
    check: bool = False
    monte_carlo_rounds: int = 0
    keys: tuple[str, ...] = field(default=())

    def tasks(self) -> list[tuple[str, dict[str, Any], str]]:
        """(point id, overrides, method) for every point and method, in order."""
        return [(point_id(ov, m), ov, m) for ov in self.points for m in self.methods]


def point_id(overrides: dict[str, Any], method: str) -> str:
    blob = json.dumps({"overrides": overrides, "method": method}, sort_keys=True)
    return hashlib.sha1(blob.encode("utf-8")).hexdigest()[:16]


MAX_POINTS = 100_000  # plans per sweep (points x methods); a larger study is split into sweeps
RANDOM_KEYS = ("count", "seed", "seed_offset", "uniform", "choice")


def _table(value: Any, where: str) -> dict[str, Any]:
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise InputError(f"{where} = {value!r}: expected a table of dotted scenario keys")
    return value


def _count_int(value: Any, where: str, *, lo: int, hi: int | None = None) -> int:
    if not isinstance(value, int) or isinstance(value, bool) or value < lo or (hi is not None and value > hi):
        span = f"an integer >= {lo}" if hi is None else f"an integer in [{lo}, {hi}]"
        raise InputError(f"{where} = {value!r}: must be {span}")
    return value


def _finite(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def expand_points(fixed: dict[str, Any] | None, grid: dict[str, list] | None, random: dict[str, Any] | None, *,
                  methods: int = 1) -> list[dict[str, Any]]:
    """The grid's Cartesian product (times the random scenes), each with the fixed overrides.

    Everything is validated before anything is expanded: the tables' types, ``[sweep.random]``'s
    keys (count, seeds, ``uniform`` bounds finite with low <= high, ``choice`` lists), and the
    number of plans (points x ``methods``) against :data:`MAX_POINTS`."""
    fixed = _table(fixed, "[sweep.set]")
    grid = _table(grid, "[sweep.grid]")
    for key, values in grid.items():
        if not isinstance(values, list) or not values:
            raise InputError(f"[sweep.grid] {key} = {values!r}: expected a non-empty list")
    keys = list(grid)
    n_combos = math.prod(len(grid[k]) for k in keys) if keys else 1
    count, uniform, choice = 1, {}, {}
    if random is not None:
        if not isinstance(random, dict):
            raise InputError(f"[sweep.random] = {random!r}: expected a table")
        for key in random:
            if key not in RANDOM_KEYS:
                raise InputError(f"unknown key [sweep.random] {key}; valid: {', '.join(RANDOM_KEYS)}")
        count = _count_int(random.get("count", 0), "[sweep.random] count", lo=1, hi=MAX_POINTS)
        seed = _count_int(random.get("seed", 0), "[sweep.random] seed", lo=0)
        offset = _count_int(random.get("seed_offset", 0), "[sweep.random] seed_offset", lo=0, hi=2**31 - 1 - count)
        uniform = _table(random.get("uniform"), "[sweep.random.uniform]")
        choice = _table(random.get("choice"), "[sweep.random.choice]")
        for key, bounds in uniform.items():
            if not (isinstance(bounds, list) and len(bounds) == 2 and all(_finite(b) for b in bounds)):
                raise InputError(f"[sweep.random.uniform] {key} = {bounds!r}: expected [low, high], two finite numbers")
            if bounds[0] > bounds[1]:
                raise InputError(f"[sweep.random.uniform] {key} = {bounds!r}: low is above high; "
                                 f"write [{bounds[1]!r}, {bounds[0]!r}]")
        for key, options in choice.items():
            if not (isinstance(options, list) and options):
                raise InputError(f"[sweep.random.choice] {key} = {options!r}: expected a non-empty list")
    total = n_combos * count * methods
    if total > MAX_POINTS:
        raise InputError(f"the sweep has {total:,} plans ({n_combos:,} grid points x {count:,} random scenes x "
                         f"{methods} method(s)); the limit is {MAX_POINTS:,}: split it into several sweeps")
    combos = [dict(zip(keys, vals)) for vals in itertools.product(*(grid[k] for k in keys))] if keys else [{}]
    scenes: list[dict[str, Any]] = [{}]
    if random is not None:
        rng = np.random.default_rng(seed)
        scenes = []
        for k in range(count):
            scene: dict[str, Any] = {"solver.seed": offset + k}
            for key, bounds in uniform.items():
                scene[key] = float(rng.uniform(bounds[0], bounds[1]))
            for key, options in choice.items():
                scene[key] = options[int(rng.integers(len(options)))]
            scenes.append(scene)
    return [{**fixed, **combo, **scene} for combo in combos for scene in scenes]


def _check_points(base: Scenario, points: list[dict[str, Any]], source: str) -> None:
    for ov in points:
        try:
            base.replace(**ov)
        except ScenarioError as exc:
            raise ScenarioError(f"{source}: point {json.dumps(ov, sort_keys=True)}: {exc}") from None


def load_sweep(path: str | Path) -> SweepSpec:
    """Read and validate a sweep file; every point is validated before anything runs."""
    import tomllib

    p = Path(path)
    try:
        doc = tomllib.loads(read_text_file(p, InputError, "sweep file"))
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{p}: malformed TOML: {exc}") from None
    sw = doc.get("sweep")
    if not isinstance(sw, dict):
        raise InputError(f"{p}: expected a [sweep] table")
    known = {"name", "base", "methods", "check", "monte_carlo_rounds", "set", "grid", "random"}
    for key in sw:
        if key not in known:
            raise InputError(f"{p}: unknown key [sweep] {key}; valid: {', '.join(sorted(known))}")
    if "base" in sw and not (isinstance(sw["base"], str) and sw["base"].strip()):
        raise InputError(f"{p}: [sweep] base = {sw['base']!r}: expected the path of a scenario TOML")
    if "name" in sw and not (isinstance(sw["name"], str) and sw["name"].strip()):
        raise InputError(f"{p}: [sweep] name = {sw['name']!r}: expected a non-empty string")
    if not isinstance(sw.get("check", False), bool):
        raise InputError(f"{p}: [sweep] check = {sw['check']!r}: expected true or false")
    base = load_scenario(p.parent / sw["base"]) if "base" in sw else PRESETS["paper"]
    methods = sw.get("methods", ["fast"])
    if not isinstance(methods, list) or not methods or any(m not in ("fast", "paper") for m in methods) \
            or len(set(methods)) != len(methods):
        raise InputError(f"{p}: [sweep] methods = {methods!r}: a list of \"fast\" and/or \"paper\", each once")
    rounds = sw.get("monte_carlo_rounds", 0)
    if not isinstance(rounds, int) or isinstance(rounds, bool) or not 0 <= rounds <= 10_000_000:
        raise InputError(f"{p}: [sweep] monte_carlo_rounds = {rounds!r}: an integer in [0, 10000000]")
    try:
        points = expand_points(sw.get("set"), sw.get("grid"), sw.get("random"), methods=len(methods))
    except InputError as exc:
        raise InputError(f"{p}: {exc}") from None
    _check_points(base, points, str(p))
    keys = tuple(sorted({k for pt in points for k in pt}))
    return SweepSpec(name=str(sw.get("name", p.stem)), base=base, points=points, methods=tuple(methods),
                     check=bool(sw.get("check", False)), monte_carlo_rounds=rounds, keys=keys)


def _fmt(x: Any) -> str:
    if x is None:
        return ""
    if isinstance(x, float):
        return "" if math.isnan(x) else repr(round(x, 9))
    return str(x)


def run_point(base_dict: dict, overrides: dict[str, Any], method: str, check: bool = False,
              monte_carlo_rounds: int = 0) -> dict[str, Any]:
    """One plan (and optionally its check); returns a JSON-able row.  Runs in worker processes (the solvers'
    warnings of a point silenced for that point only)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return _run_point(base_dict, overrides, method, check, monte_carlo_rounds)


def _run_point(base_dict: dict, overrides: dict[str, Any], method: str, check: bool,
               monte_carlo_rounds: int) -> dict[str, Any]:
    t0 = time.perf_counter()
    scenario = scenario_from_dict(base_dict).replace(**overrides)
    row: dict[str, Any] = {"method": method, "status": "ok", "message": ""}
    timing: dict[str, Any] = {}
    try:
        run = run_pipeline(scenario, method=method, export=check, export_options={"speed_policy": "clamp"},
                           check=check, keep_going=True)
    except InfeasibleError as exc:
        row.update(status="infeasible", message=str(exc))
        return {"row": row, "timing": {"wall_s": time.perf_counter() - t0}}
    doc = run.outcome.doc
    cons = doc["constraints"]
    row.update(min_snr_db=doc["min_snr_db"], min_rate_bps_hz=doc["min_rate_bps_hz"], iterations=doc["iterations"],
               solver_calls=doc["solver_calls"],
               max_constraint_violation=max(v for k, v in cons.items() if k not in ("tolerance", "satisfied")))
    for name, b in doc["baselines"].items():
        row[f"{name}_min_snr_db"] = b["min_snr_db"]
        row[f"{name}_min_rate_bps_hz"] = b["min_rate_bps_hz"]
    if monte_carlo_rounds:
        snr = np.array([s["snr_db"] for s in doc["slots"]])
        # Seeded per point: the same sweep gives the same estimate anywhere.
        seed = int(hashlib.sha1(json.dumps(overrides, sort_keys=True).encode()).hexdigest()[:8], 16)
        mean, se = ergodic_rate_mc(db_to_lin(snr), scenario.channel.rician_k, rounds=monte_carlo_rounds, rng=seed)
        k = int(np.argmin(mean))
        row.update(min_rate_mc_bps_hz=float(mean[k]), min_rate_mc_se_bps_hz=float(se[k]))
    if run.check is not None:
        chk = run.check.doc
        row.update(check_verdict=chk["verdict"], min_rate_flown_bps_hz=chk["min_rate_flown_bps_hz"],
                   min_rate_planned_bps_hz=chk["min_rate_planned_bps_hz"])
    elif check and run.failure_exc is not None:   # a failed export or check is a result of the sweep, not a crash
        row.update(check_verdict="ERROR", message=f"check: {run.failure_exc}")
    timing.update(solve_time_s=doc["solve_time_s"], baselines_time_s=doc["baselines_time_s"],
                  wall_s=time.perf_counter() - t0)
    return {"row": row, "timing": timing}


def _store(points_dir: Path, pid: str, overrides: dict, payload: dict) -> None:
    data = {"point_id": pid, "overrides": overrides, **payload}
    fd, tmp = tempfile.mkstemp(prefix=f".{pid}.", dir=points_dir)
    with os.fdopen(fd, "w", encoding="utf-8") as fh:
        fh.write(dump_json(data, sort_keys=True))
    os.replace(tmp, points_dir / f"{pid}.json")


def _load_done(points_dir: Path) -> dict[str, dict]:
    done = {}
    for f in points_dir.glob("*.json"):
        try:
            data = json.loads(f.read_text(encoding="utf-8"))
        except (OSError, json.JSONDecodeError):
            continue  # a torn file from a crash: recompute that point
        done[data["point_id"]] = data
    return done


def _write_tables(out_dir: Path, spec: SweepSpec, done: dict[str, dict]) -> tuple[Path, Path]:
    cols = ["point_id", "method", *spec.keys] + [c for c in RESULT_COLUMNS if c not in ("point_id", "method")]
    if spec.check:
        cols += CHECK_COLUMNS
    if spec.monte_carlo_rounds:
        cols += MC_COLUMNS
    res, tim = io.StringIO(), io.StringIO()
    wr = csv.writer(res, lineterminator="\n")
    wt = csv.writer(tim, lineterminator="\n")
    wr.writerow(cols)
    wt.writerow(["point_id", "method", "solve_time_s", "baselines_time_s", "wall_s"])
    for pid, ov, method in spec.tasks():
        data = done.get(pid)
        if data is None:
            continue
        row = {**{k: ov.get(k) for k in spec.keys}, **data["row"], "point_id": pid}
        wr.writerow([_fmt(row.get(c)) for c in cols])
        t = data.get("timing", {})
        wt.writerow([pid, method] + [_fmt(t.get(k)) for k in ("solve_time_s", "baselines_time_s", "wall_s")])
    rpath, tpath = out_dir / "results.csv", out_dir / "timings.csv"
    rpath.write_text(res.getvalue(), encoding="utf-8")
    tpath.write_text(tim.getvalue(), encoding="utf-8")
    return rpath, tpath


def todo_exists(spec: SweepSpec, out: Path) -> bool:
    """Whether any task of ``spec`` is not stored in ``out`` yet."""
    points_dir = out / "points"
    return any(not (points_dir / f"{pid}.json").exists() for pid, _, _ in spec.tasks())




def run_sweep(spec: SweepSpec, out_dir: str | Path, *, workers: int | None = None, scheduler: str | None = None,
              progress: Callable[[int], None] | None = None, on_total: Callable[[int], None] | None = None,
              limit: int | None = None) -> dict[str, Any]:
    """Run every point not yet stored in ``out_dir``; write the tables; return a summary.

    ``scheduler`` is a Dask distributed address (or a ``distributed.Client``); otherwise a local
    process pool with ``workers`` processes (default: the machine's cores).  ``limit`` stops
    after that many new points (used to test resumption).
    """
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise InputError(f"--out {out}: exists and is not a directory; give a directory (re-running resumes it)")
    if not out.resolve().parent.is_dir():
        raise InputError(f"--out {out}: parent directory {out.resolve().parent} does not exist")
    if out.is_dir() and (out / "points").exists() and not (out / "points").is_dir():
        raise InputError(f"--out {out}: {out / 'points'} is not a directory; this is not a sweep directory")
    client = None
    if scheduler is not None and todo_exists(spec, out):
        client = dask_client(scheduler)
    points_dir = out / "points"
    points_dir.mkdir(parents=True, exist_ok=True)
    done = _load_done(points_dir)
    todo = [t for t in spec.tasks() if t[0] not in done]
    reused = len(spec.tasks()) - len(todo)
    if limit is not None:
        todo = todo[:limit]
    if on_total is not None:
        on_total(len(todo))
    base = scenario_to_dict(spec.base)
    t0 = time.perf_counter()
    computed = 0

    def finish(pid, ov, payload):
        nonlocal computed
        _store(points_dir, pid, ov, payload)
        done[pid] = {"point_id": pid, "overrides": ov, **payload}
        computed += 1
        if progress is not None:
            progress(1)

    calls = [(base, ov, m, spec.check, spec.monte_carlo_rounds) for _, ov, m in todo]
    try:
        with TaskPool(workers, client) as pool:
            for k, payload in pool.run(run_point, calls):
                finish(todo[k][0], todo[k][1], payload)
    finally:
        if client is not None and client is not scheduler:
            client.close()
        rpath, tpath = _write_tables(out, spec, done)
    return {"tasks": len(spec.tasks()), "computed": computed, "reused": reused, "results": str(rpath),
            "timings": str(tpath), "wall_s": time.perf_counter() - t0}
