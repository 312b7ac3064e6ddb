"""Benchmark: how fast the autopilot flight model plans, before and after, side by side in one run.

    python benchmarks/planning_speed.py [--repeat N] [--no-cli]

Per scene (the default at T = 10, 100 and 600, the small-UAV example and a slow-ship scene like the
founders' held-out one), in this process, warm (imports and first compilations paid beforehand):

* ``paper`` — the same scenario on the paper's idealised flight model (`[flight] model = "paper"`),
  the reference the autopilot model's planning is held to (bar: at most 3x);
* ``before`` — the autopilot model as it planned before: each SCA step through cvxpy (the reference
  formulation, canonicalised by cvxpy, one constraint per slot and window point), the runs from the
  starts and the envelope's probe flights one after the other (UAVPLAN_WORKERS=1);
* ``now`` — the direct Clarabel assembly, the runs side by side as threads and the probe flights in
  forked workers (every core);

each with the envelope's probe flights included (its in-process cache cleared, the disk cache off), best
of N; and ``cached`` — ``now`` with the envelope read from the disk cache (a second plan of the same
scenario and vehicle, or the check after the plan).  Both
autopilot columns make the same plan (the min SNR is printed for both).  The probe's lead-in,
shortened from four slots to one in the same change, is in both columns.  Then, unless --no-cli,
``uavplan plan --no-check`` on the default end to end in a fresh process (imports, plots and files
included) for both flight models.
"""

import argparse
import functools
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
try:
    import uavplan  # noqa: F401 — the installed package (compiled by `pip install .`), as a user runs it
except ImportError:
    sys.path.insert(0, str(ROOT))
os.environ["UAVPLAN_CACHE_DIR"] = "off"   # every plan pays for its envelope probe: the times compare

import uavplan.arduplane.envelope as envelope  # noqa: E402
import uavplan.arduplane.flight as flight  # noqa: E402
import uavplan.optimise.planner as planner  # noqa: E402
from uavplan.app.cli import flight_model_compiled  # noqa: E402
from uavplan.model.scenario import PRESETS, load_scenario  # noqa: E402
from uavplan.units import lin_to_db  # noqa: E402

_solve_flyable = planner.solve_flyable


def _scenes():
    base = PRESETS["paper"]
    yield "default (T=10)", base
    yield "default, T=100", base.replace(**{"time.slots": 100, "time.slot_s": 6.0})
    yield "default, T=600", base.replace(**{"time.slots": 600, "time.slot_s": 1.0})
    small = load_scenario(ROOT / "examples" / "small_uav.toml")
    yield "small_uav", small
    yield "held-out-like", small.replace(**{"time.slots": 21, "time.slot_s": 15.0, "satellite_users.offset_m": 1200.0,
                                            "ship.start_m": [3000.0, 500.0, 5.0],
                                            "ship.end_m": [3000.0 + 10.0 * 300.0, 500.0, 5.0]})


CACHE = tempfile.mkdtemp(prefix="uavplan-bench-cache-")


def _time(scenario, variant: str, repeat: int):
    best, snr = float("inf"), None
    os.environ["UAVPLAN_CACHE_DIR"] = CACHE if variant == "cached" else "off"
    if variant == "cached":
        planner.plan_scenario(scenario)                  # writes the envelope to the cache
    for _ in range(repeat):
        envelope._ENVELOPES.clear()
        if variant == "before":
            os.environ["UAVPLAN_WORKERS"] = "1"
            planner.solve_flyable = functools.partial(_solve_flyable, assembly="cvxpy")
        else:
            os.environ.pop("UAVPLAN_WORKERS", None)
            planner.solve_flyable = _solve_flyable
        sc = scenario.replace(**{"flight.model": "paper"}) if variant == "paper" else scenario
        t0 = time.perf_counter()
        out = planner.plan_scenario(sc)
        best = min(best, time.perf_counter() - t0)
        snr = float(lin_to_db(out.solution.best.min_snr))
    planner.solve_flyable = _solve_flyable
    os.environ.pop("UAVPLAN_WORKERS", None)
    os.environ["UAVPLAN_CACHE_DIR"] = "off"
    return best, snr


def _cli(model: str) -> float:
    with tempfile.TemporaryDirectory() as tmp:
        args = [sys.executable, "-m", "uavplan", "plan", "--no-check", "--out", str(Path(tmp) / "out")]
        if model == "paper":
            scen = Path(tmp) / "paper.toml"
            from uavplan.model.scenario import scenario_to_toml
            scen.write_text(scenario_to_toml(PRESETS["paper"].replace(**{"flight.model": "paper"})))
            args.insert(4, str(scen))
        t0 = time.perf_counter()
        subprocess.run(args, check=True, capture_output=True, cwd=tmp)    # the installed package, not the source
        return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=1, help="best of N per cell (default 1)")
    ap.add_argument("--no-cli", action="store_true")
    args = ap.parse_args()
    model = "compiled (mypyc)" if flight_model_compiled() else "plain Python"
    print(f"cores: {os.cpu_count()}; flight model {model} ({Path(flight.__file__).parent}); warm-up ...", flush=True)
    _time(PRESETS["paper"].replace(**{"time.slots": 6}), "now", 1)
    _time(PRESETS["paper"].replace(**{"time.slots": 6}), "before", 1)
    _time(PRESETS["paper"].replace(**{"time.slots": 6}), "paper", 1)
    print(f"{'scene':<16s} {'paper [s]':>9s} {'before [s]':>10s} {'now [s]':>8s} {'before/now':>10s} "
          f"{'now/paper':>9s} {'cached [s]':>10s} {'cached/paper':>12s}   min SNR before / now [dB]")
    for name, sc in _scenes():
        paper, _ = _time(sc, "paper", args.repeat)
        before, snr_b = _time(sc, "before", args.repeat)
        now, snr_n = _time(sc, "now", args.repeat)
        cached, _ = _time(sc, "cached", args.repeat)
        print(f"{name:<16s} {paper:9.2f} {before:10.2f} {now:8.2f} {before / now:9.1f}x {now / paper:8.1f}x"
              f" {cached:10.2f} {cached / paper:11.1f}x   {snr_b:.3f} / {snr_n:.3f}", flush=True)
    if not args.no_cli:
        os.environ["UAVPLAN_CACHE_DIR"] = "off"
        paper, auto = _cli("paper"), _cli("autopilot")
        print(f"\nuavplan plan --no-check, default, fresh process: paper model {paper:.2f} s, autopilot model "
              f"{auto:.2f} s ({auto / paper:.1f}x)")


if __name__ == "__main__":
    main()
