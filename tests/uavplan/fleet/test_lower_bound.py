"""The fewest vehicles any schedule could use (:func:`uavplan.fleet.schedule.vehicles_lower_bound`) against brute
force: every way of cutting small windows into sorties no longer than the battery allows, each flown by the fewest
vehicles (interval partitioning, :func:`fewest_vehicles`), the best of them — the bound is never above it, and equal
to it on most of the grid."""

from __future__ import annotations

import itertools

import pytest

from uavplan.fleet.schedule import SortieTimes, SortieWindow, fewest_vehicles, vehicles_lower_bound
from uavplan.fleet.sortie import grown_slots, unused_fraction


def _cuttings(window: int, longest: int, handover: int):
    """Every list of station lengths (slots, handover included) that covers ``window`` slots, each sortie at most
    ``longest`` and the next starting ``handover`` slots before the previous one's end."""
    def grow(first: int, acc: list[int]):
        for length in range(handover + 1, longest + 1):
            last = first + length - 1
            if last >= window - 1:
                yield [*acc, (first, window - 1)]
            else:
                yield from grow(last - handover + 1, [*acc, (first, last)])
    yield from grow(0, [])


def _brute_force(window: int, longest: int, ground: int, handover: int, out_share: float) -> int:
    best = None
    for cut in _cuttings(window, longest, handover):
        out = ground * out_share
        times = [SortieTimes(launch_s=f - out, on_station_s=f, serve_from_s=f, off_station_s=last + 1,
                             home_s=last + 1 + (ground - out)) for f, last in cut]
        need = fewest_vehicles(times, 0.0)
        best = need if best is None else min(best, need)
    return best


@pytest.mark.parametrize("window, longest, ground, handover", [
    (w, s, g, h) for w, s, g, h in itertools.product((3, 6, 10, 14), (3, 5, 7), (0, 2, 5, 9), (0, 1))
    if s > h])
def test_the_bound_is_never_above_the_best_schedule(window, longest, ground, handover):
    bound = vehicles_lower_bound(window, longest, ground, handover)
    for share in (0.0, 0.5, 1.0):            # however the time away splits into the flight out and home
        assert bound <= _brute_force(window, longest, ground, handover, share), (window, longest, ground, handover)


def test_the_bound_is_the_best_schedule_on_most_of_the_grid():
    grid = [(w, s, g, h) for w, s, g, h in itertools.product((6, 10, 14), (3, 5, 7), (0, 2, 5, 9), (0, 1)) if s > h]
    tight = sum(vehicles_lower_bound(w, s, g, h) == _brute_force(w, s, g, h, 0.5) for w, s, g, h in grid)
    assert tight >= 0.7 * len(grid), (tight, len(grid))


def test_one_battery_covers_a_window_it_outlasts_and_a_long_window_needs_the_cycle_over_the_station_time():
    assert vehicles_lower_bound(1000.0, 1200.0, 900.0, 30.0) == 1
    # 2 h served in sorties of at most 36 min, 22 min away between two: (36 + 22) / 36 -> 2 vehicles
    assert vehicles_lower_bound(7200.0, 2160.0, 1330.0, 30.0) == 2
    # 12 h of 10-minute sorties 15 minutes away: each vehicle serves at most one in 25 minutes -> 3
    assert vehicles_lower_bound(43200.0, 600.0, 900.0, 30.0) == 3
    with pytest.raises(ValueError):
        vehicles_lower_bound(100.0, 30.0, 0.0, 30.0)


def _budget(margin: float, service_mah: float, service_s: float, usable: float = 2640.0) -> dict:
    return {"capacity_mah": usable / 0.8, "reserve_mah": usable / 0.8 * 0.2, "margin_mah": margin,
            "phases_mah": {"service": service_mah}, "phases_s": {"service": [100.0, 100.0 + service_s]}}


def test_a_sortie_home_with_charge_to_spare_is_lengthened_by_what_its_own_service_draws():
    """930 mAh beyond the reserve of 2 640 usable (35 %), its service drawing 41.3 mAh a minute: the spare charge
    less SIZING_SPARE of its service, x 0.95, at its own current — about 21 more minutes, in 15 s slots."""
    b = _budget(930.0, 41.3 * 13.25, 795.0)
    assert unused_fraction(b) == pytest.approx(930.0 / 2640.0)
    w = SortieWindow(0, 52, 0)
    grown = grown_slots(w, b, 15.0, 480)
    rate = 41.3 * 13.25 / 795.0
    expected = 53 + int(0.95 * (930.0 - 0.05 * 41.3 * 13.25) / (rate * 15.0))
    assert grown == expected and 130 < grown < 140
    assert grown_slots(w, b, 15.0, 60) == 60            # the window's end caps it
