"""The pipeline: plan -> export -> check, in memory, with the files each stage writes.

One function, :func:`run_pipeline`, is what ``uavplan plan``, ``uavplan sweep``, ``uavplan bench``
and the benchmarks run.  The export reads the plan exactly as ``result.json`` says
(:func:`~uavplan.optimise.result.read_result` of the document, through its JSON text), so a
plan exported in memory and one exported from its file are the same mission.

With a staging directory (``stage``, from :func:`uavplan.output.staged_output`) every stage
writes its files there: ``result.json`` and ``plan.png``; the mission files; ``check.json``,
``track.csv`` and ``check.png``.  With ``keep_going``, a stage after the solve that fails
removes what it wrote, and the run records why (``failure``) instead of raising: the solved
plan is never lost to a failed export or check.
"""

from __future__ import annotations

import copy
import dataclasses
import importlib
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from mission_io.build import ExportedMission
from mission_io.export import export_files, make_export
from sim.check import CheckOptions, CheckResult, run_check, write_track_csv
from uavplan.app.drawing import Drawing, PlotAside, draw_in_background, plot_check_later, plot_plan_later
from uavplan.arduplane.endurance import EnduranceBudget, battery_refusal, mission_endurance
from uavplan.arduplane.flight import fly_mission
from uavplan.arduplane.retime import flight_settings
from uavplan.errors import InfeasibleError, UavplanError
from uavplan.model.scenario import Scenario
from uavplan.model.vehicle import params_for
from uavplan.optimise.planner import PlannerOutput, plan_scenario
from uavplan.optimise.result import PlanResult, read_result, write_result
from uavplan.output import dump_json

__all__ = ["PipelineRun", "run_pipeline", "write_check_outputs", "Drawing", "draw_in_background"]



@dataclass
class PipelineRun:
    """What one run of the pipeline produced (None: the stage did not run, or failed)."""

    outcome: PlannerOutput
    result: PlanResult
    export: ExportedMission | None = None
    check: CheckResult | None = None
    failure: str | None = None                  # "export failed: ..." / "check failed: ..."
    failure_exc: Exception | None = None
    endurance: EnduranceBudget | None = None    # the mission's battery budget, flown in the forecast wind
    written: list[str] = field(default_factory=list)   # file names in the stage, sorted
    wall_s: dict[str, float] = field(default_factory=dict)   # wall time of "plan", "export", "check" [s]


def write_check_outputs(directory: Path, result: CheckResult, scenario: Scenario, *, draw: bool = True) -> None:
    """``check.json``, ``track.csv`` and (``draw``) ``check.png`` into ``directory``."""
    (Path(directory) / "check.json").write_text(dump_json(result.doc, indent=1) + "\n", encoding="utf-8")
    (Path(directory) / "track.csv").write_text(write_track_csv(result, scenario.frame), encoding="utf-8")
    if draw:
        plot_check_later(result, scenario, Path(directory) / "check.png")


def _stage(run: PipelineRun, name: str, fn: Callable[[], Any], stage: Path | None, keep_going: bool):
    """Run one stage after the solve; with ``keep_going`` a failure removes what the stage wrote and is
    recorded in ``run`` instead of raised."""
    before = {p.name for p in stage.iterdir()} if stage is not None else set()
    t0 = time.perf_counter()
    try:
        return fn()
    except Exception as exc:  # noqa: BLE001 - a failed later stage must not lose the solved plan
        if not keep_going:
            raise
        if stage is not None:
            for p in stage.iterdir():
                if p.name not in before:
                    p.unlink()
        what = str(exc) if isinstance(exc, UavplanError) else f"internal error {type(exc).__name__}: {exc}"
        run.failure, run.failure_exc = f"{name} failed: {what}", exc
        return None
    finally:
        run.wall_s[name] = time.perf_counter() - t0


