"""Benchmark: a voyage planned from the ship's AIS history alone and from its RTZ route, judged on its true track.

    python benchmarks/route_vs_ais.py

Per voyage of a grid (``tests/route_scene.py``: a ship that turns to port and slows at a waypoint of its route,
some seconds behind its schedule; the true track integrated in a plane, not by uavplan's route code), the plan made
at the service's start from the AIS history (dead reckoning) and the plan made from the RTZ route plus the same
history are each exported and flown in the simulator against the ship's *true* track (``uavplan check
--scenario truth.toml``): the guarantee each plan promised, the lowest rate along the flown path to the true ship,
the interference verdict, PASS/FAIL.
"""

from __future__ import annotations

import contextlib
import io
import json
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if sys.path and Path(sys.path[0]).resolve() == Path(__file__).resolve().parent:
    sys.path.pop(0)
sys.path.append(str(ROOT))

from tests.route_scene import Voyage, write_scene  # noqa: E402
from uavplan.app.cli import main as uavplan  # noqa: E402

GRID = [Voyage(), Voyage(turn_deg=45.0, radius_nm=0.15, late_s=-75.0),
        Voyage(turn_deg=110.0, speed1_m_s=7.5, speed2_m_s=2.0, late_s=300.0),
        Voyage(turn_deg=30.0, radius_nm=0.6, speed2_m_s=5.0, late_s=0.0),
        Voyage(turn_deg=60.0, turn_after_start_s=120.0, late_s=150.0),
        Voyage(turn_deg=90.0, turn_after_start_s=360.0, speed2_m_s=1.5, late_s=30.0)]


def run_quiet(args) -> int:
    """A uavplan command, its output swallowed; its exit code."""
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        return uavplan(args)


def planned(tmp: Path, v: Voyage):
    """The voyage's scene written in ``tmp`` and planned both ways: its paths, then per plan ("ais", "route") the plan's
    folder and its guarantee [bit/s/Hz] — or the exit code of a plan that failed."""
    paths = write_scene(tmp, v, params_file=str(ROOT / "examples" / "arduplane_sitl_plane.parm"))
    plans: dict[str, tuple[Path, float] | int] = {}
    for key in ("ais", "route"):
        plan = tmp / f"plan_{key}"
        rc = run_quiet(["plan", str(paths[key]), "--out", str(plan), "--plots", "none", "--no-check"])
        plans[key] = rc if rc != 0 else (plan, json.loads((plan / "result.json").read_text())["min_rate_bps_hz"])
    return paths, plans


def case(tmp: Path, v: Voyage) -> dict:
    paths, plans = planned(tmp, v)
    out = {}
    for key, got in plans.items():
        if isinstance(got, int):
            out[key] = {"rc": got}
            continue
        plan, guaranteed = got
        rc = run_quiet(["check", str(plan / "mission.plan"), "--scenario", str(paths["truth"]), "--out",
                   str(tmp / f"check_{key}")])
        doc = json.loads((tmp / f"check_{key}" / "check.json").read_text())
        out[key] = {"rc": rc, "guaranteed": guaranteed, "flown": doc["min_rate_flown_bps_hz"],
                    "verdict": doc["verdict"], "imax": doc.get("interference_max_dbm")}
    return out


def main() -> None:
    print(f"{'voyage (turn, radius, v1->v2, late, turn at)':<46s} {'AIS alone: promised / on truth':>31s} "
          f"{'route + AIS: promised / on truth':>33s} {'gain':>7s}")
    for v in GRID:
        with tempfile.TemporaryDirectory() as d:
            r = case(Path(d), v)
        name = (f"{v.turn_deg:g} deg, {v.radius_nm:g} NM, {v.speed1_m_s:g}->{v.speed2_m_s:g} m/s, "
                f"{v.late_s:+g} s, {v.turn_after_start_s:g} s")
        cells = []
        for key in ("ais", "route"):
            c = r[key]
            cells.append(f"exit {c['rc']}" if "flown" not in c else
                         f"{c['guaranteed']:6.3f} / {c['flown']:6.3f} {c['verdict']}")
        both = "flown" in r["route"] and "flown" in r["ais"]
        gain = r["route"]["flown"] - r["ais"]["flown"] if both else float("nan")
        print(f"{name:<46s} {cells[0]:>31s} {cells[1]:>33s} {gain:+7.3f}", flush=True)


if __name__ == "__main__":
    main()
