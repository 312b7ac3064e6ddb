"""The seed paper's evaluation grid (Figs. 3-6), as scenario overrides of the paper preset.

Each figure is a list of points; a point is a dict of dotted scenario keys.  The ergodic
rate depends on K only through the final SNR -> rate map (Theorem 1), so Figs. 3 and 4
share their optimisations.
"""

from __future__ import annotations

__all__ = ["FIGURES", "figure_points", "all_sweep_points"]

_P_FIG3 = [22.0, 24.0, 26.0, 28.0, 30.0, 32.0, 34.0, 36.0]
_P_FIG5 = [30.0, 32.0, 34.0, 36.0, 38.0, 40.0]
_E_FIG6 = [100.0, 200.0, 500.0, 1000.0, 2000.0, 4000.0, 7000.0, 10000.0]
_FIG6_START = {-60.0: 1.0, -55.0: 0.75, -50.0: 0.5}  # the paper's initial trajectory per I0

FIGURES = {
    "fig3": "min ergodic rate vs P_max, K = 30, I0 = -40 dBm, E0 = 500 J",
    "fig4": "min ergodic rate vs P_max, K = 10, I0 = -40 dBm, E0 = 500 J",
    "fig5": "min ergodic rate vs P_max, I0 in {-55, -40} dBm, E0 = 3e4 J, K = 31.3",
    "fig6": "min ergodic rate vs E0, I0 in {-60, -55, -50} dBm, P_max = 40 dBm, K = 31.3",
}


def figure_points(name: str) -> list[dict]:
    """Scenario overrides (dotted keys) of every point of one figure."""
    if name in ("fig3", "fig4"):
        k = 30.0 if name == "fig3" else 10.0
        return [{"uav.max_tx_power_dbm": p, "channel.interference_limit_dbm": -40.0,
                 "uav.energy_budget_j": 500.0, "channel.rician_k": k} for p in _P_FIG3]
    if name == "fig5":
        return [{"uav.max_tx_power_dbm": p, "channel.interference_limit_dbm": i0,
                 "uav.energy_budget_j": 3.0e4, "channel.rician_k": 31.3}
                for i0 in (-55.0, -40.0) for p in _P_FIG5]
    if name == "fig6":
        return [{"uav.max_tx_power_dbm": 40.0, "channel.interference_limit_dbm": i0,
                 "uav.energy_budget_j": e0, "channel.rician_k": 31.3, "solver.initial_blend": blend}
                for i0, blend in _FIG6_START.items() for e0 in _E_FIG6]
    raise KeyError(name)


def all_sweep_points() -> list[dict]:
    """Distinct optimisation points of Figs. 3-6 (Fig. 4 differs from Fig. 3 only in K)."""
    return figure_points("fig3") + figure_points("fig5") + figure_points("fig6")


