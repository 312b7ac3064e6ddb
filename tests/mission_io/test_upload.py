"""Upload over real UDP sockets on loopback, to MAVSDK's MissionRawServer and to an ArduPilot
double, directly and through a seeded lossy relay."""

import json
import subprocess
import sys
import time

import pytest

from mission_io.build import build_mission
from mission_io.link import MavLink, load_signing_key, normalise_url
from mission_io.transfer import TransferSettings, compare_missions, download_mission, upload_mission
from mission_io.vehicle_io import upload_and_verify
from uavplan.arduplane.mission import MissionItem
from uavplan.errors import InputError, UploadError

from .vehicles import (
    ArduPilotDouble,
    LossyRelay,
    MavsdkVehicle,
    SerialBridge,
    first_accepted_ack_dropper,
    free_udp_port,
)

FAST = TransferSettings(timeout_s=0.3, retries=5)
# Loopback RTT is ~0.1 ms, so timeouts are scaled down from the 1.5 s default (MAVSDK's own to 0.1 s:
# every lost message costs about one timeout — 80 items through 20 % loss each way took 19 s at 0.3 s,
# 5 s at 0.1 s; 0.05 s passes too, so 0.1 s keeps a margin for a loaded machine).  MAVSDK's server
# abandons a transfer after a few unanswered re-requests — at 20 % loss each way that happens about
# once per 300 items — and the client then starts again (restarts).
LOSSY = TransferSettings(timeout_s=0.1, retries=10, restarts=10)  # MAVSDK re-requests at >= 0.1 s
LOSSY_AP = TransferSettings(timeout_s=0.05, retries=10, restarts=5)  # the double re-requests at 0.05 s


@pytest.fixture
def mavsdk_vehicle():
    v = MavsdkVehicle(timeout_s=0.1)
    yield v
    v.close()


def _long_mission(n_items: int) -> list[MissionItem]:
    items = [MissionItem(command=16, frame=0, latitude_deg=35.25, longitude_deg=-75.52, altitude_m=0.0)]
    for k in range(1, n_items):
        if k % 2:
            items.append(MissionItem(command=178, frame=2, param1=0.0, param2=20.0 + k % 17, param3=-1.0))
        else:
            items.append(MissionItem(command=16, frame=3, latitude_deg=35.25 + 1e-4 * k,
                                     longitude_deg=-75.52 - 7e-5 * k, altitude_m=2600.0 + k * 0.37))
    return items


def _mavsdk_items_equal(received, sent):
    assert len(received) == len(sent)
    for seq, (got, it) in enumerate(zip(received, sent)):
        assert (got.seq, got.command) == (seq, it.command)
        if it.positional:
            assert got.x == round(it.latitude_deg * 1e7) and got.y == round(it.longitude_deg * 1e7)
            assert abs(got.z - it.altitude_m) < 1e-3
        assert got.param2 == pytest.approx(it.param2 or 0.0)


def test_upload_to_mavsdk_server_udpout(default_result, mavsdk_vehicle):
    _, _, plan = default_result
    mission = build_mission(plan, flavour="px4").mission
    with MavLink(f"udpout:127.0.0.1:{mavsdk_vehicle.port}") as link:
        report = upload_and_verify(mission, link, settings=FAST, wait_s=10.0)
    assert report["acknowledged"] and report["verified"]
    result, received = mavsdk_vehicle.wait_mission()
    # The mission the server holds equals the exported one (MAVSDK reports its generic autopilot as PX4-like).
    _mavsdk_items_equal(received, mission.wire_items())


