"""The envelope computed once per (scenario, parameters) — in a process and across processes, through the cache
on disk — and never read for anything it was not made of."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

import uavplan.arduplane.envelope as envelope
from uavplan.arduplane.envelope import cache_dir, flight_envelope
from uavplan.model.scenario import PRESETS
from uavplan.model.vehicle import params_for

SC = PRESETS["paper"].replace(**{"time.slots": 8, "time.slot_s": 30.0})


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("UAVPLAN_CACHE_DIR", str(tmp_path / "cache"))
    envelope._ENVELOPES.clear()
    yield tmp_path / "cache"
    envelope._ENVELOPES.clear()


def _no_flights(monkeypatch):
    def refuse(*a, **k):
        raise AssertionError("the probe flew although the envelope was cached")
    monkeypatch.setattr(envelope, "fly_mission", refuse)


def test_a_second_process_reads_the_envelope_instead_of_flying(cache, monkeypatch):
    p = params_for(SC)
    first = flight_envelope(SC, p)
    files = list((cache / "envelopes").glob("*.json"))
    assert len(files) == 1 and json.loads(files[0].read_text())["key"] == envelope.envelope_key(SC, p)
    envelope._ENVELOPES.clear()                       # as a new process would start
    _no_flights(monkeypatch)
    assert flight_envelope(SC, p) == first
    # a scenario change the envelope is not made of (the ship's power cap) reads the same entry
    assert flight_envelope(SC.replace(**{"uav.max_tx_power_dbm": 20.0}), p) == first


@pytest.mark.parametrize("change", [{"uav.speed_min_m_s": 17.0}, {"time.slot_s": 20.0}, {"flight.turn_max_deg": 30.0},
                                    {"weather.wind_speed_m_s": 3.0}, {"origin.alt_amsl_m": 50.0}])
def test_anything_the_envelope_is_made_of_misses_the_cache(cache, change):
    p = params_for(SC)
    flight_envelope(SC, p)
    assert envelope.envelope_key(SC.replace(**change), p) != envelope.envelope_key(SC, p)


def test_other_parameters_or_another_model_source_miss(cache, monkeypatch):
    p = params_for(SC)
    flight_envelope(SC, p)
    other = type(p)(**{**p.as_dict(), "NAVL1_PERIOD": p.NAVL1_PERIOD + 2.0})
    assert envelope.envelope_key(SC, other) != envelope.envelope_key(SC, p)
    monkeypatch.setattr(envelope, "_FINGERPRINT", "a changed flight model")
    assert envelope.envelope_key(SC, p) != envelope.envelope_key(SC, other)
    envelope._ENVELOPES.clear()
    flight_envelope(SC, p)
    assert len(list((cache / "envelopes").glob("*.json"))) == 2


def test_a_corrupt_entry_is_recomputed_and_a_read_only_cache_is_no_error(cache, monkeypatch):
    p = params_for(SC)
    good = flight_envelope(SC, p)
    (f,) = (cache / "envelopes").glob("*.json")
    f.write_text("{not json")
    envelope._ENVELOPES.clear()
    assert flight_envelope(SC, p) == good
    assert json.loads(f.read_text())["key"] == envelope.envelope_key(SC, p)
    monkeypatch.setenv("UAVPLAN_CACHE_DIR", "/proc/uavplan-cannot-write-here")
    envelope._ENVELOPES.clear()
    assert flight_envelope(SC, p) == good


def test_off_keeps_nothing(tmp_path, monkeypatch):
    monkeypatch.setenv("UAVPLAN_CACHE_DIR", "off")
    assert cache_dir() is None
    monkeypatch.delenv("UAVPLAN_CACHE_DIR")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert cache_dir() == tmp_path / "uavplan"


@pytest.mark.slow
def test_plan_then_check_in_two_processes_fly_the_probe_once(tmp_path):
    """`uavplan plan` writes the envelope; `uavplan check` of its mission in a new process reads it (the check's
    wall time without the probe flights is what it reports)."""
    env = {**os.environ, "UAVPLAN_CACHE_DIR": str(tmp_path / "cache")}
    out = tmp_path / "out"
    r = subprocess.run([sys.executable, "-m", "uavplan", "plan", "--no-check", "--out", str(out)], env=env,
                       capture_output=True, text=True, cwd=Path(__file__).resolve().parents[3])
    assert r.returncode == 0, r.stderr
    entries = list((tmp_path / "cache" / "envelopes").glob("*.json"))
    assert len(entries) == 1
    before = (entries[0].stat().st_ino, entries[0].read_bytes())      # a rewrite is a new file (os.replace)
    r = subprocess.run([sys.executable, "-m", "uavplan", "check", str(out / "mission.plan"), "--scenario",
                        str(out / "result.json"), "--out", str(tmp_path / "c")], env=env, capture_output=True,
                       text=True)
    assert r.returncode == 0, r.stdout + r.stderr
    assert [(e.stat().st_ino, e.read_bytes()) for e in (tmp_path / "cache" / "envelopes").glob("*.json")] == [before]
    cached = json.loads(entries[0].read_text())["envelope"]
    guarantee = json.loads((tmp_path / "c" / "check.json").read_text())["guarantee"]
    assert guarantee["position_margin_m"] == pytest.approx(cached["position_margin_m"], abs=1e-3)


def test_the_cache_is_bounded_the_least_recently_used_dropped_first(tmp_path):
    """Past CACHE_MAX_ENTRIES the entries used longest ago go; an entry unused for CACHE_MAX_AGE_S goes whatever
    the count; a read makes an entry the newest."""
    now = 2_000_000_000.0
    d = tmp_path / "envelopes"
    d.mkdir()
    n = envelope.CACHE_MAX_ENTRIES + 10
    for k in range(n):                          # entry k last used k hours ago
        p = d / f"{k:04d}.json"
        p.write_text("{}")
        os.utime(p, (now - 3600.0 * k, now - 3600.0 * k))
    assert envelope.prune_cache(d, now_s=now) == 10
    kept = sorted(p.name for p in d.glob("*.json"))
    assert kept == [f"{k:04d}.json" for k in range(envelope.CACHE_MAX_ENTRIES)]
    old = d / "0000.json"
    os.utime(old, (now - envelope.CACHE_MAX_AGE_S - 1.0,) * 2)
    assert envelope.prune_cache(d, now_s=now) == 1 and not old.exists()


def test_a_cache_hit_marks_the_entry_used(cache):
    p = params_for(SC)
    flight_envelope(SC, p)
    (entry,) = (cache / "envelopes").glob("*.json")
    os.utime(entry, (1_000_000_000.0, 1_000_000_000.0))
    envelope._ENVELOPES.clear()
    flight_envelope(SC, p)
    assert entry.stat().st_mtime > 1_500_000_000.0
