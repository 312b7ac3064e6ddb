"""Benchmark: mission upload throughput (items/s) to MAVSDK's MissionRawServer over loopback UDP,
500 items, on a clean link and through the tests' seeded lossy relay — one run, side by side.

    python benchmarks/upload.py [--items 500] [--loss 0.2]
"""

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from mission_io.link import MavLink  # noqa: E402
from mission_io.transfer import TransferSettings, download_mission, upload_mission  # noqa: E402
from tests.mission_io.test_upload import _long_mission  # noqa: E402
from tests.mission_io.vehicles import LossyRelay, MavsdkVehicle  # noqa: E402

parser = argparse.ArgumentParser()
parser.add_argument("--items", type=int, default=500)
parser.add_argument("--loss", type=float, default=0.2)
args = parser.parse_args()

rows = []
for label, drop, settings in (("clean link", 0.0, TransferSettings(timeout_s=1.5, retries=5)),
                              (f"{args.loss:.0%} loss each way, 10% dup, 10% reorder", args.loss,
                               TransferSettings(timeout_s=0.3, retries=10, restarts=10))):
    vehicle = MavsdkVehicle(timeout_s=0.3)
    relay = LossyRelay(vehicle.port, drop=drop, duplicate=0.1 if drop else 0.0, reorder=0.1 if drop else 0.0, seed=3)
    relay.start()
    items = _long_mission(args.items)
    with MavLink(f"udpout:127.0.0.1:{relay.port}") as link:
        target = link.wait_autopilot(timeout_s=10.0)
        t0 = time.perf_counter()
        report = upload_mission(link, target, items, settings=settings)
        up_s = time.perf_counter() - t0
        relay.drop = relay.duplicate = relay.reorder = 0.0
        t0 = time.perf_counter()
        download_mission(link, target, settings=TransferSettings(timeout_s=0.5, retries=5))
        down_s = time.perf_counter() - t0
    relay.stop()
    vehicle.close()
    rows.append((label, up_s, args.items / up_s, report.resends, report.restarts, args.items / down_s))

print(f"{'link':<45s} {'upload [s]':>10s} {'items/s':>9s} {'resends':>8s} {'restarts':>9s} {'read-back items/s':>18s}")
for r in rows:
    print(f"{r[0]:<45s} {r[1]:10.2f} {r[2]:9.1f} {r[3]:8d} {r[4]:9d} {r[5]:18.1f}")
print(f"clean/lossy throughput ratio: {rows[0][2] / rows[1][2]:.1f}x")
