"""Benchmark: mission uploads through seeded lossy links, to two real-behaviour peers, beside MAVSDK's client.

Per run: a 300-item mission, a seeded relay (drop each way, 5 % duplicates, 5 % reordering), one
upload. Peers: the ArduPilot double (ArduPilot's own MissionItemProtocol, reply by reply, its
1 s / 8 s timers at 0.3) at 20 % loss each way, and MAVSDK's MissionRawServer at 10 %. Clients:
uavplan (`upload_and_verify`: ACK or, if the final ACK is lost, a matching read-back; then the
read-back) and MAVSDK's own `MissionRaw.upload_mission` on the same seeds. Timeouts are scaled
to loopback: MAVSDK's message timeout 0.1 s on both its sides, ours 0.1 s (to MAVSDK) and
0.4 s (to the double, which re-requests at 0.3 s).

    python benchmarks/upload.py [--runs 20] [--items 300]
"""

import argparse
import contextlib
import ctypes
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from mission_io.link import MavLink  # noqa: E402
from mission_io.transfer import TransferSettings  # noqa: E402
from mission_io.vehicle_io import upload_and_verify  # noqa: E402
from tests.mission_io.test_upload import _long_mission  # noqa: E402
from tests.mission_io.vehicles import ArduPilotDouble, LossyRelay, MavsdkVehicle, free_udp_port  # noqa: E402
from uavplan.arduplane.mission import Mission, int_frame_of  # noqa: E402
from uavplan.errors import UploadError  # noqa: E402

OURS_MAVSDK = TransferSettings(timeout_s=0.1, retries=10, restarts=10)
OURS_AP = TransferSettings(timeout_s=0.4, retries=10, restarts=10)
AP_TIME_SCALE = 0.3  # the double's 1 s re-request and 8 s give-up at 0.3 s / 2.4 s


def _mavsdk_client(url: str):
    import mavsdk
    from mavsdk.plugins.mission_raw import MissionRaw

    gcs = mavsdk.Mavsdk(mavsdk.Configuration.create_with_component_type(mavsdk.ComponentType.GROUND_STATION))
    fn = gcs._lib.mavsdk_set_timeout_s
    fn.argtypes = [ctypes.c_void_p, ctypes.c_double]
    fn(gcs._handle, 0.1)
    gcs.add_any_connection(url)
    return gcs, MissionRaw


def _mavsdk_items(items):
    from mavsdk.plugins.mission_raw import MissionItem as RawItem

    out = []
    for seq, it in enumerate(items):
        pos = it.positional
        out.append(RawItem(seq, int_frame_of(it.frame) if pos else it.frame, it.command, 1 if seq == 0 else 0,
                           1, float(it.param1 or 0.0), float(it.param2 or 0.0), float(it.param3 or 0.0),
                           float(it.param4 or 0.0), round((it.latitude_deg or 0.0) * 1e7) if pos else 0,
                           round((it.longitude_deg or 0.0) * 1e7) if pos else 0, float(it.altitude_m or 0.0), 0))
    return out


@contextlib.contextmanager
def mavsdk_peer(seed, loss):
    """MAVSDK's MissionRawServer behind a seeded lossy relay: (our URL, MAVSDK's URL, received())."""
    vehicle = MavsdkVehicle(timeout_s=0.1)
    relay = LossyRelay(vehicle.port, drop=loss, duplicate=0.05, reorder=0.05, seed=seed)
    relay.start()
    try:
        yield (f"udpout:127.0.0.1:{relay.port}", f"udpout://127.0.0.1:{relay.port}",
               lambda: len(vehicle.wait_mission(5.0)[1]))
    finally:
        relay.stop()
        vehicle.close()


@contextlib.contextmanager
def ardupilot_peer(seed, loss):
    """The ArduPilot double (a UDP client, as SITL) behind a seeded lossy relay."""
    gcs_port = free_udp_port()
    relay = LossyRelay(gcs_port, drop=loss, duplicate=0.05, reorder=0.05, seed=seed)
    relay.start()
    vehicle = ArduPilotDouble(relay.port, time_scale=AP_TIME_SCALE)
    vehicle.start()
    try:
        yield f"udpin:127.0.0.1:{gcs_port}", f"udpin://127.0.0.1:{gcs_port}", lambda: len(vehicle.mission)
    finally:
        vehicle.stop()
        relay.stop()


def run_ours(peer, settings, items, seed, loss):
    with peer(seed, loss) as (url, _, _received):
        t0 = time.perf_counter()
        mission = (Mission(items=tuple(items[1:]), home=items[0], flavour="ardupilot") if peer is ardupilot_peer
                   else Mission(items=tuple(items), flavour="px4"))
        try:
            with MavLink(url) as link:
                r = upload_and_verify(mission, link, settings=settings, wait_s=10.0)
            return r["verified"], time.perf_counter() - t0, r["resends"]
        except UploadError as exc:
            print(f"    uavplan: {exc}", file=sys.stderr)
            return False, time.perf_counter() - t0, None


def run_theirs(peer, items, seed, loss):
    with peer(seed, loss) as (_, url, received):
        gcs, mission_raw = _mavsdk_client(url)
        t0 = time.perf_counter()
        try:
            plugin = mission_raw(gcs.first_autopilot(10.0))
            try:
                plugin.upload_mission(_mavsdk_items(items))
                ok = received() == len(items)
            except Exception as exc:  # noqa: BLE001 - MAVSDK raises its own MissionRawError
                print(f"    MAVSDK: {str(exc).split(';')[0]}", file=sys.stderr)
                ok = False
            plugin.destroy()
        finally:
            gcs.destroy()
        return ok, time.perf_counter() - t0, None


parser = argparse.ArgumentParser()
parser.add_argument("--runs", type=int, default=20)
parser.add_argument("--items", type=int, default=300)
args = parser.parse_args()
items = _long_mission(args.items)
cases = [("ArduPilot double, 20 % loss each way", 0.2, ardupilot_peer, OURS_AP),
         ("MAVSDK MissionRawServer, 10 % loss each way", 0.1, mavsdk_peer, OURS_MAVSDK)]
print(f"{args.items}-item uploads, {args.runs} seeded runs per peer")
print(f"{'peer':<45s} {'client':<9s} {'succeeded':>9s} {'median [s]':>10s} {'max [s]':>8s} {'resends (median)':>17s}")
for label, loss, peer, settings in cases:
    clients = (("uavplan", lambda it, sd, ls: run_ours(peer, settings, it, sd, ls)),
               ("MAVSDK", lambda it, sd, ls: run_theirs(peer, it, sd, ls)))
    for name, fn in clients:
        results = []
        for seed in range(1, args.runs + 1):
            results.append(fn(items, seed, loss))
            print(f"  {label} / {name} seed {seed}: {'ok' if results[-1][0] else 'FAILED'} {results[-1][1]:.1f} s",
                  file=sys.stderr, flush=True)
        times = sorted(t for ok, t, _ in results if ok)
        res = sorted(r for ok, _, r in results if ok and r is not None)
        med = times[len(times) // 2] if times else float("nan")
        print(f"{label:<45s} {name:<9s} {sum(ok for ok, _, _ in results):>4d}/{args.runs:<4d} {med:10.1f} "
              f"{(max(times) if times else float('nan')):8.1f} {(res[len(res) // 2] if res else '-'):>17}", flush=True)
