"""The lock-step clock's arithmetic, without sockets: what it lets the vehicle do for each answer."""

import pytest

from sim.lockstep import NS_PER_S, UNLOCKED_REQUEST_WALL_S, LockStep


def test_held_at_the_start_until_a_ground_station_answers_then_within_the_window():
    clock = LockStep(window_s=0.2, patience_wall_s=3.0, hold_wall_s=3.0)
    assert clock.limit(1234.5, wall_s=0.0) == 0.2              # nobody has answered yet: waits on the runway
    assert clock.request(0.2, wall_s=0.05) is not None and clock.request(0.2, wall_s=0.06) is None
    assert clock.request(0.2, wall_s=0.1) is not None          # asked again by the wall clock while it waits
    assert clock.limit(1234.5, wall_s=3.5) == 1234.5           # nobody answered within the hold: free running
    ts1 = clock.request(10.0, wall_s=4.0)
    assert ts1 == 10 * NS_PER_S
    assert clock.answered(tc1_ns=777, ts1_ns=ts1, wall_s=4.001)
    assert clock.locked(4.001)
    assert clock.limit(50.0, wall_s=4.002) == 10.0 + 0.2       # no further than the answer + the window
    assert clock.limit(10.1, wall_s=4.002) == 10.1             # the free clock's target when it is behind


def test_requests_every_half_window_of_simulated_time_when_locked():
    clock = LockStep(window_s=0.2)
    first = clock.request(0.0, wall_s=0.0)
    clock.answered(1, first, wall_s=0.0)
    sent = [t for t in (0.05, 0.099, 0.1, 0.15, 0.2, 0.31) if clock.request(t, wall_s=0.0) is not None]
    assert sent == [0.1, 0.2, 0.31]


def test_a_lost_answer_is_asked_again_after_a_tenth_of_a_wall_second():
    """Capped at the last answer + the window, simulated time stands still: a request (or its answer) lost on
    the link is asked again on the wall clock, not only after the next 0.1 s of simulated time."""
    clock = LockStep(window_s=0.2)
    clock.answered(1, clock.request(10.0, wall_s=0.0), wall_s=0.0)
    lost = clock.request(10.2, wall_s=0.01)          # at the cap; this one never comes back
    assert lost is not None and clock.limit(99.0, wall_s=0.05) == 10.2
    assert clock.request(10.2, wall_s=0.05) is None
    again = clock.request(10.2, wall_s=0.12)
    assert again is not None
    assert clock.answered(1, again, wall_s=0.121) and clock.limit(99.0, wall_s=0.121) == 10.2 + 0.2


def test_a_slow_clock_stays_locked():
    clock = LockStep(window_s=0.2, patience_wall_s=3.0)          # x0.01: 0.1 s simulated is 10 s of wall
    clock.answered(1, clock.request(0.0, wall_s=0.0), wall_s=0.0)
    for k in range(1, 60):
        wall = k * 0.1
        ts1 = clock.request(wall * 0.01, wall_s=wall)
        if ts1 is not None:
            clock.answered(1, ts1, wall_s=wall)
        assert clock.locked(wall), wall


def test_unlocked_requests_are_paced_by_the_wall_clock():
    clock = LockStep(window_s=0.2, hold_wall_s=0.0)
    sent = [k for k in range(100) if clock.request(k * 1.0, wall_s=k * 0.001) is not None]   # 1000 s a wall second
    assert len(sent) == 1 + int(0.099 / UNLOCKED_REQUEST_WALL_S)


def test_only_answers_to_its_own_requests_count():
    clock = LockStep()
    ts1 = clock.request(5.0, wall_s=0.0)
    assert not clock.answered(tc1_ns=0, ts1_ns=ts1, wall_s=0.0)          # a request, not an answer
    assert not clock.answered(tc1_ns=9, ts1_ns=ts1 + 1, wall_s=0.0)      # an answer to another's request
    assert not clock.locked(0.0)
    assert clock.answered(tc1_ns=9, ts1_ns=ts1, wall_s=0.0)
    assert not clock.answered(tc1_ns=9, ts1_ns=ts1, wall_s=0.0)          # the same answer twice moves nothing


