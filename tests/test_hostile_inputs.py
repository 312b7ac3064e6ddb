"""Hostile inputs, property-based: every wrong type, NaN/inf, out-of-range or contradictory value,
truncated or mangled file and bad option value ends as a :class:`UavplanError` (exit 2) whose
one-line message names the field — never another exception — and nothing is written.

The expected ranges below are written from the documentation (``uavplan <command> --help``,
docs/ERRORS.md), not read from the code, so an option that silently accepts nonsense fails here.
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import json
import math
import subprocess
import sys

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mission_io.qgc_plan import parse_qgc_plan, write_qgc_plan
from mission_io.schedule import read_schedule
from mission_io.wpl import parse_wpl, write_wpl
from uavplan.app.cli import build_parser, main
from uavplan.app.sweep import load_sweep
from uavplan.errors import InputError, MissionFormatError, ScenarioError
from uavplan.model.scenario import _SECTIONS, PRESETS, parse_scenario, scenario_from_dict, scenario_to_toml
from uavplan.model.vehicle import (
    PARAM_NAMES,
    AutopilotParams,
    canonical_param,
    check_param_table,
    parse_param_overrides,
)

FAST = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])

# Values of every kind a TOML file or a careless script can put where a number is expected.
HOSTILE = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, -0.0, -1.0, 1e-300, 1e300, -1e300, 2.0**63, float("nan"), float("inf"), -float("inf")]),
    st.integers(min_value=-(10**30), max_value=10**30),
    st.booleans(),
    st.text(max_size=12),
    st.lists(st.floats(allow_nan=True), max_size=4),
    st.dictionaries(st.text(max_size=6), st.integers(), max_size=2),
)
KEYS = [(name, f.name) for name, cls in _SECTIONS.items() for f in dataclasses.fields(cls)]


def _one_line(exc: Exception) -> str:
    text = str(exc)
    assert text and "\n" not in text, text
    return text


@pytest.mark.slow
@FAST
@given(key=st.sampled_from(KEYS), value=HOSTILE)
def test_scenario_values_are_validated_or_refused_naming_the_key(key, value):
    section, name = key
    try:
        scenario = scenario_from_dict({section: {name: value}})
    except ScenarioError as exc:
        assert name in _one_line(exc) or "params" in name
        return
    stored = getattr(getattr(scenario, section), name)
    for v in (stored if isinstance(stored, (tuple, list)) else
              stored.values() if isinstance(stored, dict) else [stored]):
        assert not isinstance(v, float) or math.isfinite(v)


@FAST
@given(changes=st.dictionaries(st.sampled_from([f"{s}.{n}" for s, n in KEYS if n != "params"]),
                               st.one_of(st.floats(-1e7, 1e7), st.integers(-100, 100_000)), min_size=2, max_size=5))
def test_contradictory_scenarios_are_refused_with_one_line(changes):
    """Several numeric keys at once: a contradiction (speed_min above speed_max, a ship above the
    UAV's floor, ...) is one ScenarioError naming one of the keys involved."""
    try:
        PRESETS["paper"].replace(**changes)
    except ScenarioError as exc:
        text = _one_line(exc)
        assert any(k.split(".")[1] in text for k in changes) or "altitude_min_m" in text


@FAST
@given(cut=st.integers(min_value=0, max_value=len(scenario_to_toml(PRESETS["paper"]))))
def test_truncated_scenario_file(cut):
    text = scenario_to_toml(PRESETS["paper"])[:cut]
    try:
        parse_scenario(text, source="s.toml")
    except ScenarioError as exc:
        assert _one_line(exc).startswith("s.toml")


@FAST
@given(table=st.dictionaries(st.sampled_from(sorted(PARAM_NAMES) + ["ROLL_LIMT_DEG", "LIM_ROLL_CD", "x"]), HOSTILE,
                             min_size=1, max_size=3))
def test_vehicle_parameters(table):
    try:
        AutopilotParams(**check_param_table(table, "[flight] params"))
    except InputError as exc:
        text = _one_line(exc)
        names = {str(n) for n in table} | {c[0] for n in table if (c := canonical_param(str(n), 0.0))}
        assert any(n in text for n in names) or "AIRSPEED" in text or "PERF_" in text


@FAST
@given(item=st.text(max_size=30))
def test_param_overrides(item):
    try:
        parse_param_overrides([item])
    except InputError as exc:
        assert _one_line(exc).startswith("--param")


# ---- sweep files -------------------------------------------------------------------------------

def _toml(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, float):
        return "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf") if math.isinf(value) else repr(value)
    if isinstance(value, list):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{ " + ", ".join(f"{json.dumps(k)} = {_toml(v)}" for k, v in value.items()) + " }"
    return str(value)


