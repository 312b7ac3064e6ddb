"""``uavplan scenario``: a complete, commented scenario TOML of a preset."""

from __future__ import annotations

import sys

from uavplan.model.scenario import PRESETS, scenario_to_toml


def run(args) -> int:
    sys.stdout.write(scenario_to_toml(PRESETS[args.preset], title=f"uavplan scenario — preset '{args.preset}'"))
    return 0
