"""The battery fit's speed cap (uavplan.app.battery_fit._capped) on made-up plans: of the caps that fit the one
whose plan guarantees most is kept, whatever the cap (an SCA stopped at its iteration cap can end better capped);
a first cap as good as the plan the battery refused ends the search; nothing fits: not fitted."""

from __future__ import annotations

from types import SimpleNamespace

import pytest

from uavplan.app.battery_fit import BatteryFit, _capped

ENVELOPE = {"flight": {"envelope": {"speed_min_m_s": 14.0, "speed_max_m_s": 26.0}}}


def _run(rate: float, margin_mah: float):
    budget = SimpleNamespace(margin_mah=margin_mah, consumed_mah=2000.0 - margin_mah, capacity_mah=3300.0,
                             reserve_mah=660.0, reserve_source="", phase_mah=lambda: {})
    return SimpleNamespace(outcome=SimpleNamespace(doc={"min_rate_bps_hz": rate, **ENVELOPE}), endurance=budget)


def _fit(unconstrained: float) -> BatteryFit:
    return BatteryFit(export_options={}, unconstrained_rate_bps_hz=unconstrained, unconstrained_consumed_mah=2700.0)


@pytest.mark.parametrize("law", ["rising", "falling", "bump"])
def test_the_best_rate_of_the_caps_that_fit_is_kept(law):
    """Caps up to 22 m/s fit; the rate as a function of the cap rises, falls or peaks inside: the kept cap is the
    tried one that fits with the best rate (a brute force over what was tried)."""
    shapes = {"rising": lambda c: 10.0 + 0.05 * c, "falling": lambda c: 12.0 - 0.05 * c,
              "bump": lambda c: 11.0 - 0.01 * (c - 18.0) ** 2}
    tried = {}

    def try_plan(options, cap):
        tried[cap] = (shapes[law](cap), 50.0 if cap <= 22.0 else -10.0)
        return _run(*tried[cap])

    fit = _capped(_fit(99.0), _run(11.0, -100.0), try_plan, lambda _: None)
    fits = {c: r for c, (r, m) in tried.items() if m >= 0}
    best = max(fits, key=fits.get)
    assert fit.fitted and fit.speed_cap_m_s == best and fit.rate_bps_hz == fits[best]


def test_a_frugal_cap_as_good_as_the_refused_plan_ends_the_search():
    calls = []

    def try_plan(options, cap):
        calls.append(cap)
        return _run(11.7, 80.0)

    fit = _capped(_fit(11.54), _run(11.54, -80.0), try_plan, lambda _: None)
    assert fit.fitted and len(calls) == 1 and fit.rate_bps_hz == 11.7


def test_nothing_fits():
    fit = _capped(_fit(11.0), _run(11.0, -80.0), lambda options, cap: _run(10.0, -5.0), lambda _: None)
    assert not fit.fitted