@pytest.mark.slow
def test_upload_80_items_through_20_percent_loss_each_way(mavsdk_vehicle):
    relay = LossyRelay(mavsdk_vehicle.port, drop=0.2, duplicate=0.1, reorder=0.1, seed=7)
    relay.start()
    try:
        items = _long_mission(80)
        with MavLink(f"udpout:127.0.0.1:{relay.port}") as link:
            target = link.wait_autopilot(timeout_s=10.0)
            report = upload_mission(link, target, items, settings=LOSSY)
            # What the vehicle holds is exactly what we sent.
            _mavsdk_items_equal(mavsdk_vehicle.wait_mission()[1], items)
            # Read-back on a clean link (MAVSDK 4.1's server-side download gives up under heavy loss;
            # lossy read-back is exercised against the ArduPilot double below).
            counts = dict(relay.counts)
            relay.drop = relay.duplicate = relay.reorder = 0.0
            back = download_mission(link, target, settings=FAST)
        assert compare_missions(items, back, skip_first=False) == []
        relay.counts = counts
        assert relay.counts["dropped"] > 30 and relay.counts["duplicated"] > 10 and relay.counts["reordered"] > 10
        assert report.resends > 0
    finally:
        relay.stop()


@pytest.mark.slow
def test_total_loss_fails_within_the_configured_timeout(mavsdk_vehicle):
    relay = LossyRelay(mavsdk_vehicle.port, seed=1)
    relay.start()
    try:
        with MavLink(f"udpout:127.0.0.1:{relay.port}") as link:
            target = link.wait_autopilot(timeout_s=10.0)
            relay.set_loss(1.0)
            settings = TransferSettings(timeout_s=0.25, retries=3)
            t0 = time.monotonic()
            with pytest.raises(UploadError,
                               match=r"no answer from the vehicle before the first item request \(3 resends"):
                upload_mission(link, target, _long_mission(20), settings=settings)
            elapsed = time.monotonic() - t0
        assert 0.25 * 4 - 0.05 <= elapsed <= 0.25 * 4 + 0.5
    finally:
        relay.stop()


@pytest.fixture
def ardupilot():
    port = free_udp_port()
    started = []

    def make(**kw):
        v = ArduPilotDouble(port, **kw)
        v.start()
        started.append(v)
        return v

    yield port, make
    for v in started:
        v.stop()


def test_ardupilot_udpin_mission_request_and_renumbered_frames(default_result, ardupilot):
    port, make = ardupilot
    _, _, plan = default_result
    mission = build_mission(plan, flavour="px4").mission  # adapted to the vehicle's flavour on upload
    with MavLink(f"udpin:127.0.0.1:{port}") as link:
        vehicle = make(gcs_heartbeat_first=True)
        report = upload_and_verify(mission, link, settings=FAST, wait_s=10.0)
    assert report["target"]["flavour"] == "ardupilot" and report["target"]["system"] == 1  # GCS 250 ignored
    assert report["request_messages"] == ["MISSION_REQUEST"]
    assert report["verified"] and report["compared_from_seq"] == 1
    assert report["items"] == len(mission.items) + 1  # home inserted at seq 0
    assert vehicle.mission[0][7:10] == (0, 0, 0.0)  # its own home, all zeros before a fix
    assert {row[2] for row in vehicle.mission[1:] if row[1] == 16} == {3}  # sent as 6, stored as 3
    assert {row[2] for row in vehicle.mission[1:] if row[1] == 178} == {0}  # DO item: frame 2 read back as 0


@pytest.mark.slow
def test_ardupilot_through_loss(ardupilot):
    port, make = ardupilot
    relay = LossyRelay(port, drop=0.2, duplicate=0.1, reorder=0.1, seed=11)
    relay.start()
    try:
        items = _long_mission(60)
        with MavLink(f"udpin:127.0.0.1:{port}") as link:
            make_port = relay.port
            vehicle = ArduPilotDouble(make_port)
            vehicle.start()
            try:
                target = link.wait_autopilot(timeout_s=10.0)
                upload_mission(link, target, items, settings=LOSSY_AP)
                back = download_mission(link, target, settings=LOSSY_AP)
            finally:
                vehicle.stop()
        assert compare_missions(items, back, skip_first=True) == []
    finally:
        relay.stop()


