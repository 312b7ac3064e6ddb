"""A campaign re-planned with a newer ship track reuses every sortie whose own slots see the same ship: planned once,
copied whole the second time (the same mission to the byte), the rest planned again — and nothing is reused across a
change that reaches a sortie's slots, or with ``UAVPLAN_CACHE_DIR=off``."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

from tests.campaigns import EXAMPLE, with_fleet
from uavplan.app.cli import main
from uavplan.app.drawing import PUT_OFF
from uavplan.model.scenario import load_scenario
from uavplan.voyage.tracks import datetime_text

START = "2026-06-01T12:00:00Z"
SLOTS = 50


def _scene(tmp_path: Path, name: str, turn_after_s: float | None) -> Path:
    """The fleet example on the clock with its ship as a track (rows every 10 s along its line; from
    ``turn_after_s`` on it turns north instead)."""
    text = EXAMPLE.read_text(encoding="utf-8").replace("slots = 120\n", f'slots = {SLOTS}\nstart_utc = "{START}"\n')
    text = text.replace('params_file = "arduplane_sitl_plane.parm"',
                        f'params_file = "{EXAMPLE.parent / "arduplane_sitl_plane.parm"}"')
    text = with_fleet(text, {"sortie_service_s": "220.0"})
    plain = tmp_path / f"{name}_plain.toml"
    plain.write_text(text, encoding="utf-8")
    sc = load_scenario(plain)
    t0 = sc.start_unix_s
    a, b = np.array([3000.0, 500.0]), np.array([5000.0, 1700.0])
    span = SLOTS * 10.0
    rows = []
    for t in np.arange(-60.0, span + 900.0, 10.0):
        p = a + (b - a) * t / span
        if turn_after_s is not None and t > turn_after_s:
            p = a + (b - a) * turn_after_s / span + np.array([0.0, 6.0]) * (t - turn_after_s)
        lat, lon, _ = sc.frame.local_to_geodetic(p[0], p[1], 0.0)
        rows.append(f"[{t0 + t:.1f}, {float(lat):.9f}, {float(lon):.9f}, 4.6, 59.0]")
    text = text.replace("[ship]\n", "[ship]\nantenna_height_m = 5.0\nextrapolate_max_s = 3600.0\ntrack = ["
                        + ", ".join(rows) + "]\n", 1)
    path = tmp_path / f"{name}.toml"
    path.write_text(text, encoding="utf-8")
    return path


def _campaign(scene: Path, out: Path, plots: str = "none") -> dict:
    assert main(["campaign", str(scene), "--out", str(out), "--no-check", "--plots", plots]) == 0
    return json.loads((out / "campaign.json").read_text(encoding="utf-8"))


@pytest.mark.slow
def test_a_re_planned_campaign_reuses_the_sorties_it_did_not_change(tmp_path, monkeypatch):
    monkeypatch.setenv("UAVPLAN_CACHE_DIR", str(tmp_path / "cache"))
    first = _campaign(_scene(tmp_path, "a", None), tmp_path / "a", plots="wait")
    assert first["sorties_reused"] == 0 and len(first["sorties"]) >= 2
    end_1 = first["sorties"][0]["off_station_s"]
    # the same campaign again, the ship turning after the first sortie's slots (a newer forecast)
    second = _campaign(_scene(tmp_path, "b", end_1 + 40.0), tmp_path / "b")
    s1a, s1b = first["sorties"][0], second["sorties"][0]
    assert s1b["reused"] and s1b["dir"] == s1a["dir"]
    for name in ("mission.plan", "result.json", "power_schedule.csv"):
        assert (tmp_path / "b" / s1b["dir"] / name).read_bytes() == (tmp_path / "a" / s1a["dir"] / name).read_bytes()
    assert not any(s["reused"] for s in second["sorties"][1:])          # each sees the turn
    # the figures are drawn where the campaign keeps its sorties, not in the cache: the first campaign's sortie has
    # its plan.png; the same sortie reused by a campaign drawn without figures has none, nor their put-off drawings
    assert (tmp_path / "a" / s1a["dir"] / "plan.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not {"plan.png", PUT_OFF} & {p.name for p in (tmp_path / "b" / s1b["dir"]).iterdir()}
    assert second["sorties_reused"] == 1
    assert not math.isclose(second["min_rate_bps_hz"], 0.0)


def test_nothing_is_kept_or_found_with_the_cache_off(tmp_path, monkeypatch):
    from uavplan.app.sortie_cache import cached_sortie, keep_sortie

    files = tmp_path / "sortie"
    files.mkdir()
    (files / "mission.plan").write_text("{}")
    monkeypatch.setenv("UAVPLAN_CACHE_DIR", str(tmp_path / "cache"))
    keep_sortie("k1", {"status": "ok"}, files)
    got = cached_sortie("k1", tmp_path / "copy")
    assert got == {"status": "ok", "cached": True} and (tmp_path / "copy" / "mission.plan").read_text() == "{}"
    monkeypatch.setenv("UAVPLAN_CACHE_DIR", "off")
    keep_sortie("k2", {"status": "ok"}, files)
    assert cached_sortie("k1", tmp_path / "copy2") is None and not (tmp_path / "copy2").exists()
    assert not (tmp_path / "cache" / "sorties" / "k2").exists()


@pytest.mark.slow
def test_the_rest_of_a_campaign_on_its_cuts_reuses_what_did_not_change(tmp_path, monkeypatch, capsys):
    """Before sortie 2's launch, the rest of the campaign planned again on its cuts (``--cuts-from``) from sortie 2's
    first slot: the same sorties, the same missions to the byte, all found in the cache — and with the ship turning
    after sortie 2's slots, sortie 2 still reused and the later ones planned anew."""
    monkeypatch.setenv("UAVPLAN_CACHE_DIR", str(tmp_path / "cache"))
    first = _campaign(_scene(tmp_path, "a", None), tmp_path / "a", plots="wait")
    s2 = first["sorties"][1]
    for name, turn in (("rest", None), ("rest_turn", s2["off_station_s"] + 40.0)):
        text = _scene(tmp_path, name, turn).read_text(encoding="utf-8")
        start = datetime_text(load_scenario(tmp_path / "a_plain.toml").start_unix_s + s2["first_slot"] * 10.0)
        e0 = load_scenario(tmp_path / "a_plain.toml").uav.energy_budget_j      # the window's: the rest its share
        rest = SLOTS - s2["first_slot"]
        text = text.replace(f'start_utc = "{START}"', f'start_utc = "{start}"').replace(
            f"slots = {SLOTS}\n", f"slots = {rest}\n")
        text = re.sub(r"(?m)^energy_budget_j = .*$", f"energy_budget_j = {e0 * rest / SLOTS!r}", text, count=1)
        (tmp_path / f"{name}.toml").write_text(text, encoding="utf-8")
        assert main(["campaign", str(tmp_path / f"{name}.toml"), "--out", str(tmp_path / name), "--no-check",
                     "--cuts-from", str(tmp_path / "a" / "campaign.json")]) == 0
        doc = json.loads((tmp_path / name / "campaign.json").read_text(encoding="utf-8"))
        assert [s["last_slot"] + s2["first_slot"] for s in doc["sorties"]] == [s["last_slot"] for s in
                                                                             first["sorties"][1:]]
        reused = [s["reused"] for s in doc["sorties"]]
        assert reused == ([True] * len(reused) if turn is None else [True] + [False] * (len(reused) - 1)), reused
        got = tmp_path / name / doc["sorties"][0]["dir"] / "mission.plan"
        assert got.read_bytes() == (tmp_path / "a" / s2["dir"] / "mission.plan").read_bytes()
    assert "on the cuts of the earlier campaign" in capsys.readouterr().out
