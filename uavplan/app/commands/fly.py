"""``uavplan fly``: upload (verified), follow the flight on the plan's clock, ``--on-time`` airspeed commands."""

from __future__ import annotations

import shutil
import sys
import tempfile
from pathlib import Path

from mission_io.transfer import compare_missions, download_mission
from mission_io.vehicle_io import check_uploadable, read_mission_file, upload_and_verify
from sim.check import match_inputs
from sim.live_ship import LiveSettings, LiveShip, warm_up
from sim.monitor import FlightMonitor, FlyOptions, write_fly_log
from uavplan.app.commands.upload import refuse_fence_breach
from uavplan.app.options import launch_heading, parse_utc_option, scenario_or_result, schedule_of, vehicle_params
from uavplan.app.vehicle_link import open_link, vehicle_check
from uavplan.arduplane.flight import mission_points_local
from uavplan.errors import InputError, UavplanError, UploadError
from uavplan.output import check_output_dir, dump_json, staged_output
from uavplan.voyage.live import open_ais_source


def run(args) -> int:
    if args.mission.suffix == ".json":
        from uavplan.app.campaign_fly import fly_campaign

        return fly_campaign(args)
    if args.shared_link:
        raise InputError(f"fly {args.mission} --shared-link: one link for a fleet is a campaign's (campaign.json); a "
                         "single mission on a link several vehicles share takes --target-system ID")
    if getattr(args, "spares", 0):
        raise InputError(f"fly {args.mission} --spares: spare vehicles are a campaign's (fly campaign.json)")
    if args.scenario is None:
        raise InputError(f"fly {args.mission}: give --scenario, the scenario TOML the mission was planned for (or "
                         "its result.json)")
    scenario = scenario_or_result(args.scenario)
    mission = read_mission_file(args.mission)
    check_uploadable(mission, str(args.mission))
    if not args.no_upload:
        refuse_fence_breach(mission, args.mission, force=args.force)
    sched_path, schedule = schedule_of(args)
    options = _fly_options(args, scenario, schedule)
    params = vehicle_params(scenario, args)
    for note in match_inputs(mission, scenario, schedule):      # mismatches raise (exit 2)
        print(f"note: {note}", file=sys.stderr)
    mission_points_local(mission, scenario.frame)
    check_output_dir(args.out, force=args.force)
    live = _live_settings(args, scenario, schedule)
    source = open_ais_source(args.ais) if live is not None else None
    if live is not None and live.guarantee_bps_hz is None:
        print(f"note: --ais: no result.json beside {args.mission} (or given as --scenario): the plan's guarantee is "
              "taken as its nominal minimum rate", file=sys.stderr)
    try:
        link, settings, wait_s = open_link(args)
    except BaseException:
        if source is not None:
            source.close()
        raise
    tlog = Path(tempfile.mkstemp(prefix="uavplan-fly-", suffix=".tlog")[1])
    link.record(tlog)                  # fly.tlog: the telemetry log of the whole session, as MAVProxy keeps one
    try:
        vehicle_check(args, link, wait_s, mission, params)
    except BaseException:
        link.close()
        tlog.unlink(missing_ok=True)
        raise
    say = (lambda text: print(text, file=sys.stderr, flush=True)) if args.json else \
        (lambda text: print(text, flush=True))
    try:
        target = _mission_on_vehicle(args, link, mission, settings, wait_s, say)
        monitor = FlightMonitor(mission, scenario, params, schedule, link, target, options, say=say)
        if live is not None:
            assert source is not None       # (opened with the settings)
            monitor.live = LiveShip(monitor, source, live, transfer=settings)
            warm = warm_up(monitor.live)           # the first re-plan in flight as fast as the later ones
            if warm is not None:
                say(f"AIS: the re-plan made ready in {warm:.1f} s (the envelope, the solver, the export), before "
                    "the flight is followed")
            link.keep_others()          # a re-plan's upload in flight must not swallow the telemetry
        try:
            doc = monitor.run()
        except KeyboardInterrupt:
            doc = monitor.report(0.0 if monitor.t_arm_s is None else monitor.t_arm_s - (monitor.t_launch_s or 0.0))
            doc["status"] = "interrupted"
    except BaseException:
        link.close()
        tlog.unlink(missing_ok=True)
        raise
    finally:
        if source is not None:
            source.close()
    link.close()
    _write_outputs(args, monitor, tlog, doc, [args.mission, args.scenario] + ([sched_path] if sched_path else []))
    return 0


