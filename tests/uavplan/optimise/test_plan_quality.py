"""Plan quality never lost silently: three small-UAV scenes (SITL's plane at its 14 m/s floor — a weave behind a slow
ship, 15 s slots; a 20 s-slot scene at the vehicle's own floor; the example) each guarantee at least the best this
project ever reported for them (``benchmarks/plan_quality_history.json``, written by ``benchmarks/plan_quality.py
--record``) less 0.1 dB.  A change that lowers one says why in its commit and in docs/results/plan-quality.md, and
records the new value as that scene's best only when it is higher."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from uavplan.app.bench import small_uav_scenes
from uavplan.model.scenario import load_scenario
from uavplan.optimise.planner import plan_scenario

ROOT = Path(__file__).resolve().parents[3]
HISTORY = json.loads((ROOT / "benchmarks" / "plan_quality_history.json").read_text(encoding="utf-8"))["scenes"]
EXAMPLE = ROOT / "examples" / "small_uav.toml"
REGRESSION_DB = 0.1


def _scene(name: str):
    base = load_scenario(EXAMPLE)
    if name == "small_uav":
        return base
    k = int(name.split("_")[1])
    return small_uav_scenes(k + 1, base)[k][1]


@pytest.mark.slow
@pytest.mark.parametrize("name", ["small_uav", "seed_8", "seed_12"])
def test_a_small_uav_scene_guarantees_at_least_its_best_ever(name):
    best = HISTORY[name]["best"]
    got = plan_scenario(_scene(name)).doc["min_snr_db"]
    assert got >= best["min_snr_db"] - REGRESSION_DB, (
        f"{name}: {got:.3f} dB guaranteed, its best {best['min_snr_db']:.3f} dB ({best['date']}, {best['commit']}); "
        "a change that lowers it says why in its commit and docs/results/plan-quality.md")


def test_the_history_names_every_scene_the_benchmark_plans_and_keeps_each_best():
    assert {"default", "small_uav", "ais_voyage", *(f"seed_{k}" for k in range(14))} <= set(HISTORY)
    for name, entry in HISTORY.items():
        assert entry["best"]["min_snr_db"] == max(h["min_snr_db"] for h in entry["history"]), name
        assert all({"date", "commit", "machine", "min_snr_db"} <= set(h) for h in entry["history"]), name
