"""Record every user-visible output of the pipeline, and compare two recordings byte for byte.

A refactor that claims "behaviour unchanged" proves it with this script: record on the commit
before the first move, record again after the last, compare.

    python benchmarks/golden_outputs.py record OUT_DIR [--quick]
    python benchmarks/golden_outputs.py compare BEFORE_DIR AFTER_DIR [--ignore-key KEY ...]

What is recorded: ``uavplan plan`` of the default scenario, of every example scenario and with
``--method paper``; ``uavplan check`` of the default and the small-UAV missions; ``uavplan export``
in every format and flavour; ``uavplan scenario`` of every preset; a small ``uavplan sweep`` with
its check; ``uavplan reproduce --quick`` (left out with ``--quick``).  Every command's stdout,
stderr and exit code are kept beside its files.

What is masked before comparing (and nothing else): the package version, wall-clock times
(``solve_time_s``, ``baselines_time_s``, "solve time 0.121 s", a sweep's ``wall_s``, the run record's
``written_at``) and the absolute paths of the two recordings.  PNGs are compared byte for byte like everything else.
"""

from __future__ import annotations

import argparse
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent

SMALL_SWEEP = """\
[sweep]
name = "golden"
methods = ["fast", "paper"]
check = true

[sweep.grid]
"uav.max_tx_power_dbm" = [30.0, 38.0]
"""


def _commands(out: Path, quick: bool, repo: Path) -> list[tuple[str, list[str]]]:
    ex = repo / "examples"
    cmds = [
        ("plan_default", ["plan", "--out", str(out / "plan_default")]),
        ("plan_default_paper", ["plan", "--method", "paper", "--out", str(out / "plan_default_paper")]),
        ("plan_small_uav", ["plan", str(ex / "small_uav.toml"), "--out", str(out / "plan_small_uav")]),
        ("plan_small_uav_paper", ["plan", str(ex / "small_uav.toml"), "--method", "paper",
                                  "--out", str(out / "plan_small_uav_paper")]),
        ("plan_ais_voyage", ["plan", str(ex / "ais_voyage.toml"), "--out", str(out / "plan_ais_voyage")]),
        ("plan_paper_model_preset", ["plan", str(out / "paper_model.toml"), "--out", str(out / "plan_paper_model")]),
        ("check_default", ["check", str(out / "plan_default" / "mission.plan"), "--scenario",
                           str(out / "plan_default" / "result.json"), "--out", str(out / "check_default")]),
        ("check_small_uav", ["check", str(out / "plan_small_uav" / "mission.waypoints"), "--scenario",
                             str(ex / "small_uav.toml"), "--out", str(out / "check_small_uav")]),
        ("check_default_wind", ["check", str(out / "plan_default" / "mission.plan"), "--scenario",
                                str(out / "plan_default" / "result.json"), "--wind", "3,0",
                                "--out", str(out / "check_default_wind")]),
    ]
    exports = out / "exports"
    for src in ("plan_default", "plan_default_paper", "plan_small_uav"):
        result = str(out / src / "result.json")
        for fmt, ext in (("plan", "plan"), ("wpl", "waypoints"), ("geojson", "geojson"), ("kml", "kml"),
                         ("csv", "csv")):
            cmds.append((f"export_{src}_{fmt}", ["export", result, "--format", fmt,
                                                 "-o", str(exports / f"{src}.{ext}")]))
        cmds.append((f"export_{src}_px4_amsl", ["export", result, "--format", "wpl", "--autopilot", "px4",
                                                "--frame", "amsl", "-o", str(exports / f"{src}_px4_amsl.waypoints")]))
    cmds.append(("export_default_paper_reduced", ["export", str(out / "plan_default_paper" / "result.json"),
                                                  "--format", "plan", "--reduce-tolerance-m", "50",
                                                  "--speed-lead", "3", "-o", str(exports / "paper_reduced.plan")]))
    cmds.append(("sweep_small", ["sweep", str(out / "golden_sweep.toml"), "--out", str(out / "sweep"),
                                 "--workers", "2"]))
    if not quick:
        cmds.append(("reproduce_quick", ["reproduce", "--quick", "--workers", "2", "--out", str(out / "repro")]))
    return cmds


