"""The wind study: plans made for the forecast wind, flown in it open loop, and what the wind costs.

Every point is planned for its wind (``uavplan plan`` as a user runs it: the default export, the check in the
forecast air), and reports the guaranteed minimum rate, the check's verdict, the worst timed arrival and
whether the flown minimum is at or above the guaranteed one (-0.05); a scene its wind makes unservable ends with
exit 3, and its message is shown.  Beside it, what the wind costs: the same scene's still-air guarantee, and the
seed paper's idealised model (the double integrator at the slot samples, which knows no wind) — both planned
once per scene.

Grids (``--grid``):

* ``dense`` (docs/results/wind-study.md's table): the default scenario in constant winds every 15 deg at 5, 10, 12,
  14, 15 and 17 m/s; the small-UAV example (ArduPilot SITL's plane) every 30 deg at 3, 5, 7 and 9 m/s; and for both the
  profiles below;
* ``held-out``: 24 constant winds on the default, off the 45 deg directions (12, 14, 17 m/s from 15, 75, ...,
  255, 270, 315 deg), and the profiles;
* ``quick``: 10 m/s from four directions and calm air on both scenes.

Profiles: a westerly sheared from 3.6 m/s at 111 m to 17.5 m/s at 5.6 km, 5 K warmer than ISA (the founders'
GRIB2 forecast) as TOML layers and as a GRIB2 file written with ecCodes and read back through the scenario's
``[weather] grib2`` (needs ``uavplan[grib]``); the same shear veering from 250 to 320 deg; ISA -15 K and +15 K in
a 10 m/s wind; and for the small UAV a low-level shear (2 m/s at sea level to 9 m/s at 500 m, veering 60 deg).

    python benchmarks/wind_study.py [--grid dense|held-out|quick] [--workers N] [--scenes default,small_uav] [--fly]

With ``--fly`` the small-UAV example planned for 10 m/s (2 m/s uncertainty) is also flown on ``uavplan
sim-vehicle`` over real UDP with ``uavplan fly``, open loop and ``--on-time``, in a true wind ``--error`` m/s
across the forecast.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from uavplan.app.pipeline import run_pipeline  # noqa: E402
from uavplan.errors import UavplanError  # noqa: E402
from uavplan.model.scenario import PRESETS, load_scenario, scenario_to_toml  # noqa: E402
from uavplan.model.vehicle import params_for  # noqa: E402
from uavplan.model.weather import wind_from_to_en_m_s  # noqa: E402
from uavplan.optimise.planner import plan_scenario  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SCENES = {"default": None, "small_uav": ROOT / "examples" / "small_uav.toml"}
TOL_RATE = 0.05
ISOBARIC_HPA = (1000, 925, 850, 700, 500)
ISOBARIC_ALT_M = (111.0, 762.0, 1457.0, 3012.0, 5574.0)   # ISA altitudes of those levels


def _scene(name: str):
    return PRESETS["paper"] if SCENES[name] is None else load_scenario(SCENES[name])


def _sheared(veer_to_deg: float | None = None) -> list[dict]:
    """The founders' forecast: a westerly growing from 3.6 m/s at 111 m to 17.5 m/s at 5.6 km (veering from
    250 deg to ``veer_to_deg`` when given)."""
    speeds = np.interp(ISOBARIC_ALT_M, [ISOBARIC_ALT_M[0], ISOBARIC_ALT_M[-1]], [3.6, 17.5])
    dirs = (np.full(len(speeds), 270.0) if veer_to_deg is None else
            np.interp(ISOBARIC_ALT_M, [ISOBARIC_ALT_M[0], ISOBARIC_ALT_M[-1]], [250.0, veer_to_deg]))
    return [{"alt_amsl_m": a, "wind_speed_m_s": float(v), "wind_from_deg": float(d)}
            for a, v, d in zip(ISOBARIC_ALT_M, speeds, dirs)]


def _write_grib2(path: Path, lat_deg: float, lon_deg: float) -> None:
    """The sheared westerly on five isobaric levels, ISA + 5 K, on a 1-degree grid around the service (ecCodes)."""
    from tests.uavplan.model.grib_writer import write_isobaric_grib2

    lats = np.floor(lat_deg) - 2.0 + np.arange(6)
    lons = np.floor(lon_deg) - 2.0 + np.arange(6)
    speeds = np.interp(ISOBARIC_ALT_M, [ISOBARIC_ALT_M[0], ISOBARIC_ALT_M[-1]], [3.6, 17.5])
    grid = np.ones((6, 6))
    write_isobaric_grib2(path, lats, lons,
                         {p: {"u": u * grid, "v": 0.0 * grid, "t": (288.15 - 0.0065 * alt + 5.0) * grid}
                          for p, alt, u in zip(ISOBARIC_HPA, ISOBARIC_ALT_M, speeds)})


def _profiles(name: str) -> list[tuple[str, dict]]:
    base = {"weather.wind_speed_m_s": 0.0}
    out = [("sheared W, ISA+5", {**base, "weather.layers": _sheared(), "weather.isa_deviation_c": 5.0}),
           ("sheared, veering 250-320", {**base, "weather.layers": _sheared(320.0), "weather.isa_deviation_c": 5.0}),
           ("10 m/s W, ISA-15", {"weather.wind_speed_m_s": 10.0, "weather.wind_from_deg": 270.0,
                                 "weather.isa_deviation_c": -15.0}),
           ("10 m/s W, ISA+15", {"weather.wind_speed_m_s": 10.0, "weather.wind_from_deg": 270.0,
                                 "weather.isa_deviation_c": 15.0}),
           ("GRIB2 sheared W, ISA+5", {"grib2": True})]
    if name == "small_uav":
        low = [{"alt_amsl_m": 0.0, "wind_speed_m_s": 2.0, "wind_from_deg": 200.0},
               {"alt_amsl_m": 500.0, "wind_speed_m_s": 9.0, "wind_from_deg": 260.0}]
        out.append(("low shear 2-9 m/s, veering", {**base, "weather.layers": low}))
    return out


def _scenario_for(name: str, changes: dict, tmp: Path):
    sc = _scene(name)
    if not changes.get("grib2"):
        return sc.replace(**changes)
    ship = sc.frame.local_to_geodetic(*np.mean([sc.ship.start_m, sc.ship.end_m], axis=0))
    path = tmp / f"{name}.grib2"
    _write_grib2(path, float(ship[0]), float(ship[1]))
    toml = tmp / f"{name}_grib.toml"       # the vehicle's parameters are in [flight] params already
    toml.write_text(scenario_to_toml(sc.replace(**{"weather.grib2": path.name, "flight.params_file": ""})))
    return load_scenario(toml)


def plan_point(name: str, label: str, changes: dict) -> dict:
    row = {"scene": name, "wind": label}
    t0 = time.perf_counter()
    try:
        with tempfile.TemporaryDirectory() as tmp:
            sc = _scenario_for(name, changes, Path(tmp))
            run = run_pipeline(sc, keep_going=True)
    except UavplanError as exc:
        row.update(status="refused", message=str(exc).split(":", 1)[-1].strip()[:110],
                   exit=exc.exit_code, plan_s=time.perf_counter() - t0)
        return row
    except ValueError as exc:          # the envelope's refusal reaches the planner as InfeasibleError; others
        row.update(status="error", message=f"{type(exc).__name__}: {exc}"[:120], plan_s=time.perf_counter() - t0)
        return row
    doc = run.outcome.doc
    row.update(plan_s=time.perf_counter() - t0, guaranteed=doc["min_rate_bps_hz"], snr_db=doc["min_snr_db"],
               start=doc["start"])
    if run.check is None:
        row.update(status="export/check failed", message=(run.failure or "")[:120])
        return row
    c = run.check.doc
    errs = [abs(w["error_s"]) for w in c["waypoints"] if w["error_s"] is not None]
    row.update(status="ok", verdict=c["verdict"], flown=c["min_rate_flown_bps_hz"],
               worst_s=max(errs) if errs else None, reason=(c["reasons"][0][:90] if c["reasons"] else ""))
    return row


def references(name: str) -> dict:
    """The scene's still-air guarantee and the paper model's (wind-free) rate."""
    sc = _scene(name)
    calm = plan_scenario(sc).doc
    paper = plan_scenario(sc.replace(**{"flight.model": "paper"})).doc
    return {"scene": name, "calm": calm["min_rate_bps_hz"], "calm_db": calm["min_snr_db"],
            "paper": paper["min_rate_bps_hz"], "paper_db": paper["min_snr_db"]}


def points(grid: str, scenes: list[str]) -> list[tuple[str, str, dict]]:
    out = []
    for name in scenes:
        if grid == "quick":
            winds = [(10.0, d) for d in (0.0, 90.0, 180.0, 270.0)]
        elif grid == "held-out":
            winds = ([(s, d) for s in (12.0, 14.0, 17.0) for d in (15.0, 75.0, 105.0, 165.0, 195.0, 255.0, 270.0,
                                                                     315.0)] if name == "default" else [])
        elif name == "default":
            winds = [(s, 15.0 * k) for s in (5.0, 10.0, 12.0, 14.0, 15.0, 17.0) for k in range(24)]
        else:
            winds = [(s, 30.0 * k) for s in (3.0, 5.0, 7.0, 9.0) for k in range(12)]
        out += [(name, f"{s:g} m/s from {d:g}", {"weather.wind_speed_m_s": s, "weather.wind_from_deg": d})
                for s, d in winds]
        if grid != "quick":
            out += [(name, label, ch) for label, ch in _profiles(name)]
    return out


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


def report(rows: list[dict], refs: dict[str, dict]) -> None:
    print(f"{'scene':<10s} {'wind':<28s} {'guaranteed':>10s} {'cost [dB]':>9s} {'verdict':>7s} {'flown':>7s} "
          f"{'worst [s]':>9s}  start / reason")
    for r in rows:
        ref = refs[r["scene"]]
        if r["status"] != "ok":
            print(f"{r['scene']:<10s} {r['wind']:<28s} {r['status']} (exit {r.get('exit', '-')}): "
                  f"{r.get('message', '')}")
            continue
        cost = r["snr_db"] - ref["calm_db"]
        print(f"{r['scene']:<10s} {r['wind']:<28s} {r['guaranteed']:10.3f} {cost:+9.2f} {r['verdict']:>7s} "
              f"{_fmt(r['flown'], '7.3f')} {_fmt(r['worst_s'], '9.2f')}  {r['start'][:28]}"
              + (f" ({r['reason']})" if r.get("reason") else ""))
    print()
    for name, ref in refs.items():
        print(f"{name}: still air {ref['calm']:.3f} bit/s/Hz ({ref['calm_db']:.2f} dB); the paper's idealised model "
              f"(no wind) {ref['paper']:.3f} ({ref['paper_db']:.2f} dB)")
    print()
    print(f"{'scene':<10s} {'wind':<12s} {'plans':>5s} {'PASS':>5s} {'flown>=g':>8s} {'refused':>7s} "
          f"{'worst [s]':>9s} {'guaranteed':>15s} {'cost dB min/median/max':>24s}")
    groups: dict[tuple[str, str], list[dict]] = {}
    for r in rows:
        key = r["wind"].split(" from ")[0] if " from " in r["wind"] else "profiles"
        groups.setdefault((r["scene"], key), []).append(r)
    for (name, key), group in groups.items():
        ok = [r for r in group if r["status"] == "ok"]
        n_pass = sum(r["verdict"] == "PASS" for r in ok)
        n_flown = sum(r["flown"] >= r["guaranteed"] - TOL_RATE for r in ok)
        worst = max((r["worst_s"] for r in ok if r["worst_s"] is not None), default=float("nan"))
        g = [r["guaranteed"] for r in ok]
        cost = [r["snr_db"] - refs[name]["calm_db"] for r in ok]
        g_txt = f"{min(g):.3f}-{max(g):.3f}" if g else "-"
        c_txt = f"{min(cost):+.1f}/{np.median(cost):+.1f}/{max(cost):+.1f}" if cost else "-"
        print(f"{name:<10s} {key:<12s} {len(group):5d} {n_pass:5d} {n_flown:8d} {len(group) - len(ok):7d} "
              f"{worst:9.2f} {g_txt:>15s} {c_txt:>24s}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--grid", choices=("dense", "held-out", "quick"), default="dense")
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--scenes", default="default,small_uav")
    ap.add_argument("--fly", action="store_true", help="also fly the small-UAV example at 10 m/s from four "
                    "directions on sim-vehicle, open loop and with fly --on-time, the true wind --error off")
    ap.add_argument("--error", type=float, default=2.0, help="--fly: the true wind's error against the forecast")
    args = ap.parse_args(argv)
    scenes = args.scenes.split(",")
    todo = points(args.grid, scenes)
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        refs = {r["scene"]: r for r in pool.map(references, scenes)}
        rows = []
        for k, row in enumerate(pool.map(plan_point, *zip(*todo)), start=1):
            rows.append(row)
            print(f"[{k}/{len(todo)}] {row['scene']} {row['wind']}: {row.get('verdict', row['status'])}",
                  file=sys.stderr, flush=True)
    print(f"wind study ({args.grid}): {len(rows)} plans in {time.perf_counter() - t0:.0f} s, each planned for its "
          "wind and flown in it open loop by the check")
    report(rows, refs)
    if args.fly:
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
