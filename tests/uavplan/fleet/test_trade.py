"""The choice of the rate against the vehicles (uavplan.fleet.trade.choose) on a made-up ladder: each level of
the service (slower, nearer the launch site) a lower guaranteed rate and fewer vehicles.  ``vehicles = N`` takes
the first level (the most rate) that N vehicles fly; a rate floor the fewest vehicles of the levels that hold it;
a floor no level holds is refused naming the key.  Every answer is checked against a brute force over the
ladder."""

from __future__ import annotations

from dataclasses import dataclass

import pytest

from uavplan.errors import InfeasibleError
from uavplan.fleet import trade

# (level, vehicles needed, guaranteed min rate): the rate-optimal first
LADDER = [((None, None), 5, 11.4), ((20.0, None), 5, 11.0), ((18.0, None), 4, 10.1), ((16.0, None), 4, 9.6),
          ((16.0, 4000.0), 3, 8.9), ((16.0, 3000.0), 3, 8.2), ((16.0, 2000.0), 2, 7.1), ((16.0, 1000.0), 2, 5.0)]


@dataclass
class _Gap:
    gap_sortie: int | None


def _fake(given: int | None):
    """(plan, levels, what was planned): a campaign at each level of LADDER, for a fleet of ``given``."""
    planned = []

    def plan(level):
        _, vehicles, rate = next(x for x in LADDER if x[0] == level)
        planned.append(level)
        fits = given is None or vehicles <= given
        return trade.Schedule(level, [None] * vehicles, [{"min_rate_bps_hz": rate}], [], _Gap(None if fits else 0),
                              {(0, 0): vehicles}, [], [given], 1)

    return plan, (lambda first: [x[0] for x in LADDER[1:]]), planned


@pytest.mark.parametrize("given", [1, 2, 3, 4, 5, 6])
def test_n_vehicles_get_the_best_rate_they_can_hold(given):
    plan, levels, planned = _fake(given)
    best = max((x for x in LADDER if x[1] <= given), key=lambda x: x[2], default=None)
    chosen, tried = trade.choose(plan, levels, 0.0, lambda _: None)
    if best is None:
        assert not chosen.fits_fleet                   # the caller reports the gap, with the table
        assert len(tried) == len(LADDER)
    else:
        assert chosen.fits_fleet and chosen.level == best[0] and chosen.min_rate_bps_hz == best[2]
        assert planned == [x[0] for x in LADDER[:LADDER.index(best) + 1]]   # nothing planned past it


@pytest.mark.parametrize("floor", [5.5, 7.0, 8.5, 9.0, 10.0, 11.2])
def test_a_rate_floor_gets_the_fewest_vehicles_that_hold_it(floor):
    plan, levels, _ = _fake(None)
    holding = [x for x in LADDER if x[2] >= floor]
    fewest = min(x[1] for x in holding)
    best = max((x for x in holding if x[1] == fewest), key=lambda x: x[2])
    chosen, tried = trade.choose(plan, levels, floor, lambda _: None)
    assert chosen.fewest == fewest and chosen.min_rate_bps_hz == best[2] and chosen.min_rate_bps_hz >= floor
    table = trade.trade_table(chosen, tried)
    assert [r["vehicles"] for r in table] == sorted({r["vehicles"] for r in table})
    assert sum(r["chosen"] for r in table) == 1


def test_a_floor_above_every_level_is_refused_naming_the_key():
    plan, levels, planned = _fake(None)
    with pytest.raises(InfeasibleError, match=r"min_rate_bps_hz = 12"):
        trade.choose(plan, levels, 12.0, lambda _: None)
    assert planned == [(None, None)]


def test_n_vehicles_with_a_floor_they_cannot_hold_is_refused():
    plan, levels, _ = _fake(2)
    with pytest.raises(InfeasibleError, match=r"min_rate_bps_hz = 8"):
        trade.choose(plan, levels, 8.0, lambda _: None)


def test_a_fleet_below_what_any_service_could_use_is_refused_without_planning_the_levels():
    """``fewest_possible``: one vehicle where no service could do with fewer than two — nothing but the rate-optimal
    campaign planned; the caller reports the gap."""
    plan, levels, planned = _fake(1)
    chosen, tried = trade.choose(plan, levels, 0.0, lambda _: None, fewest_possible=lambda first: 2)
    assert not chosen.fits_fleet and planned == [(None, None)] and tried == [chosen]


