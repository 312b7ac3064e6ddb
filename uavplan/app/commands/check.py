"""``uavplan check``: fly a mission in the simulator (or judge a recorded flight); PASS/FAIL with reasons."""

from __future__ import annotations

from mission_io.vehicle_io import read_mission_file
from sim.check import run_check
from uavplan.app.options import check_options, scenario_or_result, schedule_of, vehicle_params
from uavplan.app.pipeline import write_check_outputs
from uavplan.app.summary import check_summary
from uavplan.app.vehicle_link import flown_track
from uavplan.errors import InputError
from uavplan.output import check_output_dir, staged_output


def run(args) -> int:
    if args.mission.name == "campaign.json" or args.mission.suffix == ".json":
        from uavplan.app.campaign_check import check_campaign

        return check_campaign(args)
    if args.scenario is None:
        raise InputError(f"check {args.mission}: give --scenario, the scenario TOML the mission was planned for (or "
                         "its result.json)")
    scenario = scenario_or_result(args.scenario)
    mission = read_mission_file(args.mission)
    sched_path, schedule = schedule_of(args)
    check_output_dir(args.out, force=args.force)
    params = vehicle_params(scenario, args)
    flown = flown_track(mission, scenario, args, params)
    result = run_check(mission, scenario, params, schedule=schedule, options=check_options(scenario, args),
                       flown=flown)
    inputs = [args.mission, args.scenario] + ([sched_path] if sched_path else []) + ([args.flown] if args.flown else [])
    with staged_output(args.out, force=args.force, command="check", inputs=inputs) as stage:
        write_check_outputs(stage, result, scenario)
    print(f"uavplan check {args.mission}: {result.doc['verdict']}")
    print("\n".join(check_summary(result.doc)))
    print(f"  wrote {args.out / 'check.json'}, {args.out / 'track.csv'}, {args.out / 'check.png'}")
    return 0 if result.passed else 3
