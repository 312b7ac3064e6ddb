"""An unknown key is named as an unknown key on every path of the scenario reader: in every table, on a scenario
whose ship comes from an AIS file (and its protected vessels by MMSI), one with the ship's track given inline, a
fleet with vehicle types, a geodetic position — a typo, or a key of a newer version, never reaches a constructor
(whose message would be Python's, not ours)."""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from uavplan.app.cli import main
from uavplan.errors import ScenarioError
from uavplan.model.scenario import load_scenario
from uavplan.model.scenario.sections import _SECTIONS

EXAMPLES = Path(__file__).resolve().parents[3] / "examples"

TRACK = """
[time]
start_utc = "2026-06-01T12:00:00Z"
slots = 4
slot_s = 30.0

[ship]
track = [[1780315200.0, 35.30, -75.40, 5.0, 90.0], [1780315400.0, 35.30, -75.38, 5.0, 90.0]]
antenna_height_m = 12.0

[launch]
position_geo = { lat_deg = 35.2323, lon_deg = -75.6180, alt_amsl_m = 3.0 }
"""

FLEET_TYPES = """
[[fleet.vehicle_types]]
name = "a"
params_file = "arduplane_sitl_plane.parm"
"""

PATHS = {
    "ais": (EXAMPLES / "ais_voyage.toml").read_text(encoding="utf-8"),
    "track": TRACK,
    "fleet": (EXAMPLES / "fleet_small_uav.toml").read_text(encoding="utf-8"),
    "fleet_types": (EXAMPLES / "fleet_small_uav.toml").read_text(encoding="utf-8") + FLEET_TYPES,
    "small_uav": (EXAMPLES / "small_uav.toml").read_text(encoding="utf-8"),
}


def _with_key(text: str, table: str, key: str) -> str:
    """``text`` with ``key = 1`` in ``[table]`` (the table added when the text has none)."""
    header = re.compile(rf"^\[{re.escape(table)}\]\s*$", re.M)
    m = header.search(text)
    if m is None:
        return text + f"\n[{table}]\n{key} = 1\n"
    return text[:m.end()] + f"\n{key} = 1" + text[m.end():]


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    d = tmp_path_factory.mktemp("unknown")
    shutil.copytree(EXAMPLES / "ais", d / "ais")
    shutil.copy(EXAMPLES / "arduplane_sitl_plane.parm", d / "arduplane_sitl_plane.parm")
    return d


@pytest.mark.parametrize("path", sorted(PATHS))
def test_every_path_reads_without_the_unknown_key(folder, path):
    scenario = folder / f"{path}.toml"
    scenario.write_text(PATHS[path], encoding="utf-8")
    load_scenario(scenario)           # the base documents are valid: what fails below is the key alone


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(path=st.sampled_from(sorted(PATHS)), table=st.sampled_from(sorted(_SECTIONS)),
       key=st.from_regex(r"[a-z][a-z0-9_]{0,11}", fullmatch=True))
def test_an_unknown_key_in_any_table_on_any_path_is_named(folder, path, table, key):
    known = {f for f in _SECTIONS[table].__dataclass_fields__} | {"position_geo", "start_geo", "end_geo", "end_utc",
                                                                  "window"}
    if key in known:
        return
    scenario = folder / f"{path}-{table}.toml"
    scenario.write_text(_with_key(PATHS[path], table, key), encoding="utf-8")
    with pytest.raises(ScenarioError) as exc:
        load_scenario(scenario)
    message = str(exc.value)
    assert f"unknown key [{table}] {key}" in message, message
    assert "__init__" not in message and "argument" not in message


def test_the_cli_says_so_in_one_line_exit_2_nothing_written(folder, tmp_path, capsys):
    scenario = folder / "ship_routing.toml"
    scenario.write_text(_with_key(PATHS["ais"], "ship", "routing"), encoding="utf-8")
    out = tmp_path / "out"
    assert main(["plan", str(scenario), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "unknown key [ship] routing" in err[0], err
    assert not out.exists()
