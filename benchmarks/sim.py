"""Benchmark: the fixed-wing simulator — a 600 s timed mission at 50 Hz (as in `uavplan bench`),
the default plan's whole flight (takeoff, 45 km transit, service, RTL), and the default's envelope
probe flights — wall time, real-time factor and time per step, one run, for the flight model as
installed (compiled with mypyc by `pip install .`, see setup.py) and for its plain-Python source,
side by side.

    python benchmarks/sim.py

Run it with the environment's python from outside an editable install to see both columns (an
editable install runs the source itself: one column).
"""

import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

CHILD = r"""
import json, os, time
os.environ["UAVPLAN_CACHE_DIR"] = "off"
os.environ["UAVPLAN_WORKERS"] = "1"
import uavplan
import uavplan.arduplane.flight as flight
from uavplan.app.bench import bench_sim
from uavplan.app.cli import flight_model_compiled
from uavplan.app.pipeline import run_pipeline
from uavplan.arduplane import envelope
from uavplan.model.scenario import PRESETS
from uavplan.model.vehicle import params_for

rows = [list(r) for r in bench_sim()]
sc = PRESETS["paper"]
p = params_for(sc)
exp = run_pipeline(sc, check=False).export
t0 = time.perf_counter()
track = flight.fly_mission(exp.mission, sc.frame, p, dt_s=0.02)
rows.append(["default plan, whole flight", float(track.t_s[-1]), track.steps, time.perf_counter() - t0])
t0 = time.perf_counter()
env = envelope._flight_envelope(sc, p)
rows.append(["default's envelope (probes, one at a time)", float("nan"), 0, time.perf_counter() - t0])
print(json.dumps({"compiled": flight_model_compiled(), "package": uavplan.__file__, "rows": rows,
                  "eps": env.position_margin_m}))
"""


def _run(cwd: str, pythonpath: str | None) -> dict:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    if pythonpath:
        env["PYTHONPATH"] = pythonpath
    out = subprocess.run([sys.executable, "-c", CHILD], cwd=cwd, env=env, capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        installed = _run(tmp, None)
        runs = [("installed" + (" (compiled)" if installed["compiled"] else " (plain Python)"), installed)]
        if installed["compiled"]:
            pure = Path(tmp) / "pure"
            shutil.copytree(Path(installed["package"]).parent, pure / "uavplan",
                            ignore=shutil.ignore_patterns("*.so", "*.pyd", "__pycache__"))
            runs.append(("source (plain Python)", _run(tmp, str(pure))))
    print(f"{'flight':<44s} {'sim time [s]':>12s} {'steps':>8s}" + "".join(
        f" {'wall [s]':>9s} {'us/step':>8s}" for _ in runs) + ("   source/compiled" if len(runs) > 1 else ""))
    print(f"{'':<66s}" + "".join(f" {name:>18s}" for name, _ in runs))
    for i, (label, sim_s, steps, _) in enumerate(runs[0][1]["rows"]):
        walls = [run["rows"][i][3] for _, run in runs]
        cells = "".join(f" {w:9.3f} {(w / steps * 1e6 if steps else float('nan')):8.2f}" for w in walls)
        ratio = f"   {walls[1] / walls[0]:8.1f}x" if len(walls) > 1 else ""
        sim = f"{sim_s:12.1f}" if sim_s == sim_s else f"{'':>12s}"
        print(f"{label:<44s} {sim} {steps:8d}{cells}{ratio}")
    if len(runs) > 1:
        same = runs[0][1]["eps"] == runs[1][1]["eps"]
        print(f"\nenvelope position margin: {runs[0][1]['eps']!r} m compiled, {runs[1][1]['eps']!r} m source"
              f" ({'identical' if same else 'DIFFERENT'})")


if __name__ == "__main__":
    main()
