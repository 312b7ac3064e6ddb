import dataclasses

import pytest

from uavplan.errors import ScenarioError
from uavplan.model.scenario import PRESETS, Scenario, load_scenario, parse_scenario, scenario_to_toml


def test_preset_is_the_paper():
    s = PRESETS["paper"]
    assert s.tbs.position_m == (0.0, 0.0, 100.0)
    assert s.ship.start_m == (50_000.0, 0.0, 10.0) and s.ship.end_m == (68_000.0, 0.0, 10.0)
    assert (s.time.slots, s.time.slot_s) == (10, 60.0)
    assert (s.uav.altitude_min_m, s.uav.altitude_max_m) == (2600.0, 5000.0)
    assert (s.uav.speed_min_m_s, s.uav.speed_max_m_s, s.uav.accel_max_m_s2) == (10.0, 60.0, 10.0)
    assert (s.channel.pathloss_db_at_ref, s.channel.ref_distance_m, s.channel.pathloss_exponent) == (116.7, 2600.0, 1.5)
    assert (s.uav.max_tx_power_dbm, s.channel.interference_limit_dbm, s.uav.energy_budget_j, s.channel.rician_k) == (
        40.0, -55.0, 4000.0, 31.3)


def test_toml_round_trip_is_exact():
    s = PRESETS["paper"]
    text = scenario_to_toml(s)
    assert parse_scenario(text) == s
    # Every key is present and commented.
    for sec in dataclasses.fields(s):
        section = getattr(s, sec.name)
        for f in dataclasses.fields(section):
            assert f"\n{f.name} = " in text
    assert text.count("\n# ") >= sum(len(dataclasses.fields(getattr(s, f.name))) for f in dataclasses.fields(s))


def test_round_trip_of_a_modified_scenario(tmp_path):
    s = PRESETS["paper"].replace(**{"uav.energy_budget_j": 123.5, "satellite_users.pattern": "random",
                                    "time.slots": 17, "ship.end_m": [70000, 500, 12]})
    p = tmp_path / "s.toml"
    p.write_text(scenario_to_toml(s))
    assert load_scenario(p) == s


def test_missing_keys_take_preset_values():
    s = parse_scenario("[uav]\nenergy_budget_j = 500\n")
    assert s.uav.energy_budget_j == 500.0
    assert s.uav.max_tx_power_dbm == PRESETS["paper"].uav.max_tx_power_dbm


@pytest.mark.parametrize("text, needle", [
    ("[uav]\nenergy_budget_j = -5\n", "[uav] energy_budget_j"),
    ("[uav]\nspeed_min_m_s = 70\n", "speed_min_m_s"),
    ("[uav]\naltitude_min_m = 6000\n", "altitude_min_m"),
    ("[uav]\nenergy_budget_j = \"lots\"\n", "expected a number"),
    ("[time]\nslots = 1\n", "[time] slots"),
    ("[time]\nslots = 2.5\n", "expected an integer"),
    ("[time]\nslots = true\n", "expected an integer"),
    ("[tbs]\nposition_m = [1, 2]\n", "[tbs] position_m"),
    ("[channel]\nrician_k = nan\n", "finite"),
    ("[channel]\ninterference_limit_dbm = -inf\n", "finite"),
    ("[solver]\nmethod = \"fats\"\n", "did you mean \"fast\""),
    ("[uav]\nenergy_budget = 5\n", "did you mean 'energy_budget_j'"),
    ("[uva]\nenergy_budget_j = 5\n", "did you mean 'uav'"),
    ("[ship]\nstart_m = [50000, 0, 3000]\n", "[ship] start_m"),
    ("uav = 3\n", "[uav] must be a table"),
])
def test_bad_values_name_the_key(text, needle):
    with pytest.raises(ScenarioError) as exc:
        parse_scenario(text, source="s.toml")
    assert needle in str(exc.value)
    assert str(exc.value).startswith("s.toml")
    assert "\n" not in str(exc.value)


def test_malformed_toml_gives_line_and_column():
    with pytest.raises(ScenarioError, match=r"^s.toml:3:\d+: malformed TOML"):
        parse_scenario("[uav]\nenergy_budget_j = 1\nmax_tx_power_dbm = = 3\n", source="s.toml")


def test_missing_file(tmp_path):
    with pytest.raises(ScenarioError, match="not found"):
        load_scenario(tmp_path / "nope.toml")


def test_dataclasses_are_frozen_and_validate_directly():
    s = Scenario()
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.uav.energy_budget_j = 1.0  # type: ignore[misc]
    with pytest.raises(ScenarioError):
        dataclasses.replace(s.uav, accel_max_m_s2=0.0)


def test_model_md_documents_every_scenario_key():
    """docs/MODEL.md's key table lists every key the loader accepts, with its range."""
    import dataclasses
    from pathlib import Path

    from uavplan.model.scenario import _SECTIONS

    doc = (Path(__file__).resolve().parents[3] / "docs" / "MODEL.md").read_text(encoding="utf-8")
    for name, cls in _SECTIONS.items():
        for f in dataclasses.fields(cls):
            assert f"| `{name}.{f.name}` |" in doc, f"{name}.{f.name} missing from docs/MODEL.md"