class BatteryRefusal(InfeasibleError):
    """The battery cannot fly the plan's mission home with its reserve (the run that found it attached)."""

    def __init__(self, message: str, run: PipelineRun) -> None:
        super().__init__(message)
        self.run = run


def run_pipeline(scenario: Scenario, *, method: str | None = None, params=None, export: bool = True,
                 export_options: dict[str, Any] | None = None, launch_heading_deg: float | None = None,
                 check: bool = True, check_options: CheckOptions | None = None, flown=None,
                 progress: Callable[[int], None] | None = None, stage: Path | None = None,
                 keep_going: bool = False, plot_baselines: bool = True,
                 on_solved: Callable[[], None] | None = None, fit_battery: bool = True,
                 economy: bool = False, speed_cap_m_s: float | None = None, reach_m: float | None = None,
                 say: Callable[[str], None] | None = None, defer_plots: list[Drawing] | None = None) -> PipelineRun:
    """Plan ``scenario``, export the plan's mission (unless not ``export``), check that the battery brings it home
    with its reserve and (with ``check``) fly it in the simulator.

    ``params`` — the vehicle (:class:`~uavplan.model.vehicle.AutopilotParams`; default: the
    scenario's) for the planner, the exporter and the check alike; ``export_options`` — keywords
    of :func:`mission_io.export.make_export`; ``check_options`` — :class:`sim.check.CheckOptions`.
    ``on_solved`` is called when the solve is done (e.g. to close a progress bar).  The solve's own
    errors (bad input, infeasible) always raise.  An ``autopilot``-model plan the battery cannot fly is planned
    again economically (``fit_battery``, :mod:`uavplan.app.battery_fit`: the transit at its best-range
    airspeed, then the service's legs capped) and refused (:class:`BatteryRefusal`, exit 3) when nothing fits.
    ``economy`` flies the transit and the flight home at their best-range airspeeds whatever the battery (a
    campaign's sortie: every mAh the flight there and back does not draw is time on station); the service, and so
    the plan and its rate, are the same.  ``speed_cap_m_s`` caps the service's leg airspeeds (a campaign's service
    flown for the fleet: a lower current, longer sorties, at some cost in rate); the battery's fit caps below it.
    ``reach_m`` keeps the service within that distance of the launch site (the fleet's other lever: a shorter flight
    there and back).  ``defer_plots``: the figures are not drawn but listed there (:class:`Drawing`, for
    :func:`draw_in_background` once the files are in place).
    """
    kw = dict(method=method, params=params, export=export, launch_heading_deg=launch_heading_deg,
              check_options=check_options, flown=flown, keep_going=keep_going, plot_baselines=plot_baselines,
              reach_m=reach_m, deferred=defer_plots)
    planned = None
    if economy and export:
        export_options, planned = _economical(scenario, export_options, kw, speed_cap_m_s)
    try:
        run = _run_once(scenario, export_options=export_options, check=check, progress=progress, stage=stage,
                        on_solved=on_solved, planned=planned, speed_cap_m_s=speed_cap_m_s, **kw)
        if planned is not None:          # economical by choice: result.json says at what (uavplan export reads it)
            run.outcome.doc["endurance"]["fit"] = _economy_fit(export_options, speed_cap_m_s, reach_m)
            if stage is not None:
                write_result(stage / "result.json", run.outcome.doc)
        return run
    except BatteryRefusal as refusal:
        if not fit_battery:
            raise
        first, message = refusal.run, str(refusal)
        if defer_plots is not None:
            defer_plots.clear()                # the refused plan's figures: the fitted plan's replace them
        if stage is not None:
            for p in stage.iterdir():          # the refused plan's files: the fitted plan replaces them
                p.unlink()
    from uavplan.app.battery_fit import fit_to_battery

    # the plan of each speed cap, solved once: the transit's airspeed is the export's (the refused plan is the
    # uncapped one), and the plan chosen is the one the fit flew
    solved: dict[float | None, tuple[PlannerOutput, float]] = {None: (_unflown(first.outcome), first.wall_s["plan"])}

    def try_plan(options: dict, cap: float | None = None):
        if speed_cap_m_s is not None:      # the caller's cap: the fit's caps are below it
            cap = speed_cap_m_s if cap is None else min(cap, speed_cap_m_s)
        run = _run_once(first.outcome.scenario, export_options=options, check=False, stage=None,
                        refuse_battery=False, speed_cap_m_s=cap, planned=solved.get(cap), **kw)
        solved.setdefault(cap, (_unflown(run.outcome), run.wall_s["plan"]))
        return run

    vehicle = params or params_for(first.outcome.scenario)
    fit = fit_to_battery(first.outcome.scenario, vehicle, first, try_plan, export_options=export_options, say=say,
                         ceiling_m_s=speed_cap_m_s)
    if not fit.fitted:
        assert first.endurance is not None      # (the battery refused it)
        frugal = battery_refusal(fit.frugal) if fit.frugal is not None else None
        base = f"infeasible: {frugal}" if frugal else message
        raise BatteryRefusal(f"{base}; planned economically, nothing fits (as optimised for the rate alone "
                             f"{first.endurance.consumed_mah:.0f} mAh; {'; '.join(fit.tried)})", first)
    cap = fit.speed_cap_m_s if fit.speed_cap_m_s is not None else speed_cap_m_s
    run = _run_once(first.outcome.scenario, export_options=fit.export_options, check=check, progress=None,
                    stage=stage, on_solved=None, speed_cap_m_s=cap,
                    planned=solved.get(fit.speed_cap_m_s), **kw)
    run.outcome.doc["endurance"]["fit"] = fit.as_dict()
    if stage is not None:
        write_result(stage / "result.json", run.outcome.doc)
    return run


