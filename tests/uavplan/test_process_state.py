"""A library call leaves the caller's process as it found it: no environment variable, no warnings filter, no
worker setting changed behind its back — a sweep or a campaign run in-process (one worker: nothing forks) included,
and importing the MAVLink layer (pymavlink picks its wire protocol from the environment)."""

from __future__ import annotations

import os
import subprocess
import sys
import warnings
from pathlib import Path

import pytest

from uavplan.app.campaign import run_campaign
from uavplan.app.sweep import load_sweep, run_sweep
from uavplan.model.scenario import load_scenario
from uavplan.parallel import one_worker, workers

from ..campaigns import with_fleet

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "fleet_small_uav.toml"


def _state():
    return dict(os.environ), list(warnings.filters)


def test_one_worker_is_scoped_and_restored_after_an_exception():
    before = workers()
    with pytest.raises(RuntimeError):
        with one_worker():
            assert workers() == 1
            raise RuntimeError("inside")
    assert workers() == before


@pytest.mark.slow
def test_a_sweep_run_in_process_leaves_the_environment_and_the_warnings_filters_as_they_were(tmp_path):
    spec_file = tmp_path / "s.toml"
    spec_file.write_text('[sweep]\nname = "t"\nmethods = ["fast"]\n[sweep.grid]\n"uav.max_tx_power_dbm" = [30.0]\n',
                         encoding="utf-8")
    before = _state()
    res = run_sweep(load_sweep(spec_file), tmp_path / "run", workers=1)
    assert res["computed"] == 1
    assert _state() == before


@pytest.mark.slow
def test_a_campaign_run_in_process_leaves_the_environment_and_the_warnings_filters_as_they_were(tmp_path):
    text = with_fleet(EXAMPLE.read_text(encoding="utf-8").replace("slots = 120\n", "slots = 30\n"),
                      {"sortie_service_s": "220.0"})
    (tmp_path / "arduplane_sitl_plane.parm").write_bytes((EXAMPLE.parent / "arduplane_sitl_plane.parm").read_bytes())
    (tmp_path / "short.toml").write_text(text, encoding="utf-8")
    before = _state()
    doc = run_campaign(load_scenario(tmp_path / "short.toml"), tmp_path / "out", workers=1, check=False,
                       say=lambda _: None)
    assert len(doc["sorties"]) == 2
    assert _state() == before


def test_importing_the_mavlink_layer_sets_no_environment_variable_and_speaks_mavlink_2():
    code = ("import os; before = dict(os.environ); import mission_io.link as l; from mission_io.link import mavutil; "
            "print(dict(os.environ) == before, mavutil.mavlink.WIRE_PROTOCOL_VERSION, "
            "l.MavLink.__name__ == 'MavLink')")
    env = {k: v for k, v in os.environ.items() if k not in ("MAVLINK20", "MAVLINK_DIALECT")}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300)
    assert out.stdout.split() == ["True", "2.0", "True"], out.stderr
