"""plan.png's panels say what they show: every axis in the unit it names (the values, no offset), every baseline
labelled as the summary labels it (a fly-over the autopilot cannot fly says "(not flyable)")."""

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402

from uavplan.app.plots import plan_figure  # noqa: E402

SUMMARY_NAMES = {"flyover": "fly-over", "power_only": "power only", "trajectory_only": "trajectory only",
                 "operator_loop": "operator's loop"}
"""How `uavplan plan`'s summary names each baseline."""


def _axis(fig, title):
    return next(ax for ax in fig.axes if ax.get_title().startswith(title))


import copy  # noqa: E402

import pytest  # noqa: E402


@pytest.mark.parametrize("flyover_flyable", [True, False])
def test_plan_png_reads_in_its_units_and_names_baselines_as_the_summary(flyable_result, flyover_flyable):
    """The default plan as it is (its fly-over flyable) and as a slow-ship scene has it (a fly-over the autopilot
    cannot fly, once shown above the optimised plan without saying so)."""
    doc = copy.deepcopy(flyable_result[1])
    doc["baselines"]["flyover"]["flyable"] = flyover_flyable
    fig = plan_figure(doc)
    fig.canvas.draw()
    try:
        ax = _axis(fig, "interference per slot")
        assert ax.get_ylabel() == "interference [dBm]"
        assert ax.yaxis.get_offset_text().get_text() == ""            # no "-6e1" above the axis
        values = [float(t.get_text().replace("\u2212", "-")) for t in ax.get_yticklabels() if t.get_text()]
        limit = doc["scenario"]["channel"]["interference_limit_dbm"]
        assert values and all(abs(v - limit) < 30.0 for v in values), values   # dBm near I0, not 0.000...-0.005
        conv = _axis(fig, "convergence")
        labels = [t.get_text() for t in conv.get_legend().get_texts()]
        for name, b in doc["baselines"].items():
            if b["min_snr_db"] is None:
                continue
            shown = [lab for lab in labels if SUMMARY_NAMES[name] in lab and f"{b['min_snr_db']:.2f} dB" in lab]
            assert len(shown) == 1, (name, labels)
            assert ("(not flyable)" in shown[0]) == (b.get("flyable") is False), (name, shown)
    finally:
        plt.close(fig)


def test_check_png_has_a_battery_panel_in_mah_with_the_reserve():
    """check.png's battery panel: the charge left in mAh from the capacity down, the reserve line, the timed
    waypoints' remaining charge as check.json has it."""
    from mission_io.export import make_export
    from sim.check import run_check
    from uavplan.app.plots import check_figure
    from uavplan.model.scenario import Scenario
    from uavplan.model.vehicle import params_for
    from uavplan.optimise.planner import plan_scenario
    from uavplan.optimise.result import read_result

    sc = Scenario()
    exp = make_export(read_result(plan_scenario(sc).doc), params=params_for(sc))
    result = run_check(exp.mission, sc, params_for(sc), schedule=exp.schedule)
    fig = check_figure(result, sc)
    try:
        ax = _axis(fig, "battery:")
        assert ax.get_ylabel() == "charge left [mAh]"
        labels = [t.get_text() for t in ax.get_legend().get_texts()]
        assert f"reserve {result.doc['endurance']['reserve_mah']:.0f} mAh" in labels
        line = ax.get_lines()[0]
        assert line.get_ydata()[0] == 60000.0 and abs(line.get_ydata()[-1] - result.doc["endurance"][
            "remaining_at_home_mah"]) < 1.0
        dots = next(ln for ln in ax.get_lines() if ln.get_label() == "at the timed waypoints")
        timed = [w["remaining_mah"] for w in result.doc["waypoints"] if w["planned_t_s"] is not None]
        assert list(dots.get_ydata()) == timed
    finally:
        plt.close(fig)


def _write_text(text: str, path):
    """A stand-in figure: ``text`` written to ``path`` (module level: pickled with the drawings put off)."""
    path.write_text(text, encoding="utf-8")


def test_figures_put_off_are_drawn_in_their_folder_and_an_unreadable_put_off_is_told(tmp_path):
    """A campaign's sortie figures put off (drawing.put_off) are drawn into their own folder under their names and
    the put-off file removed; a truncated one draws nothing, raises nothing, and says why in plots_failed.txt."""
    from uavplan.app.drawing import FAILED_DRAWINGS, PUT_OFF, Drawing, draw_put_off, put_off

    good, bad = tmp_path / "sortie_01", tmp_path / "sortie_02"
    good.mkdir()
    bad.mkdir()
    put_off(good, [Drawing("plan.png", _write_text, ("one",)), Drawing("check.png", _write_text, ("two",))])
    (bad / PUT_OFF).write_bytes((good / PUT_OFF).read_bytes()[:40])
    draw_put_off([good, bad], "wait")
    assert sorted(p.name for p in good.iterdir()) == ["check.png", "plan.png"]
    assert (good / "plan.png").read_text(encoding="utf-8") == "one"
    assert sorted(p.name for p in bad.iterdir()) == [FAILED_DRAWINGS]
    assert "UnpicklingError" in (bad / FAILED_DRAWINGS).read_text(encoding="utf-8")
