"""The campaign's AIS relay over real UDP sockets: every line the source hears reaches every sortie in flight, a
sortie that ended no longer gets them; and every sortie's ``fly`` is given the live-ship options."""

from __future__ import annotations

import argparse
import socket
import time
from pathlib import Path

from uavplan.app.campaign_fly import _command
from uavplan.app.campaign_live import AisRelay, ais_for_sorties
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
