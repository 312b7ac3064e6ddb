"""A plan made from the ship's RTZ route holds on the ship's true track; the plan made from its AIS history alone
(dead reckoning through the turn and the slow-down) does not — both judged by ``uavplan check`` against the true
track (tests/route_scene.py: the truth integrated in a plane, not by the route code)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tests.route_scene import Voyage, write_scene
from uavplan.app.cli import main

PARAMS = str(Path(__file__).resolve().parents[3] / "examples" / "arduplane_sitl_plane.parm")


@pytest.mark.parametrize("v", [Voyage(turn_deg=100.0, radius_nm=0.2, speed2_m_s=2.5, late_s=120.0)])
def test_route_plan_passes_on_the_true_track_and_beats_dead_reckoning(tmp_path, capsys, v):
    paths = write_scene(tmp_path, v, params_file=PARAMS)
    flown = {}
    for key in ("ais", "route"):
        plan = tmp_path / f"plan_{key}"
        assert main(["plan", str(paths[key]), "--out", str(plan), "--plots", "none", "--no-check"]) == 0
        promised = json.loads((plan / "result.json").read_text())["min_rate_bps_hz"]
        rc = main(["check", str(plan / "mission.plan"), "--scenario", str(paths["truth"]), "--out",
                   str(tmp_path / f"check_{key}")])
        doc = json.loads((tmp_path / f"check_{key}" / "check.json").read_text())
        flown[key] = (rc, promised, doc["min_rate_flown_bps_hz"])
    capsys.readouterr()
    rc, promised, got = flown["route"]
    assert rc == 0 and got >= promised - 1e-6                # PASS on the truth, the guarantee kept
    assert flown["ais"][0] == 3                              # dead reckoning: FAIL on the truth
    assert got > flown["ais"][2] + 1.0                       # bit/s/Hz more to the real ship
