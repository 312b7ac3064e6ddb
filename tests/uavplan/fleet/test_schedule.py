"""The campaign's schedule arithmetic (uavplan.fleet.schedule) against independent references: every slot of the
window served by exactly one sortie (counted slot by slot), and the fewest vehicles against a brute-force search
over every assignment of sorties to vehicles, on a grid of random instances."""

from __future__ import annotations

import itertools
import random

import pytest

from uavplan.fleet.schedule import (
    FleetForecast,
    SortieTimes,
    SortieWindow,
    assign_by_group,
    assign_by_site,
    assign_vehicles,
    cut_windows,
    fewest_vehicles,
    handover_slots,
    shrunk_window,
)


def _served_once(windows: list[SortieWindow], n: int) -> bool:
    count = [0] * n
    for w in windows:
        for k in range(w.serve_from, w.last + 1):
            count[k] += 1
    return count == [1] * n


@pytest.mark.parametrize("n, size, overlap", [(n, s, h) for n in (2, 7, 60, 301) for s in (2, 5, 37)
                                              for h in (1, 3) if s > h])
@pytest.mark.parametrize("even", [False, True])
def test_every_slot_is_served_by_one_sortie_and_each_relief_is_on_station_first(n, size, overlap, even):
    if even and size <= overlap + 1 and n > size:        # an odd start moves back a slot: nothing left to serve
        with pytest.raises(ValueError, match="cannot serve past a handover"):
            cut_windows(n, size, overlap, even_first=even)
        return
    windows = cut_windows(n, size, overlap, even_first=even)
    assert _served_once(windows, n)
    assert windows[0].first == 0 and windows[-1].last == n - 1
    for prev, w in zip(windows, windows[1:]):
        assert w.serve_from == prev.last + 1                 # the relief serves from the slot after the outgoing's
        assert w.handover_slots >= overlap                    # ... and is on station that long before
        assert w.slots <= size
        if even:
            assert w.first % 2 == 0


def test_a_sortie_that_cannot_pass_its_handover_is_refused():
    with pytest.raises(ValueError, match="cannot serve past a handover"):
        cut_windows(100, 3, 3)


@pytest.mark.parametrize("seed", range(20))
def test_sorties_as_long_as_where_they_start_allows_still_serve_every_slot_once(seed):
    """A length that depends on the sortie's first slot (the battery there): every slot served once, each sortie as
    long as the function says where it starts (the last one cut by the window's end)."""
    rng = random.Random(seed)
    n, overlap, even = rng.randint(30, 400), rng.randint(1, 4), rng.random() < 0.5
    lengths = [rng.randint(overlap + 3, overlap + 40) for _ in range(n)]
    windows = cut_windows(n, lambda first: lengths[first], overlap, even_first=even)
    assert _served_once(windows, n)
    for w in windows[:-1]:
        assert w.slots == lengths[w.first]
    assert windows[-1].slots <= lengths[windows[-1].first] and windows[-1].last == n - 1


@pytest.mark.parametrize("seed", range(20))
def test_a_shortened_sortie_ends_earlier_and_keeps_its_start(seed):
    rng = random.Random(seed)
    n, size, overlap = rng.randint(20, 200), rng.randint(6, 40), rng.randint(1, 4)
    w = rng.choice(cut_windows(n, size, overlap))
    slots = rng.randint(1, w.slots + 2)
    short = shrunk_window(w, slots)
    if slots < 2 or w.first + slots - 1 < w.serve_from or slots >= w.slots:
        assert short is None
        return
    assert (short.first, short.serve_from, short.slots) == (w.first, w.serve_from, slots)


def test_handover_slots_round_up_to_at_least_one():
    assert handover_slots(0.0, 10.0) == 1
    assert handover_slots(30.0, 10.0) == 3
    assert handover_slots(31.0, 10.0) == 4


def _feasible(times: list[SortieTimes], turnaround_s: float, vehicles: int) -> bool:
    """Brute force: some assignment of sorties to ``vehicles`` vehicles never asks a vehicle for two sorties less
    than the turnaround apart."""
    for assignment in itertools.product(range(vehicles), repeat=len(times)):
        ok = True
        for v in range(vehicles):
            mine = sorted((times[k] for k in range(len(times)) if assignment[k] == v), key=lambda t: t.launch_s)
            if any(b.launch_s < a.home_s + turnaround_s - 1e-9 for a, b in zip(mine, mine[1:])):
                ok = False
                break
        if ok:
            return True
    return False


def _random_times(rng: random.Random, n: int) -> list[SortieTimes]:
    out, t = [], 0.0
    for _ in range(n):
        on = t
        serve = on + rng.uniform(0, 40)
        off = serve + rng.uniform(100, 600)
        launch = on - rng.uniform(50, 300)
        out.append(SortieTimes(launch, on, serve, off, off + rng.uniform(50, 400)))
        t = off - (serve - on)
    return out


