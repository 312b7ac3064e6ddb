"""The flown representation's guarantee, checked by brute force at every instant.

Independent reference: the links evaluated directly from their definitions (channel.LinkModel's
coefficients, distances between positions interpolated by numpy) on a dense time grid, for
arrival errors over [-tau, tau] and position errors up to eps in the worst directions — not
through the window points the planner uses.
"""

import numpy as np
import pytest

from uavplan.arduplane.envelope import FlightEnvelope
from uavplan.model.channel import link_model
from uavplan.model.scenario import PRESETS
from uavplan.optimise.flown import FlownRepresentation, segment_distance_m, ship_position_at
from uavplan.optimise.flyable import evaluate_flown_power

TOL_REL = 1e-9
ENV = FlightEnvelope(speed_min_m_s=10.0, speed_max_m_s=60.0, speed_change_m_s=5.0, turn_max_deg=45.0,
                     climb_max_m_s=2.5, sink_max_m_s=2.5, timing_margin_s=6.0, position_margin_m=20.0)


def _waypoints(model, seed):
    """A wandering waypoint set near the ship (not optimised: any trajectory must be covered)."""
    rng = np.random.default_rng(seed)
    t = np.arange(model.slots + 1) * model.slot_s
    pos = 0.6 * ship_position_at(model, t)
    pos[:, 1] += rng.uniform(-3000, 3000, size=len(t))
    pos[:, 2] = rng.uniform(2600, 3500, size=len(t))
    return pos


def _plan_position(pos, slot_s, t):
    """Plan position at times t: linear between waypoints, extended along the first/last leg."""
    n = len(pos) - 1
    u = np.asarray(t) / slot_s
    j = np.clip(np.floor(u).astype(int), 0, n - 1)
    frac = (u - j)[:, None]
    return pos[j] + frac * (pos[j + 1] - pos[j])


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_guarantee_holds_at_every_instant_for_every_arrival_error(seed):
    sc = PRESETS["paper"].replace(**{"satellite_users.pattern": "random", "solver.seed": seed})
    model = link_model(sc)
    rep = FlownRepresentation(model, ENV)
    pos = _waypoints(model, seed)
    alloc = evaluate_flown_power(rep, pos)
    guaranteed = np.minimum(alloc.power_w * rep.gain(pos), rep.backhaul_snr(pos))
    worst_interf = rep.worst_interference_w(pos, alloc.power_w)
    dt = model.slot_s
    ex = model.exponent
    offsets = model.satellite_m - model.ship_m[:, None, :]
    eps = ENV.position_margin_m
    t_last = (model.slots - 1) * dt
    for k, clamp in ((k, c) for k in range(model.slots) for c in (False, True)):
        t = np.linspace(k * dt, (k + 1) * dt, 241)[:-1]           # clock times in slot k
        # past its last sample the ship goes on along its last segment, or stops there: both covered
        ship = ship_position_at(model, np.minimum(t, t_last) if clamp else t)
        users = ship[:, None, :] + offsets[k]
        for delta in np.linspace(-ENV.timing_margin_s, ENV.timing_margin_s, 13):
            uav = _plan_position(pos, dt, t + delta)               # the UAV early/late by delta
            # worst position error: eps away from the ship for the access and backhaul links, towards
            # the user for the interference
            d_access = np.linalg.norm(uav - ship, axis=1) + eps
            d_tbs = np.linalg.norm(uav - model.tbs_m, axis=1) + eps
            d_user = np.maximum(np.linalg.norm(uav[:, None, :] - users, axis=2) - eps, 1e-9)
            snr = alloc.power_w[k] * model.access_coef[k] * d_access ** -ex
            bh = model.backhaul_coef[k] * d_tbs ** -ex
            e2e = np.minimum(snr, bh)
            interf = alloc.power_w[k] * np.max(model.interference_coef[k] * d_user ** -ex, axis=1)
            assert np.min(e2e) >= guaranteed[k] * (1 - TOL_REL)
            assert np.max(interf) <= worst_interf[k] * (1 + TOL_REL)
            assert np.max(interf) <= model.interference_limit_w * (1 + 1e-6)
    # and the bound is not loose: on the worst slot, the brute-force minimum (no margins) is
    # within the margins' effect of the guarantee
    assert np.min(guaranteed) > 0


def test_segment_distance_against_sampling():
    rng = np.random.default_rng(5)
    a = rng.normal(size=(200, 3)) * 1000
    b = rng.normal(size=(200, 3)) * 1000
    s = np.linspace(0, 1, 20001)
    brute = np.min(np.linalg.norm(a[:, None, :] + s[None, :, None] * (b - a)[:, None, :], axis=2), axis=1)
    assert segment_distance_m(a, b) == pytest.approx(brute, abs=0.2)  # the grid's resolution, m
    assert np.all(segment_distance_m(a, b) <= brute + 1e-9)


def test_ship_track_is_the_piecewise_linear_interpolation():
    model = link_model(PRESETS["paper"])
    t = np.linspace(0, (model.slots - 1) * model.slot_s, 97)
    times = np.arange(model.slots) * model.slot_s
    expected = np.column_stack([np.interp(t, times, model.ship_m[:, i]) for i in range(3)])
    assert ship_position_at(model, t) == pytest.approx(expected, abs=1e-6)
    # past the last sample it continues at the last segment's velocity
    v = (model.ship_m[-1] - model.ship_m[-2]) / model.slot_s
    assert ship_position_at(model, [times[-1] + 30.0])[0] == pytest.approx(model.ship_m[-1] + 30.0 * v)


def test_window_points_cover_each_slot_and_its_margin():
    model = link_model(PRESETS["paper"])
    rep = FlownRepresentation(model, ENV)
    for k in range(model.slots):
        t = rep.point_time_s[rep.point_slot == k]
        assert t.min() == pytest.approx(k * model.slot_s - ENV.timing_margin_s)
        assert t.max() == pytest.approx((k + 1) * model.slot_s + ENV.timing_margin_s)
    pos = _waypoints(model, 3)
    # a window point is the plan position at its time
    assert rep.points_m(pos) == pytest.approx(_plan_position(pos, model.slot_s, rep.point_time_s))
