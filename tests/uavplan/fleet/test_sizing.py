"""How long a sortie can stay on station (uavplan.fleet.sizing) against independent references: a battery whose
costs are known in closed form (a fixed charge, a charge per metre out and back, a current on station), the longest
sortie found by trying every length, and the cost line recovered from flights that follow it exactly."""

from __future__ import annotations

import random

import pytest

from uavplan.fleet.sizing import SortieSizer


def _budget(base_mah, per_m_mah, service_mah_s, d_out_m, d_back_m, service_s, *, capacity_mah=5000.0,
            reserve_mah=1000.0, transit_share=0.5):
    """A flight's budget (EnduranceBudget.as_dict()'s shape) that costs exactly base + per_m (out + back) +
    the service."""
    there_and_back = base_mah + per_m_mah * (d_out_m + d_back_m)
    service = service_mah_s * service_s
    return {"capacity_mah": capacity_mah, "reserve_mah": reserve_mah, "consumed_mah": there_and_back + service,
            "phases_mah": {"takeoff_and_climb": 0.2 * base_mah, "transit": per_m_mah * d_out_m, "service": service,
                           "return": 0.0, "landing": there_and_back - 0.2 * base_mah - per_m_mah * d_out_m},
            "phases_s": {"service": [100.0, 100.0 + service_s]}}


@pytest.mark.parametrize("seed", range(15))
def test_the_longest_sortie_is_the_longest_that_comes_home_with_the_reserve(seed):
    rng = random.Random(seed)
    dt = rng.choice([5.0, 10.0, 30.0])
    n = rng.randint(50, 600)
    d0, speed = rng.uniform(2000, 15000), rng.uniform(-4.0, 4.0)      # a ship sailing to or from the launch site
    distance = [max(0.0, d0 + speed * dt * k) for k in range(n)]
    base, per_m, rate = rng.uniform(50, 400), rng.uniform(0.03, 0.1), rng.uniform(1.5, 4.0)
    spare = rng.choice([1.0, 0.9])
    probe = _budget(base, per_m, rate, distance[0], distance[59], 60 * dt)
    sizer = SortieSizer.from_budget(probe, distance, 0, 59, dt, spare=spare, cruise_m_s=20.0)
    assert sizer.base_mah == pytest.approx(base) and sizer.per_m_mah == pytest.approx(per_m)
    for first in rng.sample(range(n - 1), 10):
        fits = [c for c in range(1, n - first + 1)
                if c * dt * rate <= (4000.0 - base - per_m * (distance[first] + distance[first + c - 1])) * spare]
        assert sizer.slots(first) == (max(fits) if fits else 0)


def test_a_fit_to_flights_recovers_the_cost_line_and_one_distance_says_nothing_of_the_slope():
    distance = [1000.0 + 40.0 * k for k in range(500)]
    truth = dict(base_mah=180.0, per_m_mah=0.07, service_mah_s=3.1)
    probe = _budget(300.0, 0.05, 2.0, distance[0], distance[59], 600.0)
    sizer = SortieSizer.from_budget(probe, distance, 0, 59, 10.0, spare=0.9, cruise_m_s=20.0)
    flights = [(_budget(truth["base_mah"], truth["per_m_mah"], truth["service_mah_s"], distance[a], distance[b],
                        (b - a + 1) * 10.0), distance[a] + distance[b])
               for a, b in ((0, 40), (60, 90), (150, 170), (300, 330))]
    fitted = sizer.refitted(flights)
    for key, value in truth.items():
        assert getattr(fitted, key) == pytest.approx(value, rel=1e-9)
    same_place = sizer.refitted([flights[0]])          # one distance: the slope is kept, the level fitted to it
    assert same_place.per_m_mah == sizer.per_m_mah
    d = distance[0] + distance[40]
    assert same_place.base_mah + same_place.per_m_mah * d == pytest.approx(truth["base_mah"] + truth["per_m_mah"] * d)


def test_a_sortie_the_battery_refused_keeps_what_its_own_deficit_leaves():
    """Shortened by its charge over the usable plus the 5 % spare of its service, at its own service current:
    100 mAh over, 2 000 mAh of service in 600 s (3.33 mAh/s, 33.3 mAh a 10 s slot) -> 200 mAh, 6 slots fewer."""
    from uavplan.fleet.schedule import SortieWindow
    from uavplan.fleet.sortie import fitted_slots

    budget = _budget(200.0, 0.05, 2000.0 / 600.0, 5000.0, 5000.0, 600.0)
    budget["margin_mah"] = -100.0
    assert fitted_slots(SortieWindow(10, 79, 13), budget, 10.0) == 70 - 6
    budget["margin_mah"] = 50.0                           # home above its reserve: only the spare comes off
    assert fitted_slots(SortieWindow(10, 79, 13), budget, 10.0) == 70 - 3


def test_a_fit_whose_line_would_cross_below_the_origin_goes_through_it():
    """Far-out sorties whose fixed charge grows faster than in proportion (a line fitted to them would have a
    negative fixed part): the charge is fitted through the origin, not the steep line with its intercept cut to 0
    (which over-predicts farther out).  Least squares through the origin: slope = sum(x y) / sum(x x)."""
    distance = [50_000.0 + 100.0 * k for k in range(200)]
    probe = _budget(300.0, 0.3, 2.0, distance[0], distance[50], 600.0)
    sizer = SortieSizer.from_budget(probe, distance, 0, 50, 60.0, spare=0.95, cruise_m_s=20.0)
    points = [(104_600.0, 29_342.0), (118_431.0, 33_260.0), (125_628.0, 36_776.0)]
    flights = []
    for x, y in points:
        b = _budget(0.0, y / x, 2.0, x / 2, x / 2, 600.0)
        flights.append((b, x))
    fitted = sizer.refitted(flights)
    slope = sum(x * y for x, y in points) / sum(x * x for x, _ in points)
    assert fitted.base_mah == 0.0 and fitted.per_m_mah == pytest.approx(slope)
    assert fitted.there_and_back_mah(0, 0) == pytest.approx(slope * 2 * distance[0])
