"""``uavplan weather fetch``: the newest ECMWF open-data forecast for a scenario, as the GRIB2 file ``[weather] grib2``
reads (:mod:`uavplan.app.weather_fetch`)."""

from __future__ import annotations

import os
from pathlib import Path

from uavplan.app.weather_fetch import fetch_forecast
from uavplan.model.scenario import load_scenario


def run(args) -> int:
    scenario = load_scenario(args.scenario, read_grib2=False)
    out = args.out or args.scenario.with_suffix(".grib2")
    record = fetch_forecast(scenario, Path(out), source=args.source, mirror=args.mirror, force=args.force)
    rel = os.path.relpath(Path(out).resolve(), args.scenario.resolve().parent)
    print(f"  run {record['run_utc']}, steps {record['steps_h'][0]}..{record['steps_h'][-1]} h; to plan with it, "
          f"put in {args.scenario.name}:")
    print(f'[weather]\ngrib2 = "{rel}"')
    return 0
