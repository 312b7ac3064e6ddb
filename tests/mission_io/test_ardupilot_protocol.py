"""ArduPilot's vehicle-side mission protocol, reply by reply, against MissionItemProtocol.cpp.

Each case is one branch of ``libraries/GCS_MAVLink/MissionItemProtocol.cpp`` (and the item
routing of ``GCS_Common.cpp``): what ArduPilot answers, and whether the transfer stays open.
"""

from types import SimpleNamespace as Msg

from mission_io.ardupilot_protocol import REREQUEST_S, UPLOAD_TIMEOUT_S, ArduPilotMissionProtocol

GCS = (255, 190)
OTHER = (250, 190)
ACCEPTED, ERROR, NO_SPACE, INVALID_SEQUENCE, DENIED, CANCELLED = 0, 1, 4, 13, 14, 15


def _item(seq, cmd=16, frame=6, z=100.0):
    return Msg(seq=seq, frame=frame, command=cmd, param1=0.0, param2=0.0, param3=0.0, param4=0.0, x=int(35e7) + seq,
               y=int(-75e7), z=z, autocontinue=1, mission_type=0)


def _acks(replies):
    return [r.fields[0] for r in replies if r.kind == "MISSION_ACK"]


def _requests(replies):
    return [r.fields[0] for r in replies if r.kind == "MISSION_REQUEST"]


def test_upload_requests_every_item_with_mission_request_and_accepts_after_the_last():
    p = ArduPilotMissionProtocol()
    assert _requests(p.handle("MISSION_COUNT", GCS, Msg(count=3, mission_type=0), 0.0)) == [0]
    assert _requests(p.handle("MISSION_ITEM_INT", GCS, _item(0), 0.1)) == [1]
    assert _requests(p.handle("MISSION_ITEM_INT", GCS, _item(1), 0.2)) == [2]
    assert _acks(p.handle("MISSION_ITEM_INT", GCS, _item(2, cmd=178, frame=2), 0.3)) == [ACCEPTED]
    assert not p.receiving
    assert p.mission[0][7:10] == (0, 0, 0.0)            # item 0 is the vehicle's own home
    assert p.mission[1][2] == 3 and p.mission[2][2] == 0  # frame 6 stored as 3, a DO item as 0


def test_an_item_not_requested_is_invalid_sequence_and_the_transfer_stays_open():
    p = ArduPilotMissionProtocol()
    p.handle("MISSION_COUNT", GCS, Msg(count=3, mission_type=0), 0.0)
    p.handle("MISSION_ITEM_INT", GCS, _item(0), 0.1)
    assert _acks(p.handle("MISSION_ITEM_INT", GCS, _item(0), 0.2)) == [INVALID_SEQUENCE]  # a resend
    assert _acks(p.handle("MISSION_ITEM_INT", GCS, _item(2), 0.2)) == [INVALID_SEQUENCE]  # out of order
    assert p.receiving
    assert _requests(p.handle("MISSION_ITEM_INT", GCS, _item(1), 0.3)) == [2]


def test_an_item_after_the_transfer_ended_is_an_error():
    p = ArduPilotMissionProtocol()
    assert _acks(p.handle("MISSION_ITEM_INT", GCS, _item(0), 0.0)) == [ERROR]
    p.handle("MISSION_COUNT", GCS, Msg(count=1, mission_type=0), 0.0)
    assert _acks(p.handle("MISSION_ITEM_INT", GCS, _item(0), 0.1)) == [ACCEPTED]
    assert _acks(p.handle("MISSION_ITEM_INT", GCS, _item(0), 0.2)) == [ERROR]  # the resend of a lost final ACK


def test_rerequest_after_one_second_and_cancel_after_eight():
    p = ArduPilotMissionProtocol()
    p.handle("MISSION_COUNT", GCS, Msg(count=5, mission_type=0), 0.0)
    assert p.update(REREQUEST_S * 0.9) == []
    assert _requests(p.update(REREQUEST_S + 0.01)) == [0]
    assert _acks(p.update(UPLOAD_TIMEOUT_S + 0.01)) == [CANCELLED] and not p.receiving
    scaled = ArduPilotMissionProtocol(time_scale=0.1)
    scaled.handle("MISSION_COUNT", GCS, Msg(count=5, mission_type=0), 0.0)
    assert _acks(scaled.update(0.1 * UPLOAD_TIMEOUT_S + 0.01)) == [CANCELLED]


