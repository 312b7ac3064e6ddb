"""Sweeps: resumable after an interruption, identical on a process pool and on Dask; reproduce --quick."""

import csv
import subprocess
import sys

import pytest

from uavplan.app.sweep import load_sweep, run_sweep
from uavplan.errors import InputError, ScenarioError


def _rows(path):
    with open(path, encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


SWEEP = """
[sweep]
name = "t"
methods = ["fast", "paper"]
monte_carlo_rounds = 200
[sweep.set]
"channel.interference_limit_dbm" = -40.0
"uav.energy_budget_j" = 500.0
[sweep.grid]
"uav.max_tx_power_dbm" = [22.0, 30.0]
[sweep.random]
count = 2
seed = 5
choice = { "satellite_users.pattern" = ["random"] }
uniform = { "uav.altitude_min_m" = [2550.0, 2650.0] }
"""


@pytest.fixture
def sweep_file(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text(SWEEP)
    return p


@pytest.mark.slow
def test_interrupted_sweep_recomputes_nothing(sweep_file, tmp_path):
    spec = load_sweep(sweep_file)
    assert len(spec.tasks()) == 8
    out = tmp_path / "run"
    first = run_sweep(spec, out, workers=2, limit=3)  # "interrupted" after 3 plans
    assert first["computed"] == 3
    stored = {p.name: p.stat().st_mtime_ns for p in (out / "points").iterdir()}
    second = run_sweep(spec, out, workers=2)
    assert second["computed"] == 5 and second["reused"] == 3
    # nothing already written was recomputed
    assert all((out / "points" / name).stat().st_mtime_ns == t for name, t in stored.items())
    run_sweep(spec, tmp_path / "full", workers=2)
    assert (out / "results.csv").read_text() == (tmp_path / "full" / "results.csv").read_text()
    third = run_sweep(spec, out, workers=2)
    assert third["computed"] == 0
    rows = _rows(out / "results.csv")
    assert len(rows) == 8 and {r["method"] for r in rows} == {"fast", "paper"}
    assert all(r["status"] == "ok" and float(r["min_rate_mc_bps_hz"]) > 0 for r in rows)
    assert {"uav.max_tx_power_dbm", "solver.seed", "uav.altitude_min_m"} <= set(rows[0])


@pytest.mark.slow
def test_dask_local_cluster_gives_the_same_csv(sweep_file, tmp_path):
    distributed = pytest.importorskip("distributed")
    spec = load_sweep(sweep_file)
    run_sweep(spec, tmp_path / "local", workers=2)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0") as cluster:
        with distributed.Client(cluster) as client:
            res = run_sweep(spec, tmp_path / "dask", scheduler=client)
    assert res["computed"] == 8
    assert (tmp_path / "local" / "results.csv").read_bytes() == (tmp_path / "dask" / "results.csv").read_bytes()


@pytest.mark.parametrize("text, error, needle", [
    ("[sweep]\nmethods = [\"slow\"]\n", InputError, "methods"),
    ("[sweep]\ngird = 1\n", InputError, "unknown key [sweep] gird"),
    ("[sweep.grid]\n\"uav.max_power\" = [1.0]\n", ScenarioError, "did you mean 'max_tx_power_dbm'"),
    ("[sweep.grid]\n\"uav.energy_budget_j\" = [-1.0]\n", ScenarioError, "[uav] energy_budget_j"),
    ("[sweep.random]\ncount = 0\n", InputError, "count"),
])
def test_bad_sweep_files(tmp_path, text, error, needle):
    p = tmp_path / "bad.toml"
    p.write_text(text)
    with pytest.raises(error) as exc:
        load_sweep(p)
    assert needle in str(exc.value)


@pytest.mark.slow
def test_cli_sweep(sweep_file, tmp_path):
    proc = subprocess.run([sys.executable, "-m", "uavplan", "sweep", sweep_file, "--out", tmp_path / "cli"],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    assert "8 plans (8 computed, 0 reused)" in proc.stdout


@pytest.mark.slow
def test_cli_reproduce_quick(tmp_path):
    """``uavplan reproduce --quick`` end to end for Figs. 3 and 7; Fig. 8 (120 points x 2 methods when quick, 100 s
    here) through the same function with one scene per point, and its quick size from its spec."""
    from uavplan.app.reproduce import figure_spec, reproduce

    out = tmp_path / "rep"
    proc = subprocess.run([sys.executable, "-m", "uavplan", "reproduce", "--quick", "--figures", "fig3,fig7",
                           "--out", out], capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr
    reproduce(out, figures=("fig8",), quick=True, scenes=1, workers=1)
    for name in ("fig3", "fig7", "fig8"):
        assert (out / f"{name}.png").read_bytes()[:4] == b"\x89PNG"
        assert (out / f"{name}.csv").stat().st_size > 100
    rows = _rows(out / "fig8.csv")
    assert {r["method"] for r in rows} == {"fast", "paper"} and all(int(r["scenes"]) == 1 for r in rows)
    quick = figure_spec("fig8", quick=True)
    assert len(quick.points) == 3 * 2 * 2 * 10 and {pt["solver.seed"] for pt in quick.points} == set(range(10))
    assert len(figure_spec("fig8").points) == 5 * 2 * 2 * 100
    fig3 = _rows(out / "fig3.csv")
    # the paper's Fig. 3 band, 9.3-9.8 bit/s/Hz, for the paper method
    paper = [float(r["min_rate_bps_hz"]) for r in fig3 if r["method"] == "paper"]
    assert 9.2 < min(paper) and max(paper) < 9.9


def test_sweep_with_the_check(tmp_path):
    p = tmp_path / "c.toml"
    p.write_text('[sweep]\ncheck = true\n[sweep.grid]\n"time.slots" = [10]\n')
    spec = load_sweep(p)
    run_sweep(spec, tmp_path / "out", workers=1)
    (row,) = _rows(tmp_path / "out" / "results.csv")
    assert row["check_verdict"] == "PASS"  # the autopilot flight model: flies as planned
    assert float(row["min_rate_flown_bps_hz"]) >= float(row["min_rate_planned_bps_hz"]) - 0.05
    p.write_text('[sweep]\ncheck = true\n[sweep.set]\n"flight.model" = "paper"\n[sweep.grid]\n"time.slots" = [10]\n')
    run_sweep(load_sweep(p), tmp_path / "paper", workers=1)
    (row,) = _rows(tmp_path / "paper" / "results.csv")
    # the paper's coarse plan on its idealised model, see docs/guide/sweeps-and-the-paper.md
    assert row["check_verdict"] == "FAIL"
    assert float(row["min_rate_flown_bps_hz"]) < float(row["min_rate_planned_bps_hz"])


def test_examples_load():
    from pathlib import Path

    from uavplan.model.scenario import load_scenario

    root = Path(__file__).resolve().parents[3] / "examples"
    small = load_scenario(root / "small_uav.toml")
    # the SITL plane's parameter file, read relative to the scenario and carried by it
    assert small.flight.params["ROLL_LIMIT_DEG"] == 65.0 and small.flight.params["NAVL1_PERIOD"] == 15.0
    assert small.flight.params_file == ""
    assert len(load_sweep(root / "fig3_sweep.toml").tasks()) == 16
    assert len(load_sweep(root / "random_scenes.toml").tasks()) == 2 * 2 * 20 * 2