@pytest.mark.parametrize("kw, needle", [({"capacity": 50}, "MAV_MISSION_NO_SPACE"),
                                        ({"deny": True}, "MAV_MISSION_DENIED")])
def test_vehicle_refusal_names_the_reason(ardupilot, kw, needle):
    port, make = ardupilot
    with MavLink(f"udpin:127.0.0.1:{port}") as link:
        make(**kw)
        target = link.wait_autopilot(timeout_s=10.0)
        with pytest.raises(UploadError, match=needle) as exc:
            upload_mission(link, target, _long_mission(80), settings=FAST)
    assert "not atomic" in str(exc.value)


def test_readback_mismatch_is_reported(ardupilot):
    port, make = ardupilot
    items = _long_mission(10)
    with MavLink(f"udpin:127.0.0.1:{port}") as link:
        vehicle = make()
        target = link.wait_autopilot(timeout_s=10.0)
        upload_mission(link, target, items, settings=FAST)
        row = list(vehicle.mission[4])
        row[9] += 5.0  # the vehicle changed an altitude
        vehicle.mission[4] = tuple(row)
        diffs = compare_missions(items, download_mission(link, target, settings=FAST), skip_first=True)
    assert len(diffs) == 1 and diffs[0].startswith(f"item 4: altitude {items[4].altitude_m!r} read back as 2606.4")


def test_signing(tmp_path, ardupilot):
    port, make = ardupilot
    key_file = tmp_path / "key.txt"
    key_file.write_text("correct horse battery staple\n")
    key = load_signing_key(key_file)
    assert len(key) == 32
    with MavLink(f"udpin:127.0.0.1:{port}", signing_key=key, sign=True) as link:
        make(signing_key=key)
        target = link.wait_autopilot(timeout_s=10.0)
        upload_mission(link, target, _long_mission(12), settings=FAST)
    # Unsigned: the vehicle drops everything we send.
    port2 = free_udp_port()
    with MavLink(f"udpin:127.0.0.1:{port2}") as link:
        v = ArduPilotDouble(port2, signing_key=key)
        v.start()
        try:
            target = link.wait_autopilot(timeout_s=10.0)
            with pytest.raises(UploadError, match="no answer"):
                upload_mission(link, target, _long_mission(12), settings=TransferSettings(timeout_s=0.2, retries=2))
        finally:
            v.stop()


def test_bad_urls_and_keys(tmp_path):
    assert normalise_url("udpin://127.0.0.1:14550") == "udpin:127.0.0.1:14550"
    with pytest.raises(InputError, match="--connect"):
        normalise_url("http://example.com")
    empty = tmp_path / "k"
    empty.write_text("")
    with pytest.raises(InputError, match="empty"):
        load_signing_key(empty)


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "uavplan", *map(str, args)], capture_output=True, text=True,
                          timeout=120)