SWEEP_VALUES = st.one_of(HOSTILE.filter(lambda v: not isinstance(v, dict) or all(v)),
                         st.lists(st.sampled_from([22.0, 26.0, -5.0, 1e9]), min_size=0, max_size=3))
SWEEP_KEYS = st.sampled_from(["name", "base", "methods", "check", "monte_carlo_rounds", "bogus"])
RANDOM_DOC = st.fixed_dictionaries({}, optional={
    "count": st.one_of(st.integers(-5, 10**12), HOSTILE),
    "seed": st.one_of(st.integers(-5, 10**20), HOSTILE),
    "seed_offset": st.one_of(st.integers(-5, 10**12), HOSTILE),
    "uniform": st.one_of(st.dictionaries(st.sampled_from(["uav.energy_budget_j", "uav.max_tx_power_dbm", "nope.x"]),
                                         st.lists(st.one_of(st.floats(allow_nan=True), st.text(max_size=3)),
                                                  max_size=3), max_size=2), HOSTILE),
    "choice": st.one_of(st.dictionaries(st.sampled_from(["channel.interference_limit_dbm"]),
                                        st.lists(st.floats(-80, 0), max_size=2), max_size=1), HOSTILE),
})


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                  HealthCheck.function_scoped_fixture])
@given(top=st.dictionaries(SWEEP_KEYS, SWEEP_VALUES, max_size=3),
       grid=st.dictionaries(st.sampled_from(["uav.max_tx_power_dbm", "uav.energy_budget_j", "time.slots", "x"]),
                            SWEEP_VALUES, max_size=2),
       random=st.one_of(st.none(), RANDOM_DOC))
def test_sweep_files(tmp_path, top, grid, random):
    lines = ["[sweep]"] + [f"{k} = {_toml(v)}" for k, v in top.items()]
    if grid:
        lines += ["[sweep.grid]"] + [f"{json.dumps(k)} = {_toml(v)}" for k, v in grid.items()]
    if random is not None:
        lines += ["[sweep.random]"] + [f"{k} = {_toml(v)}" for k, v in random.items()]
    path = tmp_path / "s.toml"
    path.write_text("\n".join(lines) + "\n")
    before = sorted(p.name for p in tmp_path.iterdir())
    try:
        spec = load_sweep(path)
    except (InputError, ScenarioError) as exc:
        _one_line(exc)
    else:
        assert 1 <= len(spec.tasks()) <= 100_000
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # loading writes nothing


# ---- mission and schedule files ----------------------------------------------------------------

def _mission_texts(flyable_result):
    from mission_io.export import make_export

    exp = make_export(flyable_result[2])
    return write_wpl(exp.mission), write_qgc_plan(exp.mission)


@pytest.fixture(scope="module")
def mission_texts(flyable_result):
    return _mission_texts(flyable_result)


MANGLE = st.one_of(st.sampled_from(["nan", "inf", "-inf", "1e400", "-1", "", "x", "0x10", "1e9", "99999999999"]),
                   st.text(max_size=6))


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_mangled_waypoints_files(mission_texts, data):
    lines = mission_texts[0].splitlines()
    k = data.draw(st.integers(0, len(lines) - 1))
    how = data.draw(st.sampled_from(["token", "truncate", "drop"]))
    if how == "truncate":
        text = mission_texts[0][: data.draw(st.integers(0, len(mission_texts[0])))]
    else:
        tokens = lines[k].split("\t")
        j = data.draw(st.integers(0, len(tokens) - 1))
        if how == "token":
            tokens[j] = data.draw(MANGLE)
        else:
            del tokens[j]
        lines[k] = "\t".join(tokens)
        text = "\n".join(lines) + "\n"
    try:
        parse_wpl(text, source="m.waypoints")
    except MissionFormatError as exc:
        assert _one_line(exc).startswith("m.waypoints")


JSON_HOSTILE = st.one_of(st.none(), st.booleans(), st.floats(allow_nan=True), st.integers(-(2**70), 2**70),
                         st.text(max_size=5), st.lists(st.integers(), max_size=8), st.just({}))


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_mangled_plan_files(mission_texts, data):
    doc = json.loads(mission_texts[1])
    how = data.draw(st.sampled_from(["item", "param", "top", "truncate"]))
    items = doc["mission"]["items"]
    if how == "item":
        item = items[data.draw(st.integers(0, len(items) - 1))]
        item[data.draw(st.sampled_from(sorted(item)))] = data.draw(JSON_HOSTILE)
    elif how == "param":
        item = items[data.draw(st.integers(0, len(items) - 1))]
        item["params"][data.draw(st.integers(0, 6))] = data.draw(JSON_HOSTILE)
    elif how == "top":
        section = data.draw(st.sampled_from(["mission", "geoFence", "rallyPoints", "fileType", "version"]))
        doc[section] = data.draw(JSON_HOSTILE)
    text = json.dumps(doc)
    if how == "truncate":
        text = text[: data.draw(st.integers(0, len(text)))]
    try:
        parse_qgc_plan(text, source="m.plan")
    except MissionFormatError as exc:
        assert _one_line(exc).startswith("m.plan")


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(row=st.lists(MANGLE, min_size=0, max_size=5))
def test_mangled_power_schedules(tmp_path, row):
    path = tmp_path / "p.csv"
    path.write_text("t_s,seq,power_w,power_dbm\n0.0,2,1.0,30.0\n" + ",".join(row) + "\n")
    try:
        read_schedule(path)
    except MissionFormatError as exc:
        assert _one_line(exc).startswith(str(path))


