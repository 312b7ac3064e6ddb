"""A lock-step clock for ``uavplan sim-vehicle``: simulated time may not run ahead of the ground station.

Free running, the simulator advances ``speedup`` simulated seconds per wall second whatever the ground
station does; on a loaded machine a ground station that falls 10 ms behind sees its commands land
``10 ms x speedup`` late in simulated time, and a test of a closed loop (``uavplan fly --on-time``) depends
on the machine's load.  Locked, the vehicle asks the ground station for the time with MAVLink TIMESYNC
(``tc1 = 0``, ``ts1`` = simulated time [ns]) every ``window_s / 2`` of simulated time, and a ground station
that answers (``tc1`` its own clock, ``ts1`` echoed: MAVSDK and ``mission_io.link.MavLink`` do) has
thereby said "I have read everything you sent up to ``ts1``".  Simulated time then never passes the newest
echoed ``ts1`` + ``window_s``: the ground station sees the aircraft at most ``window_s`` (and one telemetry
interval) late, whatever the machine's load and the speedup — ``speedup`` becomes an upper bound.

At the start the clock waits at ``window_s`` for a first answer, up to ``hold_wall_s`` of wall time: a ground
station that connects a few milliseconds after the vehicle started (a test's listener, a ``fly`` started
after ``sim-vehicle``) finds the aircraft on the runway, not a minute into a free-running x1000 flight it
missed (its first requests went nowhere).  After that hold without any answer, and after
``patience_wall_s`` of wall time without one (the ground station quit, or never answers: ``uavplan upload``,
QGroundControl), the clock runs free as before.  A vehicle on the ground, disarmed, waits longer
(``ground_patience_wall_s``): a campaign's vehicle that landed waits there while the ground station of its next
sortie starts, instead of running into that sortie's launch time unseen.

Pure: the vehicle gives it the times; nothing here reads a clock or touches a socket.
"""

from __future__ import annotations

from dataclasses import dataclass, field

__all__ = ["LockStep"]

NS_PER_S = 1_000_000_000
UNLOCKED_REQUEST_WALL_S = 0.05
RESEND_WALL_S = 0.1


@dataclass
class LockStep:
    """The cap on simulated time from the ground station's TIMESYNC answers."""

    window_s: float = 0.2               # simulated seconds the vehicle may run ahead of the last answer
    patience_wall_s: float = 3.0        # wall seconds without an answer before the clock runs free again
    echoed_sim_s: float | None = None   # the newest request the ground station answered [simulated s]
    echoed_wall_s: float = 0.0          # when that answer arrived [wall s]
    next_request_sim_s: float = 0.0
    next_request_wall_s: float = 0.0
    hold_wall_s: float = 3.0            # at the start: wall seconds the clock waits at window_s for a first answer
    ground_patience_wall_s: float = 15.0    # patience_wall_s of a vehicle on the ground, disarmed
    on_ground: bool = False             # the vehicle says so (disarmed): the ground patience applies
    _sent_ns: set[int] = field(default_factory=set)
    _started_wall_s: float | None = None
    _freed: bool = False                # ran free since the last answer

    def holding(self, wall_s: float) -> bool:
        """At the start, waiting (at most ``hold_wall_s``) for a first answer: the clock stays at ``window_s``."""
        if self._started_wall_s is None:
            self._started_wall_s = wall_s
        return self.echoed_sim_s is None and wall_s - self._started_wall_s <= self.hold_wall_s

    def request(self, sim_t_s: float, wall_s: float) -> int | None:
        """The ``ts1`` [ns] of a TIMESYNC request to send now, or None when none is due: every ``window_s / 2``
        of simulated time; while unlocked at most every ``UNLOCKED_REQUEST_WALL_S`` of wall time (no flood of
        requests nobody answers at a high speedup); while locked also every ``RESEND_WALL_S`` of wall time (a
        lost request or answer must not hold the clock at its cap until the patience runs out, and a slow
        clock stays locked)."""
        locked = self.locked(wall_s)
        waiting = locked or self.holding(wall_s)       # the clock held: the wall clock paces the requests too
        if sim_t_s < self.next_request_sim_s and not (waiting and wall_s >= self.next_request_wall_s):
            return None
        if not locked and wall_s < self.next_request_wall_s:
            return None
        self.next_request_sim_s = sim_t_s + self.window_s / 2.0
        self.next_request_wall_s = wall_s + (RESEND_WALL_S if locked else UNLOCKED_REQUEST_WALL_S)
        ts1_ns = int(round(sim_t_s * NS_PER_S))
        self._sent_ns.add(ts1_ns)
        if len(self._sent_ns) > 64:                # unanswered requests are forgotten, oldest first
            self._sent_ns.discard(min(self._sent_ns))
        return ts1_ns

    def answered(self, tc1_ns: int, ts1_ns: int, wall_s: float) -> bool:
        """A TIMESYNC arrived: True if it answers one of this clock's requests (and moves the cap on)."""
        if tc1_ns == 0 or ts1_ns not in self._sent_ns:
            return False              # a request from the other side, or an answer to someone else
        self._sent_ns = {t for t in self._sent_ns if t > ts1_ns}
        sim_s = ts1_ns / NS_PER_S
        if self.echoed_sim_s is None or sim_s > self.echoed_sim_s:
            self.echoed_sim_s = sim_s
        self.echoed_wall_s = wall_s
        self._freed = False
        return True

    def locked(self, wall_s: float) -> bool:
        """Whether a ground station is holding the clock now (once it ran free, only a new answer locks it again:
        a vehicle that landed after its ground station went away does not stall at that station's last time)."""
        patience = self.ground_patience_wall_s if self.on_ground else self.patience_wall_s
        if self.echoed_sim_s is None or self._freed:
            return False
        if wall_s - self.echoed_wall_s > patience:
            self._freed = True
            return False
        return True

    def limit(self, target_sim_s: float, wall_s: float) -> float:
        """The simulated time the vehicle may advance to now, given the free-running ``target_sim_s``."""
        if self.holding(wall_s):
            return min(target_sim_s, self.window_s)
        echoed = self.echoed_sim_s
        if not self.locked(wall_s) or echoed is None:     # (locked: an answer came)
            return target_sim_s
        return min(target_sim_s, echoed + self.window_s)
