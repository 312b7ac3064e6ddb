"""The wind study: plans made for the forecast wind, flown in it, and flown in a wind 2 m/s off it.

For the default scenario and ``examples/small_uav.toml``, planned for 0/5/10/15 m/s from 8 directions:
the guaranteed minimum rate, the check's verdict in the forecast wind (open loop) with its worst
arrival error and the flown minimum rate; then in a wind off the forecast by ``--error`` m/s
(perpendicular to it, the worst case for the timing of a loop), the check open loop again.  With
``--fly`` a subset (one speed, four directions) is also flown on ``uavplan sim-vehicle`` over real UDP
with ``uavplan fly --on-time`` in the erroneous wind: the worst arrival error from the 4th timed waypoint
on, open loop against on time.

    python benchmarks/wind_study.py [--quick] [--fly] [--workers N] [--error 2]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from uavplan.app.pipeline import run_pipeline  # noqa: E402
from uavplan.errors import InfeasibleError  # noqa: E402
from uavplan.model.scenario import PRESETS, load_scenario  # noqa: E402
from uavplan.model.vehicle import params_for  # noqa: E402
from uavplan.model.weather import wind_from_to_en_m_s  # noqa: E402
from sim.check import CheckOptions, run_check  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SCENES = {"default": None, "small_uav": ROOT / "examples" / "small_uav.toml"}


def _scene(name: str):
    return PRESETS["paper"] if SCENES[name] is None else load_scenario(SCENES[name])


def _worst_arrival_s(doc: dict, from_index: int = 0) -> float | None:
    errs = [w["error_s"] for w in doc["waypoints"] if w["error_s"] is not None][from_index:]
    return max(errs, key=abs) if errs else None


def plan_point(name: str, speed_m_s: float, from_deg: float, error_m_s: float) -> dict:
    sc = _scene(name).replace(**{"weather.wind_speed_m_s": speed_m_s, "weather.wind_from_deg": from_deg,
                                 "weather.wind_uncertainty_m_s": error_m_s})
    row = {"scene": name, "wind_m_s": speed_m_s, "from_deg": from_deg}
    t0 = time.perf_counter()
    try:
        run = run_pipeline(sc, export_options={"speed_policy": "clamp"}, keep_going=True)
    except InfeasibleError as exc:
        row.update(status="infeasible", message=str(exc)[:120], plan_s=time.perf_counter() - t0)
        return row
    except Exception as exc:  # noqa: BLE001 - a study reports a point that breaks, it does not stop
        row.update(status="error", message=f"{type(exc).__name__}: {exc}"[:160], plan_s=time.perf_counter() - t0)
        return row
    row["plan_s"] = time.perf_counter() - t0
    doc = run.outcome.doc
    row.update(status="ok", guaranteed_bps_hz=doc["min_rate_bps_hz"])
    if run.check is None:
        row.update(status="export/check failed", message=(run.failure or "")[:120])
        return row
    c = run.check.doc
    row.update(verdict=c["verdict"], flown_bps_hz=c["min_rate_flown_bps_hz"], worst_s=_worst_arrival_s(c),
               reason=(c["reasons"][0][:90] if c["reasons"] else ""))
    # the true wind off the forecast by error_m_s, perpendicular to it (or from the north in calm air)
    if error_m_s > 0:
        err = wind_from_to_en_m_s(error_m_s, (from_deg + 90.0) % 360.0)
        off = run_check(run.export.mission, run.outcome.scenario, params_for(run.outcome.scenario),
                        schedule=run.export.schedule, options=CheckOptions(wind_error_en_m_s=err))
        row.update(off_verdict=off.doc["verdict"], off_flown_bps_hz=off.doc["min_rate_flown_bps_hz"],
                   off_worst_s=_worst_arrival_s(off.doc))
    return row


def fly_point(name: str, speed_m_s: float, from_deg: float, error_m_s: float, tmp: Path) -> dict:
    """Plan for the forecast; fly it on sim-vehicle (x40, real UDP) in the forecast plus ``error_m_s`` across it,
    open loop and with ``fly --on-time``: worst arrival error from the 4th timed waypoint on."""
    import contextlib
    import io
    import json
    import threading

    from sim.vehicle import SimVehicle
    from tests.conftest import free_udp_port
    from uavplan.app.cli import main as cli
    from uavplan.model.scenario import scenario_to_toml

    sc = _scene(name).replace(**{"weather.wind_speed_m_s": speed_m_s, "weather.wind_from_deg": from_deg,
                                 "weather.wind_uncertainty_m_s": error_m_s})
    work = tmp / f"{name}_{speed_m_s:g}_{from_deg:g}"
    work.mkdir(parents=True)
    (work / "s.toml").write_text(scenario_to_toml(sc))
    with contextlib.redirect_stdout(io.StringIO()):
        assert cli(["plan", str(work / "s.toml"), "--out", str(work / "plan"), "--no-check"]) == 0
    err = wind_from_to_en_m_s(error_m_s, (from_deg + 90.0) % 360.0)
    home = tuple(float(v) for v in sc.frame.local_to_geodetic(*sc.launch_site_m))
    row = {"scene": name, "wind_m_s": speed_m_s, "from_deg": from_deg}
    for on in (False, True):
        port = free_udp_port()
        vehicle = SimVehicle(f"udpout:127.0.0.1:{port}", params_for(sc), home=home, speedup=40.0,
                             air=sc.weather.air().with_wind_error(*err))
        thread = threading.Thread(target=vehicle.run, daemon=True)
        thread.start()
        out = work / ("on_time" if on else "open")
        try:
            with contextlib.redirect_stdout(io.StringIO()):
                cli(["fly", str(work / "plan" / "mission.plan"), "--scenario", str(work / "s.toml"), "--connect",
                     f"udpin:127.0.0.1:{port}", "--arm", "--out", str(out), "--max-time", "300"]
                    + (["--on-time"] if on else []))
        finally:
            vehicle.stop()
            thread.join(5.0)
        doc = json.loads((out / "fly.json").read_text())
        row["on_time" if on else "open"] = (doc["reached"], doc["timed_waypoints"], doc["max_abs_error_from_4th_s"])
    return row


def _fmt(x, spec: str) -> str:
    return "-" if x is None else format(x, spec)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="10 m/s from 4 directions and calm air only")
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--error", type=float, default=2.0, help="the true wind's error against the forecast [m/s]")
    ap.add_argument("--scenes", default="default,small_uav")
    ap.add_argument("--fly", action="store_true", help="also fly the small-UAV example at 10 m/s from four "
                    "directions on sim-vehicle, open loop and with fly --on-time, the true wind --error off")
    args = ap.parse_args(argv)
    speeds = (10.0,) if args.quick else (5.0, 10.0, 15.0)
    directions = (0.0, 90.0, 180.0, 270.0) if args.quick else tuple(45.0 * k for k in range(8))
    points = []
    for name in args.scenes.split(","):
        points.append((name, 0.0, 0.0, args.error))
        points += [(name, s, d, args.error) for s in speeds for d in directions]
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        rows = list(pool.map(plan_point, *zip(*points)))
    print(f"wind study: {len(rows)} plans in {time.perf_counter() - t0:.0f} s; planned for the forecast, flown in it "
          f"(open loop), and with the true wind {args.error:g} m/s off it (perpendicular)")
    head = (f"{'scene':<10s} {'wind':>5s} {'from':>5s} {'guaranteed':>10s} {'verdict':>7s} {'flown':>7s} "
            f"{'worst [s]':>9s} | {'off by':>6s} {'verdict':>7s} {'flown':>7s} {'worst [s]':>9s} {'plan [s]':>8s}")
    print(head)
    passed = total = 0
    for r in rows:
        if r["status"] != "ok":
            print(f"{r['scene']:<10s} {r['wind_m_s']:5.0f} {r['from_deg']:5.0f}  {r['status']}: {r.get('message', '')}")
            continue
        total += 1
        passed += r.get("verdict") == "PASS"
        print(f"{r['scene']:<10s} {r['wind_m_s']:5.0f} {r['from_deg']:5.0f} {r['guaranteed_bps_hz']:10.3f} "
              f"{r.get('verdict', '-'):>7s} {_fmt(r.get('flown_bps_hz'), '7.3f')} {_fmt(r.get('worst_s'), '9.1f')} | "
              f"{args.error:6.1f} {r.get('off_verdict', '-'):>7s} {_fmt(r.get('off_flown_bps_hz'), '7.3f')} "
              f"{_fmt(r.get('off_worst_s'), '9.1f')} {r['plan_s']:8.1f}"
              + (f"  ({r['reason']})" if r.get("reason") else ""))
    print(f"PASS in the forecast wind: {passed} of {total} plans "
          f"({len(rows) - total} scenes could not be served in their wind)")
    print()
    print(f"{'scene':<10s} {'wind':>5s} {'PASS':>7s} {'guaranteed [bit/s/Hz]':>22s} {'worst arrival [s]':>18s} "
          f"{'off by ' + format(args.error, 'g') + ' m/s, open loop [s]':>30s}")
    for name in args.scenes.split(","):
        for speed in (0.0, *speeds):
            group = [r for r in rows if r["scene"] == name and r["wind_m_s"] == speed]
            ok = [r for r in group if r["status"] == "ok"]
            if not ok:
                print(f"{name:<10s} {speed:5.0f} {'0/' + str(len(group)):>7s}   cannot be served in this wind (exit 3)")
                continue
            g = [r["guaranteed_bps_hz"] for r in ok]
            worst = max((abs(r["worst_s"]) for r in ok if r.get("worst_s") is not None), default=float("nan"))
            off = max((abs(r["off_worst_s"]) for r in ok if r.get("off_worst_s") is not None), default=float("nan"))
            n_pass = sum(r.get("verdict") == "PASS" for r in ok)
            print(f"{name:<10s} {speed:5.0f} {f'{n_pass}/{len(group)}':>7s} {f'{min(g):.3f}-{max(g):.3f}':>22s} "
                  f"{worst:18.1f} {off:30.1f}")
    if args.fly:
        import tempfile

        print()
        print(f"flown on sim-vehicle (x40, real UDP), the true wind {args.error:g} m/s across the forecast; worst "
              "arrival error from the 4th timed waypoint on [s] (timed waypoints reached)")
        print(f"{'scene':<10s} {'wind':>5s} {'from':>5s} {'open loop':>16s} {'fly --on-time':>16s}")
        with tempfile.TemporaryDirectory() as tmp:
            for d in (0.0, 90.0, 180.0, 270.0):
                r = fly_point("small_uav", 10.0, d, args.error, Path(tmp))
                fmt = lambda v: f"{v[2]:6.1f} ({v[0]}/{v[1]})"  # noqa: E731
                print(f"{r['scene']:<10s} {r['wind_m_s']:5.0f} {r['from_deg']:5.0f} {fmt(r['open']):>16s} "
                      f"{fmt(r['on_time']):>16s}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