@pytest.mark.slow
def test_cli_upload_json_and_exit_codes(default_result, tmp_path, mavsdk_vehicle):
    path, doc, plan = default_result
    mission_file = tmp_path / "m.plan"
    proc = _cli("export", path, "--format", "plan", "-o", mission_file)
    assert proc.returncode == 0, proc.stderr
    proc = _cli("upload", mission_file, "--connect", f"udpout:127.0.0.1:{mavsdk_vehicle.port}", "--json",
                "--timeout", "0.5")
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert out["status"] == "ok" and out["verified"] is True and out["items"] > 20
    # Download it back into a file that reads as the same mission.
    back = tmp_path / "back.waypoints"
    proc = _cli("download", "--connect", f"udpout:127.0.0.1:{mavsdk_vehicle.port}", "-o", back, "--json")
    assert proc.returncode == 0, proc.stderr
    assert back.read_text().startswith("QGC WPL 110")
    # Nobody listening: exit 4 within the configured timeout, with a clear message.
    t0 = time.monotonic()
    proc = _cli("upload", mission_file, "--connect", f"udpout:127.0.0.1:{free_udp_port()}", "--timeout", "0.2",
                "--retries", "2")
    assert proc.returncode == 4
    assert "no autopilot heartbeat" in proc.stderr and "Traceback" not in proc.stderr
    assert time.monotonic() - t0 < 10
    proc = _cli("upload", tmp_path / "missing.plan", "--connect", "udpout:127.0.0.1:9")
    assert proc.returncode == 2 and "not found" in proc.stderr
    proc = _cli("upload", mission_file, "--connect", "udpout:127.0.0.1:9", "--sign")
    assert proc.returncode == 2 and "--signing-key-file" in proc.stderr
    # A signed attempt that fails never shows the key, in any form.
    key_file = tmp_path / "key"
    key_file.write_text("a very secret passphrase")
    key = load_signing_key(key_file)
    proc = _cli("upload", mission_file, "--connect", f"udpout:127.0.0.1:{free_udp_port()}", "--timeout", "0.2",
                "--retries", "1", "--signing-key-file", key_file, "--sign", "--json")
    assert proc.returncode == 4
    for text in (proc.stdout, proc.stderr):
        assert "secret" not in text and key.hex() not in text and repr(key) not in text


@pytest.mark.slow
def test_serial_link_uploads_through_a_pseudo_terminal(default_result, tmp_path):
    """A serial device (a pty whose other end is the ArduPilot double's UDP link) via the CLI, with
    pyserial underneath pymavlink; --json keeps stdout to one JSON object."""
    path, doc, plan = default_result
    mission_file = tmp_path / "m.waypoints"
    assert _cli("export", path, "--format", "wpl", "-o", mission_file).returncode == 0
    bridge = SerialBridge(free_udp_port())
    bridge.start()
    vehicle = ArduPilotDouble(bridge.sock.getsockname()[1])
    vehicle.start()
    try:
        proc = _cli("upload", mission_file, "--connect", f"{bridge.device},57600", "--json", "--timeout", "0.5")
        assert proc.returncode == 0, proc.stderr
        out = json.loads(proc.stdout)
        assert out["status"] == "ok" and out["verified"] is True
        assert len(vehicle.mission) == out["items"]
    finally:
        vehicle.stop()
        bridge.stop()


@pytest.mark.parametrize("url, needle", [
    ("udpin:127.0.0.1:99999", "port '99999' must be an integer in 1-65535"),
    ("udpout:nonexistent.invalid:14550", "host 'nonexistent.invalid' cannot be resolved"),
    ("tcp:127.0.0.1", "expected tcp:HOST:PORT"),
    ("/dev/ttyUSB-not-there", "serial device /dev/ttyUSB-not-there does not exist"),
    ("/dev/null,12", "baud rate '12'"),
    ("http://example.com", "unknown link type"),
    ("udpin:[::1]:14550", "IPv6"),
])
def test_bad_link_urls_are_refused_before_anything_opens(tmp_path, url, needle):
    mission_file = tmp_path / "m.waypoints"
    mission_file.write_text("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t35.0\t-75.0\t0\t1\n"
                            "1\t0\t3\t16\t0\t0\t0\t0\t35.1\t-75.1\t100\t1\n")
    t0 = time.monotonic()
    proc = _cli("upload", mission_file, "--connect", url, "--json")
    assert proc.returncode == 2, proc.stderr
    assert needle in proc.stderr and "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1
    assert json.loads(proc.stdout)["exit_code"] == 2  # --json: stdout is one JSON object, even on error
    assert time.monotonic() - t0 < 10