def _economy_fit(export_options: dict[str, Any] | None, cap_m_s: float | None, reach_m: float | None) -> dict:
    """result.json's ``endurance.fit`` of a plan flown economically by choice (not limited by the battery)."""
    speeds = (export_options or {}).get("profile_overrides") or {}
    fleet = cap_m_s is not None or reach_m is not None
    return {"limited_by_battery": False, **{k: speeds.get(k) for k in ("transit_speed_m_s", "return_speed_m_s")},
            "service_speed_cap_m_s": cap_m_s, "reach_m": reach_m,
            "description": "economical: the transit and the flight home at their best-range airspeeds"
            + (f", the service's legs capped at {cap_m_s:.1f} m/s" if cap_m_s is not None else "")
            + (f", the service within {reach_m:.0f} m of the launch site" if reach_m is not None else "")
            + (" (flown for the fleet)" if fleet else "")}


def _economical(scenario: Scenario, export_options: dict[str, Any] | None, kw: dict, speed_cap_m_s: float | None):
    """``export_options`` with the transit's and the flight home's best-range airspeeds (unless the user gave a
    transit speed), from a first export of the plan; the plan solved for it (reused), or None when there is no
    flight there and back to make economical."""
    from uavplan.app.battery_fit import best_range_overrides

    given = ((export_options or {}).get("profile_overrides") or {}).get("transit_speed_m_s")
    if given is not None or scenario.flight.model != "autopilot":
        return export_options, None
    first = _run_once(scenario, export_options=export_options, check=False, stage=None, refuse_battery=False,
                      speed_cap_m_s=speed_cap_m_s, **kw)
    if first.export is None:
        return export_options, None
    overrides = best_range_overrides(scenario, kw.get("params") or params_for(scenario), first.export)
    out = dict(export_options or {})
    out["profile_overrides"] = {**(out.get("profile_overrides") or {}), **overrides}
    return out, (_unflown(first.outcome), first.wall_s["plan"])