# ---- numeric command-line options --------------------------------------------------------------

# option -> (commands, low, high, low open, integer): the ranges the --help texts document
OPTIONS = {
    "--takeoff-alt": (("plan", "export"), 0.0, 10_000.0, True, False),
    "--airspeed-min": (("plan", "export"), 0.0, 150.0, True, False),
    "--airspeed-max": (("plan", "export"), 0.0, 150.0, True, False),
    "--transit-speed": (("plan", "export"), 0.0, 150.0, True, False),
    "--reduce-tolerance-m": (("plan", "export"), 0.0, 100_000.0, True, False),
    "--speed-lead": (("plan", "export"), 0.0, 60.0, False, False),
    "--launch-heading": (("plan", "export", "check"), -360.0, 360.0, False, False),
    "--rate-tolerance": (("plan", "check"), 0.0, 100.0, False, False),
    "--timing-tolerance": (("plan", "check"), 0.0, 3600.0, True, False),
    "--timeout": (("upload", "download"), 0.0, 60.0, True, False),
    "--retries": (("upload", "download"), 0, 1000, False, True),
    "--wait": (("upload", "download"), 0.0, 3600.0, True, False),
    "--target-system": (("upload", "download"), 1, 255, False, True),
    "--target-component": (("upload", "download"), 0, 255, False, True),
    "--workers": (("sweep", "reproduce"), 1, 1024, False, True),
    "--monte-carlo": (("reproduce",), 1, 10_000_000, False, True),
}
REQUIRED = {"plan": [], "export": ["r.json", "--format", "plan", "-o", "x.plan"],
            "check": ["m.plan", "--scenario", "s.toml"], "upload": ["m.plan", "--connect", "udpout:127.0.0.1:1"],
            "download": ["-o", "x.plan", "--connect", "udpout:127.0.0.1:1"], "sweep": ["s.toml", "--out", "o"],
            "reproduce": ["--out", "o"]}
NUMBER_TEXT = st.one_of(st.floats(allow_nan=True, allow_infinity=True).map(repr),
                        st.integers(-(10**12), 10**12).map(str),
                        st.sampled_from(["nan", "inf", "-inf", "1e6", "1e-9", "0", "-0", "", "abc", "1,5", "0x1A",
                                         "1_000", " 5", "١٢"]),
                        st.text(max_size=6))


@pytest.mark.slow
@settings(max_examples=400, deadline=None)
@given(option=st.sampled_from(sorted(OPTIONS)), text=NUMBER_TEXT, data=st.data())
def test_numeric_options_accept_only_their_documented_range(option, text, data):
    commands, lo, hi, lo_open, integer = OPTIONS[option]
    command = data.draw(st.sampled_from(commands))
    err = io.StringIO()
    try:
        with contextlib.redirect_stderr(err):
            args = build_parser().parse_args([command, *REQUIRED[command], f"{option}={text}"])
    except SystemExit as exc:
        assert exc.code == 2
        lines = err.getvalue().strip().splitlines()
        assert len(lines) == 1 and option in lines[0], err.getvalue()
        return
    value = getattr(args, option.lstrip("-").replace("-", "_"))
    assert isinstance(value, int) if integer else isinstance(value, float)
    assert math.isfinite(value) and (value > lo if lo_open else value >= lo) and value <= hi, (option, text, value)


# ---- through the real CLI: exit 2, one line, nothing written ------------------------------------

def _run(*args, cwd):
    return subprocess.run([sys.executable, "-m", "uavplan", *map(str, args)], capture_output=True, text=True,
                          cwd=cwd, timeout=120)