def record(out: Path, quick: bool, repo: Path = REPO) -> int:
    if out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True)
    (out / "golden_sweep.toml").write_text(SMALL_SWEEP)
    (out / "exports").mkdir()
    logs = out / "_logs"
    logs.mkdir()
    exe = [sys.executable, "-m", "uavplan"]
    presets = subprocess.run(exe + ["scenario", "--help"], capture_output=True, text=True).stdout
    names = re.search(r"\{([^}]*)\}", presets).group(1).split(",")
    for name in names:
        r = subprocess.run(exe + ["scenario", "--preset", name], capture_output=True, text=True, cwd=out)
        (logs / f"scenario_{name}.txt").write_text(f"exit {r.returncode}\n--- stdout\n{r.stdout}--- stderr\n{r.stderr}")
    (out / "paper_model.toml").write_text(
        subprocess.run(exe + ["scenario", "--preset", "paper-model"], capture_output=True, text=True).stdout)
    for i, (name, args) in enumerate(_commands(out, quick, repo), 1):
        t0 = time.perf_counter()
        r = subprocess.run(exe + args, capture_output=True, text=True, cwd=out)
        (logs / f"{name}.txt").write_text(f"exit {r.returncode}\n--- stdout\n{r.stdout}--- stderr\n{r.stderr}")
        print(f"[{i:2d}] {name:34s} exit {r.returncode}  {time.perf_counter() - t0:6.1f} s", flush=True)
    (out / "_recorded_at").write_text(str(out.resolve()))
    return 0


_TEXT_MASKS = [
    (re.compile(r'("uavplan_version"\s*:\s*)"[^"]*"'), r'\1"*"'),
    (re.compile(r'("(?:solve_time_s|baselines_time_s|elapsed_s|wall_s|time_wall_s|plan_time_s|check_time_s)"\s*:\s*)'
                r'[-0-9.eE+]+'), r'\1*'),
    (re.compile(r'("written_at"\s*:\s*)"[^"]*"'), r'\1"*"'),
    (re.compile(r"(solve time )[0-9.]+( s)"), r"\1*\2"),
    (re.compile(r"(\+ baselines )[0-9.]+( s)"), r"\1*\2"),
    (re.compile(r"(in )[0-9.]+( s)"), r"\1*\2"),
    (re.compile(r"\b[0-9]+(?:\.[0-9]+)? s elapsed"), "* s elapsed"),
    (re.compile(r"uavplan [0-9][0-9.a-z+]*"), "uavplan *"),
]
_TIME_COLUMNS = {"solve_time_s", "baselines_time_s", "elapsed_s", "plan_time_s", "check_time_s", "wall_s"}


def _mask_csv(text: str) -> str:
    lines = text.splitlines(keepends=True)
    if not lines:
        return text
    header = lines[0].rstrip("\r\n").split(",")
    cols = [i for i, h in enumerate(header) if h in _TIME_COLUMNS or h.endswith("_wall_s")]
    if not cols:
        return text
    out = [lines[0]]
    for line in lines[1:]:
        end = line[len(line.rstrip("\r\n")):]
        cells = line.rstrip("\r\n").split(",")
        for i in cols:
            if i < len(cells):
                cells[i] = "*"
        out.append(",".join(cells) + end)
    return "".join(out)


def _normalised(path: Path, root: Path, ignore_keys=()) -> bytes:
    data = path.read_bytes()
    if path.suffix.lower() == ".png":
        return data
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        return data
    recorded = (root / "_recorded_at").read_text().strip() if (root / "_recorded_at").exists() else str(root)
    text = text.replace(recorded, "<OUT>")
    for pattern, repl in _TEXT_MASKS:
        text = pattern.sub(repl, text)
    for key in ignore_keys:     # a change made on purpose, named on the command line
        text = re.sub(r'("' + re.escape(key) + r'"\s*:\s*)[^,\n}]+', r'\1*', text)
    if path.suffix.lower() == ".csv":
        text = _mask_csv(text)
    return text.encode("utf-8")


def compare(before: Path, after: Path, ignore_keys=()) -> int:
    def files(root: Path) -> set[str]:
        return {str(p.relative_to(root)) for p in root.rglob("*") if p.is_file() and p.name != "_recorded_at"}
    a, b = files(before), files(after)
    bad = 0
    for name in sorted(a - b):
        print(f"missing after: {name}")
        bad += 1
    for name in sorted(b - a):
        print(f"new after:     {name}")
        bad += 1
    same = 0
    for name in sorted(a & b):
        if _normalised(before / name, before, ignore_keys) == _normalised(after / name, after, ignore_keys):
            same += 1
            continue
        bad += 1
        print(f"differs:       {name}")
    print(f"{same} identical, {bad} differences ({len(a & b)} files compared)")
    return 1 if bad else 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("record")
    r.add_argument("out", type=Path)
    r.add_argument("--quick", action="store_true", help="leave out reproduce --quick")
    r.add_argument("--repo", type=Path, default=REPO, help="the checkout whose examples/ are planned "
                   "(default: this script's)")
    c = sub.add_parser("compare")
    c.add_argument("before", type=Path)
    c.add_argument("after", type=Path)
    c.add_argument("--ignore-key", action="append", default=[], metavar="KEY",
                   help="mask a JSON key whose change is intended (say why in the commit)")
    args = ap.parse_args(argv)
    if args.cmd == "record":
        return record(args.out.resolve(), args.quick, args.repo.resolve())
    return compare(args.before, args.after, args.ignore_key)


if __name__ == "__main__":
    sys.exit(main())
