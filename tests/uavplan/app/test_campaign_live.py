"""The campaign's AIS relay over real UDP sockets: every line the source hears reaches every sortie in flight, a
sortie that ended no longer gets them; and every sortie's ``fly`` is given the live-ship options."""

from __future__ import annotations

import argparse
import socket
import time
from datetime import datetime, timezone
from pathlib import Path

from uavplan.app.campaign_fly import _command
from uavplan.app.campaign_live import AisRelay, ais_for_sorties, service_gaps
from uavplan.voyage.live import open_ais_source

from ...live_ais import nmea_position


def _listen(url: str) -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", int(url.rsplit(":", 1)[1])))
    s.settimeout(0.05)
    return s


def _drain(sock: socket.socket, want: int, patience_s: float = 30.0) -> list[str]:
    """Lines received until ``want`` arrived (or a liveness bound passed: a relay that stopped is a failure)."""
    got: list[str] = []
    t_end = time.monotonic() + patience_s
    while len(got) < want and time.monotonic() < t_end:
        try:
            got += [ln for ln in sock.recv(65536).decode().splitlines() if ln]
        except socket.timeout:
            pass
    return got


def test_every_line_reaches_every_sortie_in_flight():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    relay = AisRelay(open_ais_source(f"udp://127.0.0.1:{port}"))
    a_url, b_url = relay.subscribe(), relay.subscribe()
    a, b = _listen(a_url), _listen(b_url)
    sender = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        lines = [f"!AIVDM,1,1,,A,LINE{k},0*00" for k in range(20)]
        for ln in lines[:10]:
            sender.sendto((ln + "\r\n").encode(), ("127.0.0.1", port))
        assert _drain(a, 10) == lines[:10] and _drain(b, 10) == lines[:10]
        relay.unsubscribe(a_url)                          # sortie A has landed
        for ln in lines[10:]:
            sender.sendto((ln + "\r\n").encode(), ("127.0.0.1", port))
        assert _drain(b, 10) == lines[10:]
        assert _drain(a, 1, patience_s=0.5) == []
        assert relay.lines == 20
    finally:
        relay.close()
        for s in (a, b, sender):
            s.close()


def test_a_file_is_replayed_by_each_sortie(tmp_path):
    nmea = tmp_path / "ship.nmea"
    nmea.write_text(nmea_position(366000001, 1_780_000_000, 36.0, 120.9, 5.0, 90.0) + "\n")
    relay, spec = ais_for_sorties(str(nmea))
    assert relay is None and spec == str(nmea.resolve())
    assert ais_for_sorties(None) == (None, None)


def test_each_sortie_gets_the_live_ship_options(tmp_path):
    args = argparse.Namespace(arm=True, on_time=True, replan=True, mmsi=366000001, ais="udp://:10110", param=[])
    s = {"dir": "sortie_02", "launch_utc": "2026-06-01T12:00:00Z"}
    cmd = _command(args, s, Path(tmp_path), "udpin:127.0.0.1:14551", tmp_path / "out", last=True,
                   ais="udp://127.0.0.1:40001")
    text = " ".join(cmd)
    assert "--replan" in cmd and "--mmsi 366000001" in text and "--ais udp://127.0.0.1:40001" in text
    assert "udp://:10110" not in text                      # the sortie listens to the relay, not the source


def _sortie(n: int, on: float, serve: float, off: float) -> dict:
    from uavplan.voyage.tracks import datetime_text

    return {"sortie": n, "vehicle": n, "on_station_utc": datetime_text(on, millis=True),
            "serve_from_utc": datetime_text(serve, millis=True), "off_station_utc": datetime_text(off, millis=True)}


T = 1_790_000_000.0
DOC = {"sorties": [_sortie(1, T, T, T + 600), _sortie(2, T + 560, T + 600, T + 1200), _sortie(3, T + 1160, T + 1200,
                                                                                           T + 1800)]}


def _flown(n_timed: int, reached: int, first_arrival_s: float, last_arrival_s: float) -> dict:
    wps = [{"arrival_t_s": first_arrival_s}] + [{"arrival_t_s": last_arrival_s}] * (reached - 1)
    return {"waypoints": wps[:reached], "reached": reached, "timed_waypoints": n_timed}


def test_no_gap_when_every_sortie_serves_its_span():
    flown = {1: _flown(61, 61, 0.5, 600.0), 2: _flown(65, 65, 1.0, 640.0), 3: _flown(65, 65, 0.2, 640.0)}
    assert service_gaps(DOC, flown, {}, {1: 0, 2: 0, 3: 0}) == []