@pytest.mark.slow
def test_tcp_refused_is_one_line_and_json_stays_clean(tmp_path):
    mission_file = tmp_path / "m.waypoints"
    mission_file.write_text("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t35.0\t-75.0\t0\t1\n")
    import socket

    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    proc = _cli("upload", mission_file, "--connect", f"tcp:127.0.0.1:{port}", "--json")
    assert proc.returncode == 4
    assert json.loads(proc.stdout)["status"] == "error"  # pymavlink's "sleeping" lines went to stderr
    assert "Connection refused" in proc.stderr and "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1


def test_download_with_no_answer_names_the_request(ardupilot):
    port, make = ardupilot
    relay = LossyRelay(port, seed=3)
    relay.start()
    try:
        with MavLink(f"udpin:127.0.0.1:{port}") as link:
            vehicle = ArduPilotDouble(relay.port)
            vehicle.start()
            try:
                target = link.wait_autopilot(timeout_s=10.0)
                relay.set_loss(1.0)
                with pytest.raises(UploadError, match="did not answer MISSION_REQUEST_LIST"):
                    download_mission(link, target, settings=TransferSettings(timeout_s=0.2, retries=2))
            finally:
                vehicle.stop()
    finally:
        relay.stop()


def test_target_system_selection(ardupilot):
    port, make = ardupilot
    with MavLink(f"udpin:127.0.0.1:{port}") as link:
        vehicle = ArduPilotDouble(port, system_id=7, gcs_heartbeat_first=True)
        vehicle.start()
        try:
            assert link.wait_autopilot(timeout_s=5.0, target_system=7).system == 7
            with pytest.raises(UploadError, match=r"no autopilot heartbeat with system id 3 .*heard .*7/1"):
                link.wait_autopilot(timeout_s=1.5, target_system=3)
        finally:
            vehicle.stop()


def _uploaded_to_the_double(link, make, items):
    """Start the ArduPilot double, upload ``items`` to it on a clean link; its Target."""
    make()
    target = link.wait_autopilot(timeout_s=10.0)
    upload_mission(link, target, items, settings=FAST)
    return target


def test_a_late_duplicate_item_s_error_ack_does_not_fail_the_read_back(ardupilot):
    """A duplicate of an uploaded item that reaches ArduPilot after the upload ended is answered with
    MAV_MISSION_ERROR (no transfer open) — in the middle of the read-back that follows.  It is about
    the upload, not the download: the read-back goes on and matches (a loaded machine found this)."""
    port, make = ardupilot
    items = _long_mission(15)
    with MavLink(f"udpin:127.0.0.1:{port}") as link:
        target = _uploaded_to_the_double(link, make, items)
        late = items[5]
        sent, acks = [], []
        post = link.conn.post_message

        def seen(msg):                       # every message the download reads, as it reads it
            if msg.get_type() == "MISSION_ACK":
                acks.append(msg.type)
            post(msg)

        link.conn.post_message = seen

        def duplicate_once(_n):
            if not sent:                     # after the first item read back: the upload's stray item lands
                sent.append(1)
                link.send(link.mav.mission_item_int_encode(
                    target.system, target.component, 5, late.frame, late.command, 0, 1, late.param1, late.param2,
                    late.param3, late.param4, 0, 0, float(late.altitude_m or 0.0), 0))

        back = download_mission(link, target, settings=FAST, progress=duplicate_once)
    assert sent and acks == [1], acks                  # MAV_MISSION_ERROR, read in the middle of the download
    assert compare_missions(items, back, skip_first=True) == []


def test_download_from_ardupilot_into_a_plan_file(ardupilot, tmp_path):
    from mission_io.qgc_plan import read_qgc_plan, write_qgc_plan
    from mission_io.vehicle_io import download_to_mission

    port, make = ardupilot
    items = _long_mission(15)
    with MavLink(f"udpin:127.0.0.1:{port}") as link:
        _uploaded_to_the_double(link, make, items)
        mission, info = download_to_mission(link, settings=FAST, wait_s=5.0)
    assert info["target"]["flavour"] == "ardupilot" and mission.flavour == "ardupilot"
    assert len(mission.items) == 14  # item 0 is the vehicle's home
    path = tmp_path / "onboard.plan"
    write_qgc_plan(mission, path)
    back = read_qgc_plan(path)
    assert compare_missions(items, [back.home] + list(back.items), skip_first=True) == []