def _run_once(scenario: Scenario, *, method: str | None = None, params=None, export: bool = True,
              export_options: dict[str, Any] | None = None, launch_heading_deg: float | None = None,
              check: bool = True, check_options: CheckOptions | None = None, flown=None,
              progress: Callable[[int], None] | None = None, stage: Path | None = None,
              keep_going: bool = False, plot_baselines: bool = True,
              on_solved: Callable[[], None] | None = None, refuse_battery: bool = True,
              speed_cap_m_s: float | None = None, planned: tuple[PlannerOutput, float] | None = None,
              reach_m: float | None = None, deferred: list[Drawing] | None = None) -> PipelineRun:
    """One plan, export, budget and check; ``planned`` — a plan of the same scenario and speed cap already solved
    (an unflown copy, and its solve's wall time) — is used instead of solving it again."""
    if planned is not None:
        outcome, wall_s = _unflown(planned[0]), {"plan": planned[1]}
    else:
        t0 = time.perf_counter()
        outcome = plan_scenario(scenario, method=method, progress=progress, params=params,
                                speed_cap_m_s=speed_cap_m_s, reach_m=reach_m)
        wall_s = {"plan": time.perf_counter() - t0}
    if on_solved is not None:
        on_solved()
    doc = outcome.doc
    plots: list[PlotAside] = []

    def draw_plan(checks: bool = False) -> None:
        """plan.png, drawn aside while the check flies — once the battery did not refuse the plan (a refused plan's
        figure would be thrown away).  When the check will draw check.png here, matplotlib is imported here first:
        the drawing's fork inherits it instead of importing it again (``uavplan plan``: 2.30 -> 2.09 s of CPU)."""
        if stage is not None and deferred is not None:
            if not any(d.name == "plan.png" for d in deferred):
                baselines = ({name: run.trajectory.pos_m for name, run in outcome.solution.baselines.items()
                              if name != "power_only"} if plot_baselines else None)
                deferred.append(Drawing("plan.png", plot_plan_later, (doc,), {"baselines": baselines}))
            return
        if stage is not None and not plots:
            if checks:
                importlib.import_module("uavplan.app.plots")
            baselines = ({name: run.trajectory.pos_m for name, run in outcome.solution.baselines.items()
                          if name != "power_only"} if plot_baselines else None)
            plots.append(PlotAside(doc, stage / "plan.png", baselines))

    if stage is not None:
        write_result(stage / "result.json", doc)
    if not (check and export):
        draw_plan()                     # no check to draw beside: beside the export and the budget, as it was
    try:
        run = _export_and_check(outcome, doc, wall_s, params=params, export=export, export_options=export_options,
                                launch_heading_deg=launch_heading_deg, check=check, check_options=check_options,
                                flown=flown, stage=stage, keep_going=keep_going, refuse_battery=refuse_battery,
                                before_check=draw_plan, deferred=deferred)
        draw_plan()                     # no export (or it failed): the solved plan's figure all the same
    except BaseException:
        for plot in plots:
            plot.finish(keep=False)
        raise
    for plot in plots:
        plot.finish(keep=True)
    if stage is not None:
        run.written = sorted(p.name for p in stage.iterdir())
    return run


def _unflown(outcome: PlannerOutput) -> PlannerOutput:
    """``outcome`` as the planner returned it, for another export and flight: its own copy of ``result.json``'s
    document without the ``endurance`` a run of the pipeline adds (the one key it adds to a plan's document)."""
    doc = copy.deepcopy({k: v for k, v in outcome.doc.items() if k != "endurance"})
    return dataclasses.replace(outcome, doc=doc)