@pytest.mark.parametrize("seed", range(25))
def test_the_fewest_vehicles_is_what_brute_force_finds(seed):
    rng = random.Random(seed)
    times = _random_times(rng, rng.randint(1, 6))
    turnaround_s = rng.choice([0.0, 120.0, 600.0, 1500.0])
    fewest = fewest_vehicles(times, turnaround_s)
    assert _feasible(times, turnaround_s, fewest)
    assert fewest == 1 or not _feasible(times, turnaround_s, fewest - 1)
    auto = assign_vehicles(times, turnaround_s)
    assert auto.gap_sortie is None and auto.vehicles_used == fewest
    assert assign_vehicles(times, turnaround_s, fewest).gap_sortie is None
    if fewest > 1:
        short = assign_vehicles(times, turnaround_s, fewest - 1)
        assert short.gap_sortie is not None and short.gap_late_s > 0


def test_the_gap_is_from_the_outgoing_leaving_to_the_late_relief_arriving():
    # one vehicle: sortie 2 launches 100 s after sortie 1 lands + turnaround would allow
    a = SortieTimes(launch_s=-200, on_station_s=0, serve_from_s=0, off_station_s=500, home_s=700)
    b = SortieTimes(launch_s=300, on_station_s=470, serve_from_s=500, off_station_s=1000, home_s=1200)
    got = assign_vehicles([a, b], turnaround_s=0.0, vehicles=1)
    assert got.gap_sortie == 1 and got.gap_late_s == pytest.approx(400.0)
    assert got.gap_s == pytest.approx((500.0, 870.0))      # on station 470 + 400 late; serving would start at 500


@pytest.mark.parametrize("seed", range(25))
def test_vehicles_at_several_sites_are_the_fewest_each_site_needs(seed):
    """A vehicle lands where it took off: the fewest for sorties from several sites is the sum, site by site, of the
    brute-force fewest; no vehicle flies from two sites; with one vehicle fewer the gap is found."""
    rng = random.Random(seed)
    turnaround = rng.uniform(0, 300)
    times, sites = [], []
    t = 0.0
    for _ in range(rng.randint(2, 7)):
        launch = t + rng.uniform(-400, 200)
        times.append(SortieTimes(launch_s=launch, on_station_s=t, serve_from_s=t, off_station_s=t + 300,
                                 home_s=t + 300 + rng.uniform(100, 600)))
        sites.append(rng.randrange(3))
        t += 300
    want = 0
    for site in set(sites):
        mine = [tm for tm, s in zip(times, sites) if s == site]
        want += min(n for n in range(1, len(mine) + 1) if _feasible(mine, turnaround, n))
    a, per_site = assign_by_site(sites, times, turnaround)
    assert sum(per_site) == a.vehicles_used == want and a.gap_sortie is None
    for v in set(a.vehicles):
        assert len({s for s, x in zip(sites, a.vehicles) if x == v}) == 1
    short, _ = assign_by_site(sites, times, turnaround, want - 1)
    assert short.gap_sortie is not None


@pytest.mark.parametrize("seed", range(25))
def test_vehicle_types_with_counts_are_feasible_exactly_when_brute_force_says(seed):
    """Sorties planned for a vehicle type from a site: flown by that type's vehicles based there.  With a count of
    each type, assign_by_group finds a gap exactly when no assignment of that many vehicles exists (brute force over
    each (site, type) group: vehicles never move between sites, never change type)."""
    rng = random.Random(1000 + seed)
    turnaround = rng.uniform(0, 300)
    times, groups = [], []
    t = 0.0
    for _ in range(rng.randint(2, 6)):
        times.append(SortieTimes(launch_s=t + rng.uniform(-400, 100), on_station_s=t, serve_from_s=t,
                                 off_station_s=t + 300, home_s=t + 300 + rng.uniform(100, 700)))
        groups.append((rng.randrange(2), rng.randrange(2)))
        t += 300
    limits = [rng.choice([None, 1, 2, 3]), rng.choice([None, 1, 2])]
    need = {g: min(n for n in range(1, 7) if _feasible([tm for tm, h in zip(times, groups) if h == g], turnaround, n))
            for g in set(groups)}
    feasible = all(limits[k] is None
                   or sum(v for (_, vehicle_type), v in need.items() if vehicle_type == k) <= limits[k]
                   for k in range(2))
    a, fewest = assign_by_group(groups, times, turnaround, limits)
    assert fewest == need
    assert (a.gap_sortie is None) == feasible
    if feasible:
        for v in set(a.vehicles):
            assert len({g for g, x in zip(groups, a.vehicles) if x == v}) == 1     # one site, one type
        for k, limit in enumerate(limits):
            used = {x for g, x in zip(groups, a.vehicles) if g[1] == k}
            assert limit is None or len(used) <= limit


def test_the_fleet_forecast_reuses_a_vehicle_only_once_it_is_ready_and_counts_new_ones():
    f = FleetForecast([1, None], turnaround_s=100.0)
    assert f.available(0, 0, 0.0)
    f.take(0, 0, 0.0, 500.0)                       # ready again at 600 s
    assert not f.available(0, 0, 599.0) and f.available(0, 0, 600.0)
    assert not f.available(0, 1, 10_000.0)         # the only one is based at site 0
    for k in range(5):
        assert f.available(1, 0, 0.0)
        f.take(1, 0, 0.0, 50.0)
    assert f.used == {0: 1, 1: 5}
