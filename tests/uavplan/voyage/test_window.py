"""``[time] window = "ais"`` and ``[time] end_utc``: the window resolved at load into start_utc and slots, against
the recording read independently (the csv module, the served ship's and the protected vessels' report times)."""

from __future__ import annotations

import csv
import math
import shutil
from datetime import datetime, timezone
from pathlib import Path

import pytest

from uavplan.app.cli import main
from uavplan.model.scenario import load_scenario

EXAMPLES = Path(__file__).resolve().parents[3] / "examples"
SHIP, PROTECTED = 367123450, (367555001, 367555002)


def _span(mmsi: int) -> tuple[float, float]:
    times = []
    for row in csv.DictReader((EXAMPLES / "ais" / "voyage.csv").read_text(encoding="ascii").splitlines()):
        if int(row["MMSI"]) == mmsi and abs(float(row["LAT"])) <= 90:
            times.append(datetime.fromisoformat(row["BaseDateTime"]).replace(tzinfo=timezone.utc).timestamp())
    return min(times), max(times)


def _scenario(tmp_path: Path, time_table: str) -> Path:
    shutil.copytree(EXAMPLES / "ais", tmp_path / "ais")
    text = (EXAMPLES / "ais_voyage.toml").read_text(encoding="utf-8")
    a = text.index("[time]")
    b = text.index("[ship]")
    path = tmp_path / "voyage.toml"
    path.write_text(text[:a] + "[time]\n" + time_table + "\n\n" + text[b:].replace("voyage.nmea", "voyage.csv"),
                    encoding="utf-8")
    return path


def test_the_whole_voyage_is_the_window_every_vessel_is_recorded_over(tmp_path):
    sc = load_scenario(_scenario(tmp_path, 'window = "ais"\nslot_s = 30.0'))
    first = max(math.ceil(_span(m)[0]) for m in (SHIP, *PROTECTED))
    last = min(math.floor(_span(m)[1]) for m in (SHIP, *PROTECTED))
    assert sc.start_unix_s == first
    assert sc.time.slots == math.floor((last - first) / 30.0)
    assert sc.start_unix_s + sc.time.slots * 30.0 <= last           # no dead reckoning past the recording


def test_an_end_time_gives_the_slots_from_the_start(tmp_path):
    sc = load_scenario(_scenario(tmp_path, 'start_utc = "2026-06-01T11:55:00Z"\nend_utc = "2026-06-01T12:16:40+00:00"'
                                           "\nslot_s = 45.0"))
    assert sc.time.slots == math.floor((21 * 60 + 40) / 45.0) and sc.time.start_utc == "2026-06-01T11:55:00Z"


@pytest.mark.parametrize("table, words", [
    ('window = "ais"\nslots = 20', "[time] slots and [time] window: give one of them"),
    ('window = "voyage"', '[time] window = \'voyage\': the only window is "ais"'),
    ('end_utc = "2026-06-01T12:10:00Z"', "[time] end_utc: needs [time] start_utc"),
    ('start_utc = "2026-06-01T12:10:00Z"\nend_utc = "2026-06-01T12:09:00Z"', "holds 0 slot(s)"),
    ('start_utc = "2026-06-01T12:00:00Z"\nend_utc = "noon"', "[time] end_utc = 'noon': not an ISO 8601 time"),
])
def test_a_window_that_cannot_be_resolved_is_refused_naming_the_key(tmp_path, capsys, table, words):
    path = _scenario(tmp_path, table)
    assert main(["plan", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert words in err and "Traceback" not in err and not (tmp_path / "out").exists()


def test_a_start_before_the_recording_is_clipped_to_its_first_report(tmp_path):
    sc = load_scenario(_scenario(tmp_path, 'window = "ais"\nstart_utc = "2026-06-01T09:00:00Z"\nslot_s = 30.0'))
    first = max(math.ceil(_span(m)[0]) for m in (SHIP, *PROTECTED))
    assert sc.start_unix_s == first


def test_a_relief_must_serve_one_of_its_slots():
    from uavplan.errors import ScenarioError
    from uavplan.model.scenario import Scenario

    with pytest.raises(ScenarioError, match=r"\[fleet\] relief_slots = 10: a relief must serve at least one"):
        Scenario().replace(**{"fleet.relief_slots": 10})