def _upload_through_relay_to_ardupilot(items, *, seed, drop=0.2, drop_if=None, settings=None):
    """upload_and_verify to the ArduPilot double (the UDP client) through a seeded lossy relay."""
    from uavplan.arduplane.mission import Mission

    gcs_port = free_udp_port()
    relay = LossyRelay(gcs_port, drop=drop, duplicate=0.05, reorder=0.05, seed=seed, drop_if=drop_if)
    relay.start()
    vehicle = ArduPilotDouble(relay.port)
    mission = Mission(items=tuple(items[1:]), home=items[0], flavour="ardupilot")
    try:
        with MavLink(f"udpin:127.0.0.1:{gcs_port}") as link:
            vehicle.start()
            report = upload_and_verify(mission, link, settings=settings or LOSSY_AP, wait_s=10.0)
        return report, vehicle, relay
    finally:
        vehicle.stop()
        relay.stop()


@pytest.mark.slow
@pytest.mark.parametrize("seed", [1, 2, 3])
def test_ardupilot_semantics_survive_20_percent_loss_each_way(seed):
    """ArduPilot answers a resent or duplicated item with INVALID_SEQUENCE and keeps the transfer open,
    and an item after it gave up with MAV_MISSION_ERROR: neither is a verdict."""
    items = _long_mission(65)
    report, vehicle, relay = _upload_through_relay_to_ardupilot(items, seed=seed)
    assert report["verified"]
    assert relay.counts["dropped"] > 10
    assert [row[1] for row in vehicle.mission] == [it.command for it in items]


def test_a_lost_final_ack_is_confirmed_by_read_back():
    drop_if = first_accepted_ack_dropper("up")  # the double initiated the relay: it sends "up"
    report, vehicle, relay = _upload_through_relay_to_ardupilot(_long_mission(12), seed=1, drop=0.0,
                                                                drop_if=drop_if)
    assert drop_if.state["dropped"]
    assert report["final_ack_lost"] and report["verified"] and not report["acknowledged"]
    # the resent last item met a closed transfer: ArduPilot said MAV_MISSION_ERROR, which was not taken as a failure
    assert 1 in vehicle.acks_sent


@pytest.mark.slow
def test_a_lost_final_ack_from_mavsdk_is_confirmed_by_read_back(mavsdk_vehicle):
    relay = LossyRelay(mavsdk_vehicle.port, seed=1, drop_if=first_accepted_ack_dropper("down"))
    relay.start()
    try:
        from uavplan.arduplane.mission import Mission

        items = _long_mission(10)
        with MavLink(f"udpout:127.0.0.1:{relay.port}") as link:
            report = upload_and_verify(Mission(items=tuple(items), flavour="px4"), link, settings=LOSSY, wait_s=10.0)
        assert report["final_ack_lost"] and report["verified"]
    finally:
        relay.stop()


@pytest.mark.slow
@pytest.mark.parametrize("seed", [1, 2])
def test_mavsdk_server_survives_10_percent_loss_each_way(mavsdk_vehicle, seed):
    from uavplan.arduplane.mission import Mission

    relay = LossyRelay(mavsdk_vehicle.port, drop=0.1, duplicate=0.05, reorder=0.05, seed=seed)
    relay.start()
    try:
        items = _long_mission(83)
        with MavLink(f"udpout:127.0.0.1:{relay.port}") as link:
            report = upload_and_verify(Mission(items=tuple(items), flavour="px4"), link, settings=LOSSY, wait_s=10.0)
        assert report["verified"]
        _mavsdk_items_equal(mavsdk_vehicle.wait_mission()[1], items)
    finally:
        relay.stop()
