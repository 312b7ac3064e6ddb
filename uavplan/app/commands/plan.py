"""``uavplan plan``: solve a scenario, export its mission and fly it in the simulator; the summary."""

from __future__ import annotations

import sys

from uavplan.app.options import check_options, export_options, launch_heading, progress_bar, vehicle_params
from uavplan.app.pipeline import Drawing, draw_in_background, run_pipeline
from uavplan.app.summary import check_summary, endurance_summary, export_summary, format_summary
from uavplan.errors import InfeasibleError, UavplanError
from uavplan.model.scenario import PRESETS, Scenario, load_scenario
from uavplan.output import check_output_dir, staged_output


class StageError(UavplanError):
    """A stage after the solve (export, check) failed; the solved plan was written."""

    exit_code = 5


def run(args) -> int:
    scenario: Scenario = load_scenario(args.scenario) if args.scenario else PRESETS["paper"]
    check_output_dir(args.out, force=args.force)
    if args.wind_from:
        from uavplan.app.vehicle_link import with_vehicle_wind  # the MAVLink stack only where a vehicle is asked

        scenario = with_vehicle_wind(scenario, args)
    params = vehicle_params(scenario, args)
    heading = launch_heading(scenario, args)
    options = check_options(scenario, args)     # a bad --wind is refused before the solve
    inputs = [args.scenario] if args.scenario else []
    bar = progress_bar("planning")
    drawings: list[Drawing] | None = None if args.plots == "wait" else []
    pending: list[str] = []
    try:
        with staged_output(args.out, force=args.force, command="plan", inputs=inputs, pending=pending) as stage:
            run = run_pipeline(scenario, method=args.method, params=params, export_options=export_options(args),
                               launch_heading_deg=heading, check=not args.no_check, check_options=options,
                               progress=bar.update, stage=stage, keep_going=not args.debug, on_solved=bar.close,
                               defer_plots=drawings)
            if args.plots == "background" and drawings:
                pending += [d.name for d in drawings]
    finally:
        bar.close()
    if drawings and args.plots == "background":
        run.written = sorted(run.written + pending)
    _print_summary(args, run, pending)
    if args.plots == "background":       # after the summary: the figures are drawn while the user reads it
        sys.stdout.flush()
        sys.stderr.flush()
        draw_in_background(drawings or [], args.out)
    if run.failure is not None:
        error = StageError(f"the plan is solved and kept in {args.out / 'result.json'}, but the {run.failure}")
        if isinstance(run.failure_exc, InfeasibleError):   # the mission cannot be flown (e.g. home into the wind)
            error.exit_code = InfeasibleError.exit_code
        raise error
    # an autopilot-model plan promises that it flies as planned: a failed check is a failed plan (exit 3);
    # a paper-model plan is not made to be flown, its check only informs
    check, scenario = run.check, run.outcome.scenario
    if check is not None and not check.passed and scenario.flight.model == "autopilot":
        print("uavplan: error: the plan's mission fails its check (reasons above); the files are kept for "
              "inspection", file=sys.stderr)
        return 3
    return 0


def _print_summary(args, run, later: list[str]) -> None:
    scenario = run.outcome.scenario
    print(format_summary(run.outcome.doc))
    if scenario.ship.track_note:
        print(f"  ship track: {scenario.ship.track_note}")
    if run.export is not None:
        print("\n".join(export_summary(run.export, scenario)))
        print("\n".join(endurance_summary(run.outcome.doc.get("endurance"))))
    if run.check is not None:
        print("\n".join(check_summary(run.check.doc)))
        if not run.check.passed:
            hint = ("plan it for the autopilot: [flight] model = \"autopilot\" "
                    "(docs/guide/plan-for-your-aircraft.md, 'Flyable plans')"
                    if scenario.flight.model == "paper" else
                    "the reasons above name what breaks; plan with the vehicle's own parameters (--params)")
            print(f"  the written mission is NOT flyable as planned (see check.json): {hint}")
    print(f"  wrote {', '.join(str(args.out / name) for name in run.written if name not in later)}"
          + (f"; drawing {', '.join(later)} in the background (a few seconds)" if later else ""))