def _write_outputs(args, monitor, tlog: Path, doc: dict, inputs: list) -> None:
    """fly.csv, fly.json, fly.png (fly_ais.png, the re-planned mission), fly.tlog; the summary."""
    with staged_output(args.out, force=args.force, command="fly", inputs=inputs) as stage:
        write_fly_log(stage, monitor)
        from uavplan.app.fly_plots import plot_fly  # matplotlib only where a figure is drawn

        plot_fly(stage / "fly.png", monitor)
        if monitor.live is not None:
            from uavplan.app.fly_plots import plot_live_ship

            plot_live_ship(stage / "fly_ais.png", monitor)
        shutil.move(str(tlog), str(stage / "fly.tlog"))
    if args.json:
        print(dump_json(doc), file=args.stdout)
    else:
        worst = doc["max_abs_error_s"]
        print(f"uavplan fly {args.mission}: {doc['reached']}/{doc['timed_waypoints']} timed waypoints reached; "
              f"worst arrival error {worst if worst is None else f'{worst:.1f} s'}"
              + ("" if doc["max_abs_error_from_4th_s"] is None else
                 f", from the 4th on {doc['max_abs_error_from_4th_s']:.1f} s")
              + f"; {len(doc['speed_commands'])} airspeed commands")
        _print_battery(doc.get("battery") or {})
        extra = "" if monitor.live is None else (f", {args.out / 'fly_ais.png'}" + (
            f", {args.out / 'replanned.plan'}, {args.out / 'replanned_power_schedule.csv'}"
            if getattr(monitor.live, "joined", None) is not None else ""))
        print(f"  wrote {args.out / 'fly.csv'}, {args.out / 'fly.json'}, {args.out / 'fly.png'}, "
              f"{args.out / 'fly.tlog'}{extra}")


def _live_settings(args, scenario, schedule) -> LiveSettings | None:
    """``--ais``/``--mmsi``/``--replan``: the live ship's settings (None without ``--ais``)."""
    if args.ais is None:
        if args.replan or args.mmsi is not None:
            raise InputError(f"{'--replan' if args.replan else '--mmsi'} needs --ais SOURCE (the live AIS feed)")
        return None
    mmsi = args.mmsi or scenario.ship.mmsi
    if not mmsi:
        raise InputError("--ais: give --mmsi N, the served ship's MMSI (the scenario's [ship] has none)")
    if schedule is None:
        raise InputError("--ais needs the plan's waypoint times and power: give --power-schedule (the plan's "
                         "power_schedule.csv), or put it beside the mission")
    result = args.scenario if args.scenario.suffix.lower() == ".json" else args.mission.parent / "result.json"
    guarantee = waypoints = None
    if result.is_file():
        from uavplan.optimise.result import read_result

        try:
            plan = read_result(result)
            guarantee, waypoints = float(plan.min_rate_bps_hz), plan.waypoints_m
        except (UavplanError, TypeError, ValueError):
            guarantee = waypoints = None
    return LiveSettings(mmsi=int(mmsi), replan=args.replan, guarantee_bps_hz=guarantee, waypoints_m=waypoints)


def _fly_options(args, scenario, schedule) -> FlyOptions:
    if args.launch_utc and args.start_utc:
        raise InputError("--launch-utc and --start-utc: give one of them (the other follows from the plan's lead)")
    if args.arm_late_s and not args.arm:
        raise InputError("--arm-late-s needs --arm (without it the pilot chooses the launch)")
    if args.on_time and schedule is None:
        raise InputError("--on-time needs the plan's waypoint times: give --power-schedule (the plan's "
                         "power_schedule.csv), or put it beside the mission")
    return FlyOptions(arm=args.arm, on_time=args.on_time,
                      launch_utc_s=parse_utc_option("--launch-utc", args.launch_utc),
                      start_utc_s=parse_utc_option("--start-utc", args.start_utc), arm_late_s=args.arm_late_s,
                      link_lost_s=args.link_lost, max_wall_s=args.max_time, arm_timeout_s=args.arm_timeout,
                      launch_heading_deg=launch_heading(scenario, args), bingo_rtl=args.bingo_rtl, until=args.until,
                      stop_at_mission_s=args.stop_at_mission_s)


def _mission_on_vehicle(args, link, mission, settings, wait_s: float, say):
    """Upload the mission, verified by read-back (or, ``--no-upload``, read the vehicle's back and compare); the
    vehicle's Target."""
    if args.no_upload:
        target = link.wait_autopilot(timeout_s=wait_s, target_system=args.target_system,
                                     target_component=args.target_component)
        items = mission.wire_items()
        got = download_mission(link, target, settings=settings)
        diffs = compare_missions(items, got, skip_first=(target.flavour or mission.flavour) == "ardupilot")
        if diffs:
            raise UploadError(f"{link.url}: the vehicle's mission differs from {args.mission}: {diffs[0]}; "
                              "upload it (drop --no-upload)")
        say(f"the vehicle's mission matches {args.mission} ({len(items)} items, read back)")
        return target
    report = upload_and_verify(mission, link, settings=settings, wait_s=wait_s,
                               target_system=args.target_system, target_component=args.target_component)
    t = report["target"]
    target = link.wait_autopilot(timeout_s=wait_s, target_system=t["system"], target_component=t["component"])
    say(f"uploaded {report['items']} items to system {t['system']}/{t['component']}, verified by read-back")
    return target


def _print_battery(b: dict) -> None:
    if b.get("consumed_mah") is not None:
        print(f"  battery: {b['consumed_mah']:.0f} mAh used (the plan's {b['planned_mah']:.0f} by then), "
              f"{b['remaining_mah']:.0f} of {b['capacity_mah']:.0f} mAh left, reserve {b['reserve_mah']:.0f} mAh"
              + ("; bingo reached" if b["bingo"] else "") + ("; RTL at bingo" if b.get("rtl_at_s") else ""))