def test_a_sortie_home_early_leaves_a_gap_until_the_next_takes_over():
    flown = {1: _flown(61, 61, 0.5, 600.0), 2: _flown(65, 30, 1.0, 300.0), 3: _flown(65, 65, 0.2, 640.0)}
    left = {2: (T + 860.0, "the vehicle left AUTO for RTL")}          # 260 s into its 600 s service
    gaps = service_gaps(DOC, flown, left, {1: 0, 2: 0, 3: 0})
    assert len(gaps) == 1 and gaps[0]["s"] == 340.0 and "sortie 2 ended early" in gaps[0]["why"]
    assert "RTL" in gaps[0]["why"] and gaps[0]["from_utc"] == "2026-09-21T14:27:40.000Z"


def test_a_sortie_that_never_flew_and_a_late_relief():
    flown = {1: _flown(61, 61, 0.5, 600.0), 3: _flown(65, 65, 70.0, 640.0)}   # 3 arrives 30 s after its takeover
    gaps = service_gaps(DOC, flown, {}, {1: 0, 2: 4, 3: 0})
    assert [g["s"] for g in gaps] == [630.0]                           # 600 s of sortie 2, 30 s of 3's lateness
    assert "sortie 2 served nothing (fly exited 4)" in gaps[0]["why"]


def test_left_service_reads_flys_line():
    from uavplan.app.campaign_live import left_service

    got = left_service("[sortie 01] the vehicle left AUTO (mode 11) at 2026-06-01T12:03:20.500Z: no speed commands")
    assert got is not None and got[1] == "the vehicle left AUTO for RTL"
    assert got[0] == datetime(2026, 6, 1, 12, 3, 20, 500000, tzinfo=timezone.utc).timestamp()
    assert left_service("seq 5 (timed waypoint 2/41): 0.3 s late") is None


def test_spares_come_after_the_fleet_on_their_links_and_system_ids():
    """Spares are the vehicles after the campaign's own: the next URLs of a list, or the ports counting on; on a shared
    link the system ids after the fleet's highest.  A list of the wrong length names both counts."""
    import pytest

    from uavplan.app.campaign_fly import _spares, vehicle_urls
    from uavplan.errors import InputError

    assert vehicle_urls("udpin:127.0.0.1:14550", 2, 1) == [f"udpin:127.0.0.1:{p}" for p in (14550, 14551, 14552)]
    assert vehicle_urls("udpin:127.0.0.1:1,udpin:127.0.0.1:7,udpin:127.0.0.1:3", 2, 1)[2] == "udpin:127.0.0.1:3"
    with pytest.raises(InputError, match=r"2 URLs for a campaign of 3 vehicles \(with 1 spare"):
        vehicle_urls("udpin:127.0.0.1:1,udpin:127.0.0.1:2", 2, 1)
    doc = {"vehicles_used": 2, "sorties": [{"system_id": 4}, {"system_id": 9}, {"system_id": 4}]}
    assert _spares(doc, 2) == [{"vehicle": 3, "system_id": 10, "flew": None}, {"vehicle": 4, "system_id": 11,
                                                                               "flew": None}]


def test_spares_are_refused_for_a_single_mission(tmp_path, capsys):
    from uavplan.app.cli import main

    assert main(["fly", str(tmp_path / "m.plan"), "--connect", "udpin:127.0.0.1:14550", "--spares", "1",
                 "--out", str(tmp_path / "o")]) == 2
    assert "--spares: spare vehicles are a campaign's (fly campaign.json)" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_a_sortie_short_of_its_last_timed_waypoint_fails_the_campaign(tmp_path):
    """fly exited 0 for every sortie, but sortie 3 reached 64 of its 65 timed waypoints (none left its service): the
    campaign's verdict is FAIL, the reason naming it; with every waypoint reached it is PASS."""
    import json

    from uavplan.app.campaign_fly import _report

    doc = {"sorties": [{**s, "dir": f"sortie_{s['sortie']:02d}"} for s in DOC["sorties"]], "handovers": []}
    for short in (True, False):
        stage = tmp_path / ("short" if short else "whole")
        for s in doc["sorties"]:
            (stage / s["dir"]).mkdir(parents=True)
            n = 61 if s["sortie"] == 1 else 65
            got = _flown(n, n - 1 if short and s["sortie"] == 3 else n, 0.5, 640.0 if n == 65 else 600.0)
            got["waypoints"] = [{**w, "error_s": 0.1} for w in got["waypoints"]]
            (stage / s["dir"] / "fly.json").write_text(json.dumps(got), encoding="utf-8")
        report = _report(doc, stage, {1: 0, 2: 0, 3: 0}, {})
        said = [r for r in report["reasons"] if r.startswith("sortie 3: it reached 64 of its 65 timed waypoints")]
        assert (report["verdict"], len(said)) == (("FAIL", 1) if short else ("PASS", 0)), report["reasons"]
