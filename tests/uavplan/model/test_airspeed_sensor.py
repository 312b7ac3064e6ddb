"""The default airframe's airspeed sensor is a real, calibrated pitot; ArduPilot SITL's simulated pitot only for a
vehicle that says it is SITL (its SIM_* parameters).  The speed commands of the default plan checked against an
independent standard atmosphere: what a real ArduPlane holding those equivalent airspeeds flies."""

import math

import pytest

from uavplan.arduplane.tecs import eas2tas
from uavplan.model.scenario import PRESETS
from uavplan.model.vehicle import AutopilotParams, airspeed_sensor, check_param_table, load_param_file, params_for

# ICAO standard atmosphere (Doc 7488): density ratio sigma at these altitudes, for TAS = EAS / sqrt(sigma)
ISA_SIGMA = {0.0: 1.0, 1000.0: 0.9075, 3000.0: 0.7422, 4000.0: 0.6689, 5000.0: 0.6009}
TOL_SIGMA_REL = 2e-3
TOL_LEG_REL = 0.05          # the founders' bar: a leg's time from its command within 5 % of its slot ...
TOL_SERVICE_REL = 0.01      # ... and the whole service within 1 %


def test_the_default_airframe_has_a_calibrated_pitot():
    p = AutopilotParams()
    assert (p.PERF_ARSPD_EAS2TAS, p.PERF_ARSPD_RATIO) == (0.0, p.ARSPD_RATIO)
    assert airspeed_sensor(p)["model"] == "calibrated"
    for alt_m, sigma in ISA_SIGMA.items():
        assert eas2tas(p, alt_m) == pytest.approx(1.0 / math.sqrt(sigma), rel=TOL_SIGMA_REL)
    # a user's ARSPD_RATIO is the pitot's own: the sensor stays calibrated
    mine = params_for(PRESETS["paper"], file_params={"ARSPD_RATIO": 1.8})
    assert mine.PERF_ARSPD_RATIO == 1.8 and airspeed_sensor(mine)["model"] == "calibrated"


def test_sim_parameters_select_sitls_pitot(tmp_path):
    """A .parm with SIM_* lines is ArduPilot SITL: its pitot reads EAS / EAS2TAS (PERF_ARSPD_EAS2TAS = 1) with the
    true ratio SIM_ARSPD_RATIO (1.99 when the file does not give it); one without is a real vehicle."""
    sitl = tmp_path / "sitl.parm"
    sitl.write_text("ARSPD_RATIO 2\nSIM_WIND_SPD 0\nROLL_LIMIT_DEG 65\n")
    p = AutopilotParams(**load_param_file(sitl))
    assert (p.PERF_ARSPD_EAS2TAS, p.PERF_ARSPD_RATIO) == (1.0, 1.99)
    assert airspeed_sensor(p)["model"] == "sitl"
    # SITL flies EAS2TAS faster than commanded: 16 % at 4 km (sqrt(1/sigma) twice, less 0.25 % for 1.99/2)
    assert eas2tas(p, 4000.0) == pytest.approx(math.sqrt(1.99 / 2.0) / ISA_SIGMA[4000.0], rel=2 * TOL_SIGMA_REL)
    sitl.write_text("SIM_ARSPD_RATIO 1.9\n")
    assert load_param_file(sitl)["PERF_ARSPD_RATIO"] == 1.9
    real = tmp_path / "real.parm"
    real.write_text("ARSPD_RATIO 2.1\nROLL_LIMIT_DEG 40\n")
    r = params_for(PRESETS["paper"], file_params=load_param_file(real))
    assert (r.PERF_ARSPD_EAS2TAS, r.PERF_ARSPD_RATIO) == (0.0, 2.1)
    # the scenario's [flight] params table: the same rule
    assert check_param_table({"SIM_ARSPD_RATIO": 1.99}, "[flight] params")["PERF_ARSPD_EAS2TAS"] == 1.0


def test_a_real_vehicles_file_replaces_a_sitl_scenarios_pitot(tmp_path):
    """The examples are planned for SITL's plane (their params_file has SIM_* lines); a user's own file (--params)
    without any is a real aircraft with a calibrated pitot, whatever the scenario's file said."""
    from pathlib import Path

    from uavplan.model.scenario import load_scenario

    example = load_scenario(Path(__file__).resolve().parents[3] / "examples" / "small_uav.toml")
    assert airspeed_sensor(params_for(example))["model"] == "sitl"
    mine = tmp_path / "mine.parm"
    mine.write_text("AIRSPEED_MIN 12\n")
    p = params_for(example, file_params=load_param_file(mine))
    assert airspeed_sensor(p)["model"] == "calibrated" and p.AIRSPEED_MIN == 12.0


def test_the_default_plans_speed_commands_in_the_standard_atmosphere(flyable_result):
    """The founders' independent check: each timed leg's DO_CHANGE_SPEED (an EAS) as true airspeed in the ICAO
    atmosphere at the leg's middle altitude (log-linear in sigma between the table's altitudes), the leg's 3-D
    chord over it against the slot: on the old default (SITL's pitot on every vehicle) 16 % off per leg."""
    from geographiclib.geodesic import Geodesic

    from mission_io.build import build_mission
    from uavplan.arduplane.mission import MAV_CMD

    _, doc, plan = flyable_result
    assert doc["flight"]["airspeed_sensor"]["model"] == "calibrated"
    exp = build_mission(plan)
    items = {k + exp.mission.seq_offset: it for k, it in enumerate(exp.mission.items)}
    home = exp.mission.home.altitude_m
    alts, sig = zip(*sorted(ISA_SIGMA.items()))

    def sigma(h):
        import numpy as np

        return float(np.exp(np.interp(h, alts, np.log(sig))))

    dt = plan.scenario.time.slot_s
    times = []
    for a, b in zip(exp.waypoint_seqs[:-1], exp.waypoint_seqs[1:]):
        wa, wb, cmd = items[int(a)], items[int(b)], items[int(b) - 1]
        assert cmd.command == MAV_CMD["DO_CHANGE_SPEED"]
        ha, hb = home + wa.altitude_m, home + wb.altitude_m
        s12 = Geodesic.WGS84.Inverse(wa.latitude_deg, wa.longitude_deg, wb.latitude_deg, wb.longitude_deg)["s12"]
        tas = cmd.param2 / math.sqrt(sigma(0.5 * (ha + hb)))
        times.append(math.hypot(s12, hb - ha) / tas)
    assert max(abs(t / dt - 1.0) for t in times) <= TOL_LEG_REL, times
    assert abs(sum(times) / (dt * len(times)) - 1.0) <= TOL_SERVICE_REL