def _export_and_check(outcome: PlannerOutput, doc: dict, wall_s: dict[str, float], *, params, export: bool,
                      export_options, launch_heading_deg, check: bool, check_options, flown, stage: Path | None,
                      keep_going: bool, refuse_battery: bool = True,
                      before_check: Callable[[bool], None] = lambda checks: None,
                      deferred: list[Drawing] | None = None) -> PipelineRun:
    run = PipelineRun(outcome=outcome, result=read_result(doc), wall_s=wall_s)

    def build() -> ExportedMission:
        exp = make_export(run.result, **(export_options or {}), params=params, launch_heading_deg=launch_heading_deg)
        if stage is not None:
            export_files(stage, exp, run.result, doc)
        return exp

    if export:
        run.export = _stage(run, "export", build, stage, keep_going)
    vehicle = params or params_for(outcome.scenario)
    heading = outcome.scenario.flight.launch_heading_deg if launch_heading_deg is None else launch_heading_deg
    options = check_options or default_check_options(outcome.scenario, heading)
    forecast_track = None
    if run.export is not None:
        forecast_track = _plan_endurance(run, outcome, doc, vehicle, options, heading, stage, refuse=refuse_battery)
    before_check(run.export is not None and check)
    if run.export is not None and check:
        # the check flies the forecast air unless told otherwise: then its flight is the endurance's
        simulated = (forecast_track if flown is None and _flies_forecast(options)
                     and options.launch_heading_deg == heading else None)
        exported = run.export

        def fly() -> CheckResult:
            result = run_check(exported.mission, outcome.scenario, vehicle, schedule=exported.schedule,
                               options=options, flown=flown, simulated=simulated)
            if stage is not None:
                write_check_outputs(stage, result, outcome.scenario, draw=deferred is None)
                if deferred is not None:
                    deferred.append(Drawing("check.png", plot_check_later, (result, outcome.scenario)))
            return result

        run.check = _stage(run, "check", fly, stage, keep_going)
    return run


def default_check_options(scenario: Scenario, launch_heading_deg: float) -> CheckOptions:
    """The check's settings when none are given: the default tolerances, the scenario's timing margin, and the
    launch heading the mission was exported for (a check from another runway flies another flight)."""
    margin = scenario.flight.timing_margin_s
    return CheckOptions(launch_heading_deg=launch_heading_deg,
                        timing_tolerance_s=None if margin == "auto" else float(margin))


def _flies_forecast(options: CheckOptions) -> bool:
    return options.wind_en_m_s is None and tuple(options.wind_error_en_m_s) == (0.0, 0.0)


def _plan_endurance(run: PipelineRun, outcome: PlannerOutput, doc: dict, params, options: CheckOptions,
                    heading_deg: float, stage: Path | None, *, refuse: bool = True):
    """The mission's battery budget in the forecast wind (the flight the check then judges, when it flies the
    forecast) into ``result.json``'s ``endurance``; an ``autopilot``-model plan the battery cannot fly home with its
    reserve is refused (:class:`BatteryRefusal`: the staged output is dropped).  Returns the flight."""
    t0 = time.perf_counter()
    sc, exp = outcome.scenario, run.export
    assert exp is not None                  # (the caller's export)
    air = sc.weather.air()
    if (exp.forecast_flight is not None and exp.forecast_flight_settings
            == flight_settings(sc.frame, params, air, options.dt_s, heading_deg, options.max_flight_s)):
        track = exp.forecast_flight          # the export flew this very mission so (its timing's flight)
    else:
        track = fly_mission(exp.mission, sc.frame, params, air=air, dt_s=options.dt_s,
                            launch_heading_deg=heading_deg, max_time_s=options.max_flight_s)
    budget = mission_endurance(exp.mission, sc, params, track=track, lead_s=exp.launch_lead_s, schedule=exp.schedule)
    run.endurance = budget
    doc["endurance"] = budget.as_dict()
    run.wall_s["endurance"] = time.perf_counter() - t0
    refusal = battery_refusal(budget)
    if refusal is not None and sc.flight.model == "autopilot" and refuse:
        raise BatteryRefusal(f"infeasible: {refusal}", run)
    if stage is not None:
        write_result(stage / "result.json", doc)
    return track