def test_an_older_answer_never_moves_the_cap_back():
    clock = LockStep(window_s=0.2)
    a = clock.request(1.0, wall_s=0.0)
    clock.answered(1, a, wall_s=0.0)
    b, c = clock.request(1.1, wall_s=0.0), clock.request(1.25, wall_s=0.0)
    assert clock.answered(1, c, wall_s=0.1)
    assert not clock.answered(1, b, wall_s=0.2)        # older than the newest answer: forgotten with it
    assert clock.limit(99.0, wall_s=0.2) == 1.25 + 0.2


def test_a_silent_ground_station_frees_the_clock_after_the_patience():
    clock = LockStep(window_s=0.2, patience_wall_s=3.0)
    ts1 = clock.request(7.0, wall_s=0.0)
    clock.answered(1, ts1, wall_s=10.0)
    assert clock.limit(100.0, wall_s=12.9) == 7.2
    assert clock.limit(100.0, wall_s=13.1) == 100.0           # the ground station went away: free again


def test_a_landed_vehicle_waits_longer_for_its_next_ground_station():
    """Disarmed on the ground the patience is ground_patience_wall_s: a campaign's next fly starting (seconds of
    wall time) finds the vehicle where it landed; armed, the flight's own patience frees it as before."""
    clock = LockStep(window_s=0.2, patience_wall_s=3.0, ground_patience_wall_s=15.0)
    ts1 = clock.request(500.0, wall_s=0.0)
    clock.answered(1, ts1, wall_s=10.0)
    clock.on_ground = True
    assert clock.limit(1e6, wall_s=24.9) == 500.2                # the last fly quit 14.9 s ago: still held
    assert clock.limit(1e6, wall_s=25.1) == 1e6                  # nobody came: free again
    clock.on_ground = False
    assert clock.limit(1e6, wall_s=13.1) == 1e6                  # in the air: 3 s


def _lag_behind_a_slow_ground_station(lockstep: bool, wall_s: float = 3.0) -> tuple[float, int]:
    """A ground station that takes 20 ms over each message (a loaded machine) reads a sim-vehicle at x1000:
    the largest lead [simulated s] of the vehicle's clock over the newest time_boot_ms it has read, and how
    many messages it read."""
    import threading
    import time

    from mission_io.link import MavLink
    from sim.vehicle import SimVehicle
    from uavplan.model.vehicle import AutopilotParams

    from ..conftest import free_udp_port

    port = free_udp_port()
    vehicle = SimVehicle(f"udpout:127.0.0.1:{port}", AutopilotParams(), speedup=1000.0, lockstep=lockstep,
                         telemetry_hz=5.0)
    thread = threading.Thread(target=vehicle.run, daemon=True)
    link = MavLink(f"udpin:127.0.0.1:{port}")
    thread.start()
    lead, seen, read = 0.0, None, 0
    try:
        end = time.monotonic() + wall_s
        while time.monotonic() < end:
            msg = link.recv(None, 0.5)
            if msg is None:
                continue
            read += 1
            t_boot = getattr(msg, "time_boot_ms", None)
            first = vehicle.lockstep.echoed_sim_s if lockstep else 0.0
            if t_boot is not None and first is not None and t_boot / 1000.0 >= first:
                seen = max(seen or 0.0, t_boot / 1000.0)       # locked, or free running: from then on
            time.sleep(0.02)                                  # the ground station's own work
            if seen is not None:
                lead = max(lead, vehicle.sim_t_s - seen)
    finally:
        vehicle.stop()
        thread.join(5.0)
        link.close()
    return lead, read