@pytest.mark.parametrize("window_s, station_s, turnaround_s", [(1200, 1500, 300), (7200, 3577, 600),
                                                                (3600, 900, 600), (43200, 2400, 900)])
def test_the_fewest_any_service_could_use_is_a_lower_bound_of_a_greedy_schedule(window_s, station_s, turnaround_s):
    """fewest_any_service against a schedule built by hand: sorties of the longest station time back to back (the
    handover overlapping), each vehicle ready again after its station time and the turnaround — the bound never
    above it."""
    from types import SimpleNamespace

    from uavplan.fleet.sizing import SortieSizer

    rate = 42.0 / 60.0
    sizer = SortieSizer(usable_mah=station_s * rate, base_mah=0.0, per_m_mah=0.0, service_mah_s=rate,
                        distance_m=(0.0,), slot_s=10.0, spare=1.0)
    scenario = SimpleNamespace(time=SimpleNamespace(slot_s=10.0), duration_s=float(window_s),
                               fleet=SimpleNamespace(turnaround_s=float(turnaround_s)))
    bound = trade.fewest_any_service(scenario, [sizer], 3)
    ready: list[float] = []
    t, h = 0.0, 30.0
    while t < window_s:
        start = max(t - h, 0.0)
        free = [k for k, r in enumerate(ready) if r <= start]
        if free:
            ready[free[0]] = start + station_s + turnaround_s
        else:
            ready.append(start + station_s + turnaround_s)
        t = start + station_s
    assert 1 <= bound <= len(ready)


def _continuous(given: int | None):
    """A service held within ``reach`` m of the airfield: 3 vehicles beyond 8 km, 2 beyond 4 km, else 1; the rate
    5 + reach / 2 km (no reach: 12 km); the ladder 10, 7, 5 and 3 km."""
    planned = []

    def shape(level):
        r = 12000.0 if level[1] is None else level[1]
        return (3 if r > 8000.0 else 2 if r > 4000.0 else 1), 5.0 + r / 2000.0

    def plan(level):
        planned.append(level)
        vehicles, rate = shape(level)
        fits = given is None or vehicles <= given
        return trade.Schedule(level, [None] * vehicles, [{"min_rate_bps_hz": rate,
                                                         "relay": {"out_m": 12000.0, "back_m": 12000.0}}], [],
                              _Gap(None if fits else 0), {(0, 0): vehicles}, [], [given], 1)

    ladder = [(None, r) for r in (10000.0, 7000.0, 5000.0, 3000.0)]
    return plan, (lambda first: ladder), (lambda first: trade.midpoint_of(None, first)), planned, shape


def test_between_two_rungs_a_floor_is_held_with_fewer_vehicles():
    """Floor 8.8 (reach >= 7.6 km), two vehicles need a reach of 8 km or less: the 7 km rung is below the floor,
    the 10 km rung flies three; the levels between find two vehicles holding it (8.5 km: three; 7.75 km: two at
    8.875)."""
    plan, levels, between, planned, shape = _continuous(None)
    chosen, tried = trade.choose(plan, levels, 8.8, lambda _: None, between=between)
    assert chosen.fewest == 2 and chosen.min_rate_bps_hz >= 8.8
    assert len(planned) <= 1 + 2 + trade.BISECTIONS
    # against a brute force over a fine grid of reaches: no planned level beats the chosen by more than the grid
    grid = [shape((None, r)) for r in range(4000, 12001, 50)]
    best = max(rate for v, rate in grid if v == 2 and rate >= 8.8)
    assert best - chosen.min_rate_bps_hz <= 0.2


def test_between_two_rungs_the_fleet_given_gets_more_rate():
    plan, levels, between, planned, _ = _continuous(2)
    without, _ = trade.choose(*_continuous(2)[:2], 0.0, lambda _: None)
    chosen, tried = trade.choose(plan, levels, 0.0, lambda _: None, between=between)
    assert without.min_rate_bps_hz == 8.5 and chosen.fits_fleet and chosen.min_rate_bps_hz > 8.5