@pytest.mark.slow
@pytest.mark.parametrize("argv, needle", [
    (["plan", "--takeoff-alt", "1e6"], "--takeoff-alt"),
    (["plan", "--timing-tolerance", "-1"], "--timing-tolerance"),
    (["plan", "--wind", "nan,0"], "--wind"),
    (["plan", "--wind", "3"], "--wind"),
    (["plan", "--wind", "150,0"], "--wind"),
    (["check", "m.plan", "--scenario", "s.toml", "--launch-heading", "inf"], "--launch-heading"),
    (["sweep", "s.toml", "--out", "o", "--workers", "0"], "--workers"),
    (["reproduce", "--out", "o", "--monte-carlo", "-5"], "--monte-carlo"),
    (["reproduce", "--out", "o", "--figures", ","], "--figures"),
    (["upload", "m.plan", "--connect", "udpin:127.0.0.1:99999"], "port"),
    (["upload", "m.plan", "--connect", "udpout:127.0.0.1:14550", "--timeout", "0"], "--timeout"),
    (["upload", "m.plan", "--connect", "udpout:127.0.0.1:14550", "--target-system", "300"], "--target-system"),
    (["download", "-o", "x.plan", "--connect", "/dev/ttyUSB-none"], "/dev/ttyUSB-none"),
])
def test_bad_options_through_the_cli(tmp_path, argv, needle):
    (tmp_path / "s.toml").write_text("")
    (tmp_path / "m.plan").write_text(write_qgc_plan(_tiny_mission()))
    before = sorted(p.name for p in tmp_path.iterdir())
    proc = _run(*argv, cwd=tmp_path)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0] and "Traceback" not in proc.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == before


def _tiny_mission():
    from uavplan.arduplane.mission import Mission, MissionItem, home_item

    home = home_item(35.25, -75.53, 0.0)
    return Mission(items=(MissionItem(command=16, frame=3, latitude_deg=35.26, longitude_deg=-75.52,
                                      altitude_m=100.0),),
                   home=home, flavour="ardupilot")


@pytest.mark.slow
def test_sweep_out_that_is_a_file_and_an_unreachable_scheduler(tmp_path):
    (tmp_path / "s.toml").write_text('[sweep]\n[sweep.grid]\n"uav.max_tx_power_dbm" = [30.0]\n')
    (tmp_path / "afile").write_text("mine")
    proc = _run("sweep", "s.toml", "--out", "afile", cwd=tmp_path)
    assert proc.returncode == 2 and "not a directory" in proc.stderr and "Traceback" not in proc.stderr
    assert (tmp_path / "afile").read_text() == "mine"
    proc = _run("sweep", "s.toml", "--out", "o", "--scheduler", "nonexistent.invalid:8786", cwd=tmp_path)
    assert proc.returncode == 2 and "cannot be resolved" in proc.stderr
    proc = _run("sweep", "s.toml", "--out", "o", "--scheduler", "127.0.0.1:1", cwd=tmp_path)
    assert proc.returncode == 4 and "no Dask scheduler answers" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile", "s.toml"]


@pytest.mark.slow
def test_a_huge_random_sweep_is_refused_before_it_expands(tmp_path):
    (tmp_path / "s.toml").write_text("[sweep]\n[sweep.random]\ncount = 100000\n[sweep.grid]\n"
                                     '"uav.max_tx_power_dbm" = [22.0, 26.0]\n')
    proc = _run("sweep", "s.toml", "--out", "o", cwd=tmp_path)
    assert proc.returncode == 2 and "200,000 plans" in proc.stderr and "split it" in proc.stderr
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("command", ["check", "upload", "fly"])
@pytest.mark.parametrize("kind", ["absolute", "dotdot", "symlink", "itself"])
def test_a_campaign_sortie_folder_linked_out_of_the_campaign_is_refused(tmp_path, capsys, command, kind):
    """A campaign.json handed over by someone else reaches nothing outside its folder: a sortie ``dir`` that is
    absolute, climbs out with ``..``, is a symbolic link pointing out, or is the campaign's folder itself."""
    outside = tmp_path / "elsewhere"
    outside.mkdir()
    (outside / "result.json").write_text("{}", encoding="utf-8")
    camp = tmp_path / "camp"
    camp.mkdir()
    d = {"absolute": str(outside), "dotdot": "../elsewhere", "symlink": "sortie_01", "itself": "."}[kind]
    if kind == "symlink":
        (camp / "sortie_01").symlink_to(outside, target_is_directory=True)
    doc = {"schema": "uavplan.campaign/1", "vehicles_used": 1, "handovers": [],
           "sorties": [{"sortie": 1, "vehicle": 1, "system_id": 1, "dir": d, "launch_utc": "2026-06-01T12:00:00Z"}]}
    (camp / "campaign.json").write_text(json.dumps(doc), encoding="utf-8")
    link = ["--connect", "udpin:127.0.0.1:9"] if command != "check" else ["--out", str(tmp_path / "o")]
    assert main([command, str(camp / "campaign.json"), *link]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "is not a folder inside the campaign's folder" in err[0], err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["camp", "elsewhere"]
