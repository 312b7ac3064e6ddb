"""The command line as a user meets it: real subprocesses, exit codes, files on disk."""

import json
import subprocess
import sys

import pytest

from uavplan.model.scenario import PRESETS, parse_scenario
from uavplan.optimise.result import read_result


def run(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "uavplan", *map(str, args)], capture_output=True, text=True,
                          cwd=cwd, timeout=300)


@pytest.fixture(scope="module")
def planned(tmp_path_factory):
    out = tmp_path_factory.mktemp("plan") / "out"
    proc = run("plan", "--out", out)
    assert proc.returncode == 0, proc.stderr
    return out, proc


def _figures_drawn(out, names=("plan.png", "check.png"), liveness_s: float = 600.0) -> None:
    """Wait for the figures the command draws in the background (each renamed into place whole); a liveness
    bound, not a budget: the drawing is not timed."""
    import time

    t_end = time.monotonic() + liveness_s
    while not all((out / n).is_file() for n in names):
        assert time.monotonic() < t_end, f"{names} never drawn in {out}: {sorted(p.name for p in out.iterdir())}"
        assert not (out / "plots_failed.txt").exists(), (out / "plots_failed.txt").read_text()
        time.sleep(0.1)


@pytest.mark.slow
def test_plan_default_scenario_writes_the_contract(planned):
    """The figures are drawn after the exit (in the background), the rest of the contract before it; the run's
    record names them from the start."""
    out, proc = planned
    assert "drawing plan.png, check.png in the background" in proc.stdout
    _figures_drawn(out)
    written = {"result.json", "plan.png", "mission.plan", "mission.waypoints", "track.geojson", "track.kml",
               "power_schedule.csv", "check.json", "track.csv", "check.png"}
    assert {p.name for p in out.iterdir()} == written | {".uavplan-run.json"}
    record = json.loads((out / ".uavplan-run.json").read_text())
    assert record["command"] == "plan" and set(record["files"]) == written
    check = json.loads((out / "check.json").read_text())
    for key in ("verdict", "reasons", "waypoints", "min_rate_flown_bps_hz", "min_rate_planned_bps_hz", "parameters"):
        assert key in check
    assert {"seq", "planned_t_s", "reached_t_s", "closest_m"} <= set(check["waypoints"][0])
    assert (out / "track.csv").read_text().splitlines()[0] == "t_s,lat_deg,lon_deg,alt_amsl_m,airspeed_m_s,bank_deg,seq"
    assert "check: " in proc.stdout
    doc = json.loads((out / "result.json").read_text())
    for key in ("min_snr_db", "min_rate_bps_hz", "method", "iterations", "history_min_snr_db", "solve_time_s",
                "slot_s", "slots", "baselines", "constraints"):
        assert key in doc
    assert doc["schema"] == "uavplan.result/1"
    for key in ("t_s", "uav_m", "uav_velocity_m_s", "ship_m", "power_w", "snr_db", "rate_bps_hz",
                "backhaul_snr_db", "interference_dbm"):
        assert key in doc["slots"][0]
    assert set(doc["baselines"]) == {"flyover", "power_only", "operator_loop"}
    assert doc["baselines"]["operator_loop"]["flyable"]
    assert doc["baselines"]["operator_loop"]["min_snr_db"] <= doc["min_snr_db"]
    assert doc["constraints"]["satisfied"] is True
    assert (out / "plan.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "min SNR" in proc.stdout and "fly-over" in proc.stdout
    data = read_result(out / "result.json")
    assert data.scenario == PRESETS["paper"]
    # the autopilot flight model: T + 1 waypoints, the guaranteed minimum beside the per-sample one
    assert data.pos_m.shape == (10, 3) and data.waypoints_m.shape == (11, 3) and data.flight_model == "autopilot"
    assert doc["min_rate_bps_hz"] <= doc["min_rate_at_samples_bps_hz"]
    # the default plan flies as planned
    assert check["verdict"] == "PASS", check["reasons"]
    assert check["min_rate_flown_bps_hz"] >= check["min_rate_planned_bps_hz"] - 0.05
    assert check["min_rate_planned_bps_hz"] == pytest.approx(doc["min_rate_bps_hz"], abs=1e-5)


@pytest.mark.slow
def test_refuses_non_empty_directory_without_force(planned, tmp_path):
    out, _ = planned
    before = (out / "result.json").read_bytes()
    proc = run("plan", "--out", out)
    assert proc.returncode == 2
    assert "--force" in proc.stderr and "Traceback" not in proc.stderr
    assert (out / "result.json").read_bytes() == before


@pytest.mark.slow
def test_force_replaces_only_its_own_files(tmp_path):
    out = tmp_path / "o"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    proc = run("plan", "--out", out, "--force")
    assert proc.returncode == 0, proc.stderr
    assert (out / "notes.txt").read_text() == "mine"
    assert (out / "result.json").exists()


@pytest.mark.slow
@pytest.mark.parametrize("content, needle", [
    ("[uav\nenergy_budget_j = 1\n", "malformed TOML"),
    ("[uav]\nenergy_budget_j = \"x\"\n", "[uav] energy_budget_j"),
    ("[uav]\nenergy_budget_j = -1.0\n", "[uav] energy_budget_j"),
    ("[uav]\nspeed_min_m_s = 80\n", "[uav] speed_min_m_s"),
    ("[uav]\nmax_power_dbm = 30\n", "did you mean 'max_tx_power_dbm'"),
    ("[flight]\nparams = { ROLL_LIMT_DEG = 30 }\n", "did you mean ROLL_LIMIT_DEG"),
    ("[flight]\nparams = { ROLL_LIMIT_DEG = \"steep\" }\n", "[flight] params ROLL_LIMIT_DEG"),
    ("[flight]\ntiming_margin_s = \"soon\"\n", "[flight] timing_margin_s"),
    ("[flight]\nmodel = \"autopilt\"\n", "did you mean \"autopilot\""),
    ("[flight]\nparams_file = \"nowhere.parm\"\n", "nowhere.parm"),
    ("[flight]\nparams = { AIRSPEED_MIN = 40, AIRSPEED_MAX = 30 }\n", "AIRSPEED_MIN"),
])
def test_bad_input_exits_2_with_one_line_and_no_output(tmp_path, content, needle):
    scen = tmp_path / "bad.toml"
    scen.write_text(content)
    out = tmp_path / "out"
    proc = run("plan", scen, "--out", out)
    assert proc.returncode == 2
    assert needle in proc.stderr
    assert "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1
    assert not out.exists()
    assert [p.name for p in tmp_path.iterdir()] == ["bad.toml"]


@pytest.mark.slow
def test_plan_for_the_vehicle_s_own_parameters(tmp_path):
    """--params / --param and [flight] params reach the planner, the export and the check alike."""
    scen = tmp_path / "s.toml"
    scen.write_text("[flight]\nparams = { NAVL1_PERIOD = 15 }\n")
    parm = tmp_path / "plane.parm"
    parm.write_text("LIM_ROLL_CD 4000\nWP_RADIUS 60\n")
    out = tmp_path / "o"
    proc = run("plan", scen, "--out", out, "--params", parm, "--param", "TECS_SINK_MIN=1.5")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    doc = json.loads((out / "result.json").read_text())
    check = json.loads((out / "check.json").read_text())
    for params in (doc["flight"]["parameters"], check["parameters"]):
        assert (params["NAVL1_PERIOD"], params["ROLL_LIMIT_DEG"], params["WP_RADIUS"], params["TECS_SINK_MIN"]) == (
            15.0, 40.0, 60.0, 1.5)
    # a smaller TECS_SINK_MIN slows the speed loop's deceleration: a smaller speed change per waypoint
    assert doc["flight"]["envelope"]["speed_change_m_s"] < 4.0
    assert check["verdict"] == "PASS", check["reasons"]


@pytest.mark.slow
def test_infeasible_scenario_exits_3_with_reason(tmp_path):
    scen = tmp_path / "s.toml"
    scen.write_text("[channel]\ninterference_limit_dbm = -150.0\n")
    out = tmp_path / "out"
    proc = run("plan", scen, "--out", out)
    assert proc.returncode == 3, proc.stderr
    assert "infeasible" in proc.stderr and "interference_limit_dbm" in proc.stderr
    assert "Traceback" not in proc.stderr
    assert not out.exists()


def test_scenario_command_round_trips(tmp_path):
    proc = run("scenario", "--preset", "paper")
    assert proc.returncode == 0
    assert parse_scenario(proc.stdout) == PRESETS["paper"]
    assert proc.stdout.count("\n# ") > 40


def test_version_lists_dependencies_and_whether_the_flight_model_is_compiled(tmp_path):
    for cwd in (None, tmp_path):        # the source tree; the installed package (compiled by a regular install)
        proc = run("--version", cwd=cwd)
        assert proc.returncode == 0
        assert "uavplan" in proc.stdout and "cvxpy" in proc.stdout and "clarabel" in proc.stdout
        origin = subprocess.run([sys.executable, "-c", "import uavplan.arduplane.flight as f; print(f.__file__)"],
                                capture_output=True, text=True, cwd=cwd, check=True).stdout.strip()
        expected = "plain Python" if origin.endswith(".py") else "compiled (mypyc)"
        assert f"flight model {expected}" in proc.stdout, (origin, proc.stdout)


@pytest.mark.slow
def test_paper_method_from_cli(tmp_path):
    proc = run("plan", "--method", "paper", "--out", tmp_path / "p")
    assert proc.returncode == 0, proc.stderr
    doc = json.loads((tmp_path / "p" / "result.json").read_text())
    assert doc["method"] == "paper" and doc["scenario"]["solver"]["method"] == "paper"


@pytest.mark.slow
def test_export_each_format(planned, tmp_path):
    out, _ = planned
    for fmt, name in (("plan", "m.plan"), ("wpl", "m.waypoints"), ("geojson", "t.geojson"), ("kml", "t.kml"),
                      ("csv", "p.csv")):
        proc = run("export", out / "result.json", "--format", fmt, "-o", tmp_path / name)
        assert proc.returncode == 0, proc.stderr
        assert (tmp_path / name).stat().st_size > 100
    # Same bytes as the files written by plan for the same options.
    assert (tmp_path / "m.plan").read_text() == (out / "mission.plan").read_text()


@pytest.mark.slow
def test_export_never_overwrites_and_leaves_nothing_on_failure(planned, tmp_path):
    out, _ = planned
    target = tmp_path / "m.plan"
    target.write_text("precious")
    proc = run("export", out / "result.json", "--format", "plan", "-o", target)
    assert proc.returncode == 2 and "--force" in proc.stderr
    assert target.read_text() == "precious"
    bad = tmp_path / "new.plan"
    proc = run("export", out / "result.json", "--format", "plan", "-o", bad, "--airspeed-min", "25",
               "--airspeed-max", "30")
    assert proc.returncode == 2 and "inside the vehicle's [25, 30] m/s" in proc.stderr
    assert "Traceback" not in proc.stderr
    assert not bad.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.plan"]
    proc = run("export", tmp_path / "nothing.json", "--format", "plan", "-o", bad)
    assert proc.returncode == 2 and "not found" in proc.stderr


@pytest.mark.slow
def test_check_command(planned, tmp_path):
    out, _ = planned
    proc = run("check", out / "mission.plan", "--scenario", out / "result.json", "--out", tmp_path / "c")
    # The default plan (autopilot flight model) flies as planned: exit 0, PASS.
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "PASS" in proc.stdout
    doc = json.loads((tmp_path / "c" / "check.json").read_text())
    assert doc["verdict"] == "PASS" and doc["min_rate_flown_bps_hz"] >= doc["min_rate_planned_bps_hz"] - 0.05
    assert doc["parameters"]["ROLL_LIMIT_DEG"] == 45.0
    # The seed paper's coarse plan on its idealised model is not flyable on time by ArduPlane: exit 3.
    paper = tmp_path / "paper"
    assert run("plan", "--out", paper, "--method", "paper", "--no-check").returncode == 0
    proc = run("check", paper / "mission.plan", "--scenario", paper / "result.json", "--out", tmp_path / "cp")
    assert proc.returncode == 3, proc.stderr
    assert "FAIL" in proc.stdout and "off plan" in proc.stdout
    # With the vehicle's own parameters (a file and an override) the parameters used are reported.
    parm = tmp_path / "plane.parm"
    parm.write_text("LIM_ROLL_CD 3000\nWP_RADIUS 60\n")
    proc = run("check", out / "mission.waypoints", "--scenario", out / "result.json", "--out", tmp_path / "d",
               "--params", parm, "--param", "NAVL1_PERIOD=15", "--wind", "2,-1")
    assert proc.returncode in (0, 3), proc.stderr
    doc = json.loads((tmp_path / "d" / "check.json").read_text())
    assert (doc["parameters"]["ROLL_LIMIT_DEG"], doc["parameters"]["WP_RADIUS"], doc["parameters"]["NAVL1_PERIOD"]) == (
        30.0, 60.0, 15.0)
    proc = run("check", out / "mission.plan", "--scenario", out / "result.json", "--out", tmp_path / "e",
               "--param", "ROLL_LIMIT=30")
    assert proc.returncode == 2 and "did you mean" in proc.stderr and not (tmp_path / "e").exists()


def _copy_run(src, dst):
    import shutil

    _figures_drawn(src)              # not a figure half drawn in the copy
    shutil.copytree(src, dst)
    (dst / "notes.txt").write_text("mine")
    return dst


@pytest.mark.slow
def test_a_failed_export_keeps_the_solved_plan_and_force_clears_the_earlier_run(planned, tmp_path):
    """Exit 5: result.json (and plan.png) are written although the export failed; the earlier run's
    mission files and check.json, which would contradict the new result, are gone; the user's file stays."""
    out = _copy_run(planned[0], tmp_path / "o")
    old_result = (out / "result.json").read_text()
    proc = run("plan", "--out", out, "--force", "--airspeed-max", "20", "--method", "paper", "--plots", "wait")
    assert proc.returncode == 5, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "the plan is solved and kept in" in lines[0] and "export failed" in lines[0]
    assert sorted(p.name for p in out.iterdir()) == [".uavplan-run.json", "notes.txt", "plan.png", "result.json"]
    assert (out / "result.json").read_text() != old_result
    assert read_result(out / "result.json").min_rate_bps_hz > 0


@pytest.mark.slow
def test_check_into_a_plan_directory_keeps_its_inputs(planned, tmp_path):
    out = _copy_run(planned[0], tmp_path / "o")
    proc = run("check", out / "mission.plan", "--scenario", out / "result.json", "--out", out, "--force")
    assert proc.returncode == 0, proc.stderr
    # the earlier run's other files go; the check's inputs and the user's file stay
    assert sorted(p.name for p in out.iterdir()) == [".uavplan-run.json", "check.json", "check.png", "mission.plan",
                                                     "notes.txt", "power_schedule.csv", "result.json", "track.csv"]


@pytest.mark.slow
def test_mismatched_mission_schedule_and_scenario_are_named(planned, tmp_path):
    out = planned[0]
    px4 = tmp_path / "px4.plan"
    assert run("export", out / "result.json", "--format", "plan", "--autopilot", "px4", "-o", px4).returncode == 0
    proc = run("check", px4, "--scenario", out / "result.json", "--power-schedule", out / "power_schedule.csv",
               "--out", tmp_path / "c1")
    assert proc.returncode == 2, proc.stderr
    assert "ardupilot-numbered mission" in proc.stderr and "same --autopilot" in proc.stderr
    other = tmp_path / "twelve.toml"
    other.write_text("[time]\nslots = 12\n")
    proc = run("check", out / "mission.plan", "--scenario", other, "--out", tmp_path / "c2")
    assert proc.returncode == 2 and "T = 12 slots" in proc.stderr, proc.stderr
    moved = tmp_path / "moved.toml"
    moved.write_text("[origin]\nlat_deg = 35.35\n")
    proc = run("check", out / "mission.plan", "--scenario", moved, "--out", tmp_path / "c3")
    assert proc.returncode == 2 and "km from the scenario's launch site" in proc.stderr, proc.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["moved.toml", "px4.plan", "twelve.toml"]


@pytest.mark.slow
def test_plan_whose_check_fails_exits_3_and_keeps_its_files(tmp_path):
    """An autopilot-model plan promises to fly as planned: a wind beyond its margins makes its own
    check FAIL, which fails the plan (exit 3) while every file stays for inspection."""
    out = tmp_path / "o"
    proc = run("plan", "--out", out, "--wind=-45,0")
    assert proc.returncode == 3, proc.stderr
    assert proc.stderr.strip().splitlines()[-1].startswith("uavplan: error: the plan's mission fails its check")
    assert (out / "result.json").exists() and (out / "mission.plan").exists()
    text = (out / "check.json").read_text()
    assert "NaN" not in text and "Infinity" not in text  # strict JSON
    doc = json.loads(text)
    assert doc["verdict"] == "FAIL" and any("in the wind flown (wind 45.0 m/s from 90 deg" in r for r in doc["reasons"])