def test_another_ground_station_is_denied_the_same_one_may_restart():
    p = ArduPilotMissionProtocol()
    p.handle("MISSION_COUNT", GCS, Msg(count=4, mission_type=0), 0.0)
    assert _acks(p.handle("MISSION_COUNT", OTHER, Msg(count=4, mission_type=0), 0.1)) == [DENIED]
    assert _acks(p.handle("MISSION_ITEM_INT", OTHER, _item(0), 0.1)) == [DENIED]
    assert _requests(p.handle("MISSION_COUNT", GCS, Msg(count=2, mission_type=0), 0.2)) == [0]  # restart
    assert _acks(p.handle("MISSION_REQUEST_LIST", GCS, Msg(mission_type=0), 0.2)) == [DENIED]  # busy receiving
    assert _acks(p.handle("MISSION_REQUEST_INT", GCS, Msg(seq=0, mission_type=0), 0.2)) == [DENIED]


def test_no_space_read_only_and_empty_mission():
    assert _acks(ArduPilotMissionProtocol(max_items=3).handle("MISSION_COUNT", GCS, Msg(count=4, mission_type=0), 0)) \
        == [NO_SPACE]
    assert _acks(ArduPilotMissionProtocol(read_only=True).handle("MISSION_COUNT", GCS, Msg(count=2, mission_type=0),
                                                                 0)) == [DENIED]
    assert _acks(ArduPilotMissionProtocol().handle("MISSION_COUNT", GCS, Msg(count=0, mission_type=0), 0)) == [ACCEPTED]


def test_uploads_are_not_atomic():
    """truncate() cuts the stored mission at MISSION_COUNT; a failed upload leaves old items behind."""
    p = ArduPilotMissionProtocol()
    p.handle("MISSION_COUNT", GCS, Msg(count=4, mission_type=0), 0.0)
    for seq in range(4):
        p.handle("MISSION_ITEM_INT", GCS, _item(seq, z=100.0), 0.1 * seq)
    p.handle("MISSION_COUNT", GCS, Msg(count=4, mission_type=0), 1.0)
    p.handle("MISSION_ITEM_INT", GCS, _item(0), 1.1)
    p.handle("MISSION_ITEM_INT", GCS, _item(1, z=500.0), 1.2)
    p.update(1.2 + UPLOAD_TIMEOUT_S + 0.1)                  # the ground station went away
    assert [row[9] for row in p.mission[1:]] == [500.0, 100.0, 100.0]  # new item 1, old items 2 and 3


def test_download_answers_request_int_with_item_int_and_request_with_item():
    p = ArduPilotMissionProtocol()
    p.handle("MISSION_COUNT", GCS, Msg(count=2, mission_type=0), 0.0)
    p.handle("MISSION_ITEM_INT", GCS, _item(0), 0.1)
    p.handle("MISSION_ITEM_INT", GCS, _item(1, z=123.456), 0.2)
    (count,) = p.handle("MISSION_REQUEST_LIST", GCS, Msg(mission_type=0), 1.0)
    assert (count.kind, count.fields[0]) == ("MISSION_COUNT", 2)
    (item,) = p.handle("MISSION_REQUEST_INT", GCS, Msg(seq=1, mission_type=0), 1.0)
    assert item.kind == "MISSION_ITEM_INT" and item.fields[9:12] == (int(35e7) + 1, int(-75e7), 123.46)  # cm
    (old,) = p.handle("MISSION_REQUEST", GCS, Msg(seq=1, mission_type=0), 1.0)
    assert old.kind == "MISSION_ITEM" and abs(old.fields[9] - 35.0000001) < 1e-9
    assert _acks(p.handle("MISSION_REQUEST_INT", GCS, Msg(seq=7, mission_type=0), 1.0)) == [INVALID_SEQUENCE]
