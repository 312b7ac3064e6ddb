"""A small campaign planned for the tests that fly one (sim-vehicle and real SITL): examples/fleet_small_uav.toml
with its window starting a few minutes from now (the vehicles' clocks are UTC) and the test's own changes."""

from __future__ import annotations

import json
import time
from datetime import datetime, timezone
from pathlib import Path

from uavplan.app.cli import main

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "fleet_small_uav.toml"


def utc_s(text: str) -> float:
    """An ISO 8601 UTC time as UNIX seconds."""
    return datetime.fromisoformat(text.replace("Z", "+00:00")).timestamp()


def with_fleet(text: str, fleet: dict[str, str]) -> str:
    """A scenario's TOML text with its ``[fleet]`` keys set to ``fleet``'s TOML values (first in the table)."""
    head, _, table = text.partition("[fleet]\n")
    kept = [line for line in table.splitlines() if line.split("=")[0].strip() not in fleet]
    return head + "[fleet]\n" + "".join(f"{k} = {v}\n" for k, v in fleet.items()) + "\n".join(kept) + "\n"


def plan_campaign(tmp_path: Path, *, slots: int, start_in_s: float, fleet: dict[str, str],
                  extra: str = "") -> tuple[Path, dict]:
    """Plan (``--no-check``) the example for ``slots`` slots from ``start_in_s`` seconds from now, its ``[fleet]``
    keys set to ``fleet``'s TOML values and ``extra`` tables after it; the campaign's folder and campaign.json."""
    start = datetime.fromtimestamp(round(time.time() + start_in_s), tz=timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")
    text = EXAMPLE.read_text(encoding="utf-8")
    text = text.replace("slots = 120\n", f'slots = {slots}\nstart_utc = "{start}"\n')
    text = with_fleet(text, fleet)
    text = text.replace('params_file = "arduplane_sitl_plane.parm"',
                        f'params_file = "{EXAMPLE.parent / "arduplane_sitl_plane.parm"}"')
    scenario = tmp_path / "fleet.toml"
    scenario.write_text(text + extra, encoding="utf-8")
    out = tmp_path / "campaign"
    assert main(["campaign", str(scenario), "--out", str(out), "--no-check", "--plots", "none"]) == 0
    return out, json.loads((out / "campaign.json").read_text(encoding="utf-8"))
