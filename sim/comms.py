"""Communication along the flown path: ergodic rate to the moving ship, backhaul, interference.

At a fixed step over the service window ``[0, T*dt)`` (mission time, 0 = service start):
the UAV's flown position (interpolated), the ship's position on its straight, constant-speed
track, the protected user of the current slot (the slot's offset from the ship applied to the
ship's current position), the slot's shadowing (large-scale CSI is per slot), and the planned
power from the schedule (held from one row's ``t_s`` to the next).  The end-to-end rate of the
relay is ``min(access rate, backhaul rate)`` — the paper's backhaul constraint keeps the access
side the smaller one when the plan is flown as planned.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from uavplan.model.channel import LinkModel
from uavplan.model.rate import ergodic_rate
from uavplan.optimise.flown import sampled_position_at, ship_position_at
from uavplan.units import lin_to_db, w_to_dbm

__all__ = ["CommsTrace", "comms_along_track", "comms_at", "intervals"]


@dataclass(frozen=True, kw_only=True)
class CommsTrace:
    """Per sample: mission time [s], SNR [dB], rates [bit/s/Hz], interference [dBm], power [W]."""

    t_s: np.ndarray
    uav_local_m: np.ndarray
    ship_local_m: np.ndarray
    power_w: np.ndarray
    snr_db: np.ndarray
    backhaul_snr_db: np.ndarray
    rate_access_bps_hz: np.ndarray
    rate_bps_hz: np.ndarray
    interference_dbm: np.ndarray


def _ship_at(model: LinkModel, t_s: np.ndarray) -> np.ndarray:
    """The ship piecewise linear through its slot samples (a straight line for a start/end ship)."""

    return ship_position_at(model, t_s) if t_s.size else model.ship_m[:0]


def comms_along_track(model: LinkModel, track_t_s: np.ndarray, track_pos_m: np.ndarray,
                      schedule_t_s: np.ndarray, schedule_power_w: np.ndarray, *, step_s: float = 1.0) -> CommsTrace:
    """Evaluate the links on the flown track; ``track_t_s`` in mission time (0 = service start)."""
    t = np.arange(0.0, model.slots * model.slot_s, step_s)
    if track_t_s.size == 0 or track_t_s[0] > t[0] or track_t_s[-1] < t[-1]:
        # the flight does not cover the service window: evaluate where it does
        t = t[(t >= (track_t_s[0] if track_t_s.size else np.inf))
              & (t <= (track_t_s[-1] if track_t_s.size else -np.inf))]
    if track_t_s.size == 0:
        uav = np.zeros((0, 3))
    else:
        uav = np.column_stack([np.interp(t, track_t_s, track_pos_m[:, k]) for k in range(3)])
    return comms_at(model, t, uav, schedule_t_s, schedule_power_w)


def comms_at(model: LinkModel, t_s, uav_local_m, schedule_t_s, schedule_power_w) -> CommsTrace:
    """The links with the UAV at ``uav_local_m`` ((N, 3) east, north, up) at mission times ``t_s``
    (N,) — the check's evaluation, also used live by ``uavplan fly`` for the rate now."""
    t = np.atleast_1d(np.asarray(t_s, dtype=float))
    uav = np.asarray(uav_local_m, dtype=float).reshape(-1, 3)
    ship = _ship_at(model, t)
    slot = np.clip((t // model.slot_s).astype(int), 0, model.slots - 1)
    row = np.clip(np.searchsorted(schedule_t_s, t, side="right") - 1, 0, len(schedule_t_s) - 1)
    power = np.asarray(schedule_power_w, dtype=float)[row]
    ex = model.exponent
    d_ai = np.linalg.norm(uav - ship, axis=1)
    snr = power * model.access_coef[slot] * d_ai ** -ex
    if model.backhaul_kind == "tbs":
        backhaul = model.backhaul_coef[slot] * np.linalg.norm(uav - model.tbs_m, axis=1) ** -ex
    else:
        backhaul = np.full(t.size, model.satellite_backhaul_snr)
    if model.users_follow_ship:
        offsets = model.satellite_m[slot] - model.ship_m[slot][:, None, :]     # (n, M, 3)
        users = ship[:, None, :] + offsets
    else:  # each protected vessel on its own track, piecewise linear through its slot samples

        users = sampled_position_at(model.satellite_m, model.slot_s, t) if t.size else model.satellite_m[:0]
    d_aj = np.linalg.norm(uav[:, None, :] - users, axis=2)
    interf_w = np.max(power[:, None] * model.interference_coef[slot] * d_aj ** -ex, axis=1)
    rate_access = ergodic_rate(snr, model.rician_k)
    rate = np.minimum(rate_access, ergodic_rate(backhaul, model.rician_k))
    return CommsTrace(t_s=t, uav_local_m=uav, ship_local_m=ship, power_w=power, snr_db=lin_to_db(snr),
                      backhaul_snr_db=lin_to_db(backhaul), rate_access_bps_hz=rate_access, rate_bps_hz=rate,
                      interference_dbm=w_to_dbm(interf_w))


def intervals(t_s: np.ndarray, mask: np.ndarray, step_s: float) -> list[list[float]]:
    """Contiguous [start, end] intervals [s] where ``mask`` holds."""
    out: list[list[float]] = []
    start = None
    for ti, m in zip(t_s, mask):
        if m and start is None:
            start = ti
        elif not m and start is not None:
            out.append([float(start), float(ti)])
            start = None
    if start is not None:
        out.append([float(start), float(t_s[-1] + step_s)])
    return out