@pytest.mark.slow
def test_a_slow_ground_station_holds_the_vehicle_clock_over_real_udp():
    """Locked, the vehicle never leads what the ground station has read by more than the window plus one
    telemetry interval (0.2 s + 0.2 s at 5 Hz); free running at x1000 it leads by tens of seconds — the
    difference a loaded machine made to the on-time tests."""
    locked, read_locked = _lag_behind_a_slow_ground_station(True)
    free, _ = _lag_behind_a_slow_ground_station(False)
    assert read_locked > 50
    assert locked < 0.2 + 0.2 + 0.05, locked
    assert free > 10.0, free


@pytest.mark.slow
def test_once_locked_every_stream_runs_at_its_own_rate_again():
    """Free running at x1000 the vehicle spaces its messages 25 s of simulated time apart (40 a wall second);
    from the moment a ground station holds the clock, the 1 Hz streams are 1 s apart again — at once, not
    after the sparse schedule's next slot (the first armed HEARTBEAT of a recorded log came 16 s late)."""
    import threading
    import time

    from mission_io.link import MavLink
    from sim.vehicle import SimVehicle
    from uavplan.model.vehicle import AutopilotParams

    from ..conftest import free_udp_port

    port = free_udp_port()
    vehicle = SimVehicle(f"udpout:127.0.0.1:{port}", AutopilotParams(), speedup=1000.0, lockstep=True)
    clock = vehicle.lockstep
    clock.hold_wall_s = 0.0                       # no wait for a first answer: the free clock's sparse schedule first
    locked_at = []
    answered = clock.answered

    def first_answer(tc1_ns, ts1_ns, wall_s):
        ok = answered(tc1_ns, ts1_ns, wall_s)
        if ok and not locked_at:
            locked_at.append(vehicle.sim_t_s)
        return ok

    clock.answered = first_answer
    thread = threading.Thread(target=vehicle.run, daemon=True)
    thread.start()
    time.sleep(0.5)                               # nobody answers: free running, sparse telemetry
    positions = []
    try:
        with MavLink(f"udpin:127.0.0.1:{port}") as link:
            end = time.monotonic() + 2.0
            while time.monotonic() < end:
                msg = link.recv(["GLOBAL_POSITION_INT"], 0.5)
                if msg is not None:
                    positions.append(msg.time_boot_ms / 1000.0)
    finally:
        vehicle.stop()
        thread.join(5.0)
    assert locked_at and locked_at[0] > 100.0, locked_at          # it did run free first
    after = [t for t in positions if t >= locked_at[0]]
    assert len(after) > 20
    gaps = [b - a for a, b in zip([locked_at[0]] + after, after)]
    assert max(gaps) <= 1.0 + 0.05, max(gaps)


def test_a_ground_station_that_connects_late_finds_the_vehicle_on_the_runway():
    """The vehicle's first TIMESYNC requests go nowhere while the ground station is not listening yet; at x1000
    a free clock would be half a minute into its flight 30 ms later (a recorded log's arming then fell between
    25 s-apart reports: every waypoint 20 s late).  Held at the start, the ground station that listens 0.3 s
    after the vehicle started reads it at 0.2 s of simulated time and locks it from there."""
    import threading
    import time

    from mission_io.link import MavLink
    from sim.vehicle import SimVehicle
    from uavplan.model.vehicle import AutopilotParams

    from ..conftest import free_udp_port

    port = free_udp_port()
    vehicle = SimVehicle(f"udpout:127.0.0.1:{port}", AutopilotParams(), speedup=1000.0, lockstep=True)
    thread = threading.Thread(target=vehicle.run, daemon=True)
    thread.start()
    time.sleep(0.3)
    try:
        with MavLink(f"udpin:127.0.0.1:{port}") as link:
            first = link.recv(["GLOBAL_POSITION_INT", "HEARTBEAT", "SYS_STATUS"], 2.0)
            assert first is not None
            t_first = vehicle.sim_t_s
            end = time.monotonic() + 1.0
            while time.monotonic() < end:
                link.recv(None, 0.05)
            locked = vehicle._locked
    finally:
        vehicle.stop()
        thread.join(5.0)
    assert t_first <= 0.2 + 0.2, t_first          # waited on the runway for the ground station
    assert locked
