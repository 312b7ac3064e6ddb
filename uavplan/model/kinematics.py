"""The discretised UAV trajectory and its kinematic constraints (paper eqs. 22b-22d, 22i-22k).

Between slot samples the acceleration is constant, so the velocity is linear in time and
the path is a parabola: ``v(tau) = v_t + a_t*tau``, ``c(tau) = c_t + v_t*tau + a_t*tau^2/2``.
The paper constrains the speed at the samples only.  With ``speed_between_slots`` (the
default) the speed at each slot's midpoint, ``v_t + a_t*dt/2``, is held above v_min as
well: that is exactly the chord speed ``|c_{t+1} - c_t| / dt``, so every straight leg an
autopilot flies between two waypoints needs an airspeed inside [v_min, v_max] (the upper
bound holds automatically by convexity), and the UAV can never "stop" between samples.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Trajectory", "midpoint_velocity_m_s", "kinematic_residuals"]


@dataclass(frozen=True, kw_only=True)
class Trajectory:
    """A discretised UAV trajectory.

    pos_m : (T, 3) float — positions [m], local frame
    vel_m_s : (T, 3) float — velocities [m/s]
    acc_m_s2 : (T-1, 3) float — accelerations over each slot [m/s^2]
    """

    pos_m: np.ndarray
    vel_m_s: np.ndarray
    acc_m_s2: np.ndarray


def midpoint_velocity_m_s(traj: Trajectory, slot_s: float) -> np.ndarray:
    """(T-1, 3) — velocity half-way through each slot, = chord / dt [m/s]."""
    return traj.vel_m_s[:-1] + 0.5 * slot_s * traj.acc_m_s2


def kinematic_residuals(model, traj: Trajectory) -> dict[str, float]:
    """Relative violation of each kinematic constraint family (0 = satisfied)."""
    dt = model.slot_s
    c, v, a = traj.pos_m, traj.vel_m_s, traj.acc_m_s2
    speed = np.linalg.norm(v, axis=1)
    if getattr(model, "speed_between_slots", False):
        speed_low = np.concatenate([speed, np.linalg.norm(midpoint_velocity_m_s(traj, dt), axis=1)])
    else:
        speed_low = speed
    acc = np.linalg.norm(a, axis=1)
    z = c[:, 2]
    pos_err = c[1:] - (c[:-1] + v[:-1] * dt + 0.5 * a * dt * dt)
    vel_err = v[1:] - (v[:-1] + a * dt)
    return {
        "kinematics_position": float(np.max(np.abs(pos_err), initial=0.0) / (model.speed_max_m_s * dt)),
        "kinematics_velocity": float(np.max(np.abs(vel_err), initial=0.0) / model.speed_max_m_s),
        "speed_max": float(max(0.0, np.max(speed) / model.speed_max_m_s - 1.0)),
        "speed_min": float(max(0.0, 1.0 - np.min(speed_low) / model.speed_min_m_s)),
        "accel_max": float(max(0.0, np.max(acc, initial=0.0) / model.accel_max_m_s2 - 1.0)),
        "altitude_min": float(max(0.0, 1.0 - np.min(z) / model.altitude_min_m)),
        "altitude_max": float(max(0.0, np.max(z) / model.altitude_max_m - 1.0)),
    }
