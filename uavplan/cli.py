"""Command line: argument parsing, calling the library, formatting, and error -> exit code.

Exit codes: 0 ok; 2 bad input (the message names the key/line); 3 infeasible plan or failed
check; 4 vehicle/link error.  Tracebacks only with ``--debug``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any, Sequence

from . import __version__
from .errors import UavplanError
from .scenario import PRESETS, Scenario, load_scenario, scenario_to_toml

__all__ = ["main", "build_parser", "format_summary"]


def _versions() -> str:
    import importlib.metadata as md

    parts = [f"uavplan {__version__}"]
    for dist in ("numpy", "scipy", "cvxpy", "clarabel", "pyproj", "pymavlink", "matplotlib"):
        try:
            parts.append(f"{dist} {md.version(dist)}")
        except md.PackageNotFoundError:
            parts.append(f"{dist} (not installed)")
    return ", ".join(parts)


class _VersionAction(argparse.Action):
    def __init__(self, option_strings, dest, **kwargs):
        super().__init__(option_strings, dest, nargs=0, help="print versions of uavplan and its dependencies")

    def __call__(self, parser, namespace, values, option_string=None):
        print(_versions())
        parser.exit()


class _Parser(argparse.ArgumentParser):
    """argparse with exit code 2 and a one-line message (argparse's default is the same code)."""

    def error(self, message: str):  # noqa: D401
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="uavplan", description="Communication-aware trajectory and power planning "
                     "for fixed-wing UAVs relaying broadband to ships.")
    parser.add_argument("--version", action=_VersionAction)
    parser.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    p = sub.add_parser("plan", help="optimise trajectory and power for a scenario")
    p.add_argument("scenario", nargs="?", type=Path, help="scenario TOML (default: the embedded paper preset)")
    p.add_argument("--out", type=Path, default=Path("uavplan-out"), help="output directory (default: %(default)s)")
    p.add_argument("--method", choices=("fast", "paper"), help="override [solver] method")
    p.add_argument("--force", action="store_true", help="write into a non-empty output directory")

    p = sub.add_parser("scenario", help="print a complete, commented scenario TOML")
    p.add_argument("--preset", choices=sorted(PRESETS), default="paper")
    return parser


def _fmt_row(label: str, snr_db: float, rate: float) -> str:
    return f"  {label:<28s} {snr_db:>12.3f} {rate:>20.4f}"


def format_summary(doc: dict[str, Any]) -> str:
    """The short table printed by ``uavplan plan``."""
    sc = doc["scenario"]
    lines = [f"uavplan plan — method {doc['method']}, T = {len(doc['slots'])} slots x {doc['slot_s']:g} s, "
             f"K = {sc['channel']['rician_k']:g}, P_max = {sc['uav']['max_tx_power_dbm']:g} dBm, "
             f"I0 = {sc['channel']['interference_limit_dbm']:g} dBm, E0 = {sc['uav']['energy_budget_j']:g} J",
             f"  {'':<28s} {'min SNR [dB]':>12s} {'min rate [bit/s/Hz]':>20s}",
             _fmt_row(f"optimised ({doc['method']})", doc["min_snr_db"], doc["min_rate_bps_hz"])]
    labels = {"flyover": "fly-over", "power_only": "power only", "trajectory_only": "trajectory only"}
    for name, b in doc["baselines"].items():
        lines.append(_fmt_row(labels.get(name, name), b["min_snr_db"], b["min_rate_bps_hz"]))
    bind: dict[str, int] = {}
    for s in doc["slots"]:
        bind[s["binding"]] = bind.get(s["binding"], 0) + 1
    cons = doc["constraints"]
    worst = max(v for k, v in cons.items() if k not in ("tolerance", "satisfied"))
    lines += [
        f"  iterations {doc['iterations']} (best start: {doc['start']}; {len(doc['starts'])} start(s)), "
        f"solver calls {doc['solver_calls']}, solve time {doc['solve_time_s']:.3f} s "
        f"(+ baselines {doc['baselines_time_s']:.3f} s)",
        f"  throughput at the min rate: {doc['min_throughput_mbit_s']:.2f} Mbit/s; "
        f"energy used {doc['energy_used_j']:.1f} of {sc['uav']['energy_budget_j']:g} J",
        "  power limited by: " + ", ".join(f"{k} {v}/{len(doc['slots'])}" for k, v in sorted(bind.items())),
        f"  constraints: max relative violation {worst:.1e} (tolerance {cons['tolerance']:g}) — "
        + ("satisfied" if cons["satisfied"] else "VIOLATED"),
    ]
    return "\n".join(lines)


def _progress(desc: str):
    from tqdm import tqdm

    bar = tqdm(desc=desc, unit=" solve", file=sys.stderr, disable=None, leave=False)
    return bar


def cmd_plan(args: argparse.Namespace) -> int:
    from .output import check_output_dir, staged_output
    from .planner import make_plan
    from .plot import plot_plan
    from .result import write_result

    scenario: Scenario = load_scenario(args.scenario) if args.scenario else PRESETS["paper"]
    check_output_dir(args.out, force=args.force)
    bar = _progress("planning")
    try:
        outcome = make_plan(scenario, method=args.method, progress=bar.update)
    finally:
        bar.close()
    doc = outcome.doc
    with staged_output(args.out, force=args.force) as stage:
        write_result(stage / "result.json", doc)
        baselines = {name: run.trajectory.pos_m for name, run in outcome.plan.baselines.items()
                     if name != "power_only"}
        plot_plan(doc, stage / "plan.png", baselines=baselines)
        written = sorted(p.name for p in stage.iterdir())
    print(format_summary(doc))
    print(f"  wrote {', '.join(str(args.out / name) for name in written)}")
    return 0


def cmd_scenario(args: argparse.Namespace) -> int:
    sys.stdout.write(scenario_to_toml(PRESETS[args.preset], title=f"uavplan scenario — preset '{args.preset}'"))
    return 0


COMMANDS = {"plan": cmd_plan, "scenario": cmd_scenario}


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return COMMANDS[args.command](args)
    except UavplanError as exc:
        if args.debug:
            raise
        print(f"uavplan: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print("uavplan: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 0


