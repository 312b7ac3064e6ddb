"""The vehicle check of ``uavplan upload`` against real ArduPlane SITL through a seeded 20 % lossy link: the
founders' finding (a plan for the default airframe refused on two seeds, uploaded on the third) on every
seed refused without --force, uploaded with it.  Runs where ``ARDUPILOT_DIR`` is set (``conftest.py``)."""

from __future__ import annotations

import json
import socket

import pytest

from uavplan.app.cli import main
from uavplan.model.scenario import load_scenario

from ..conftest import FIXTURES, free_udp_port
from ..mission_io.vehicles import LossyRelay

SMALL = FIXTURES / "sitl" / "small_uav"
LOSS = 0.2
SITL_DIFFERENCES = ("ROLL_LIMIT_DEG: the plan was made for 45, the vehicle has 65",
                    "WP_RADIUS: the plan was made for 90, the vehicle has 50")
"""The default airframe (an empty scenario) against the SITL plane's parameters (``plane.parm``)."""
WAIT_S = "60"


class RelayAt(LossyRelay):
    """A :class:`LossyRelay` listening where SITL (the UDP client) sends: its ``--serial0`` port."""

    def __init__(self, front_port: int, destination_port: int, **kw):
        super().__init__(destination_port, **kw)
        self.front.close()
        self.front = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.front.bind(("127.0.0.1", front_port))
        self.port = front_port


def _home(sc):
    return tuple(float(v) for v in sc.frame.local_to_geodetic(*sc.launch_site_m))


@pytest.mark.parametrize("seed", (1, 2, 3))
def test_a_plan_for_the_default_airframe_is_refused_through_20_percent_loss(seed, tmp_path, sitl_factory, capsys):
    default = tmp_path / "default.toml"
    default.write_text("")                   # the plan's vehicle: the default airframe, not the SITL plane
    sitl = sitl_factory(_home(load_scenario(SMALL / "scenario.toml")))
    gcs_port = free_udp_port()
    relay = RelayAt(int(sitl.url.rsplit(":", 1)[1]), gcs_port, drop=LOSS, seed=seed)
    relay.start()
    upload = ["upload", str(SMALL / "mission.plan"), "--scenario", str(default), "--connect",
              f"udpin:127.0.0.1:{gcs_port}", "--wait", WAIT_S, "--json"]
    try:
        capsys.readouterr()
        assert main(upload) == 2
        refusal = json.loads(capsys.readouterr().out)
        for text in SITL_DIFFERENCES:
            assert text in refusal["error"], refusal
        assert "could not all be checked" not in refusal["error"], refusal      # nothing lost beyond the patience
        assert main(upload + ["--force"]) == 0
        captured = capsys.readouterr()
        report = json.loads(captured.out)
    finally:
        relay.stop()
    check = report["vehicle_check"]
    assert report["status"] == "ok" and report["verified"] and check["checked"], report
    assert all(any(text in d for d in check["differences"]) for text in SITL_DIFFERENCES), check
    assert check["unread"] == {} and check["airspeed_sensor"] == "sitl"
    assert "warning (--force): ROLL_LIMIT_DEG" in captured.err
    assert relay.counts["dropped"] > 0
