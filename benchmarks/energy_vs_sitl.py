"""Benchmark: the propulsion energy model beside ArduPlane SITL, flight by flight.

For each of the eight SITL flights in ``tests/fixtures/sitl/`` (ArduPlane 4.7, the ``plane`` model): SITL's
consumption over the steady samples (its own current law, ``SIM_Plane.cpp``, on its own logged throttle), the
model's with the polar fitted to the other seven flights (leave one out), and with the shipped
``SITL_PLANE`` polar (fitted to all eight); the throttle's rms error.

    python benchmarks/energy_vs_sitl.py
"""

import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tests.uavplan.arduplane.test_energy import FLIGHTS, MISSIONS, _flight, _steady_mah, whole_flight_mah  # noqa: E402
from uavplan.arduplane.energy import SITL_PLANE, SITL_THRUST_MAX_N, fit_propulsion  # noqa: E402


def main() -> None:
    flights = {name: _flight(name) for name in FLIGHTS}
    print(f"{'flight':12s} {'minutes':>7s} {'SITL mAh':>9s} {'held out':>9s} {'ratio':>6s} {'shipped':>8s} "
          f"{'ratio':>6s} {'thr rms':>7s}")
    for name, f in flights.items():
        polar = fit_propulsion([g for other, g in flights.items() if other != name], mass_kg=2.0,
                               thrust_max_n=SITL_THRUST_MAX_N)
        sitl, held = _steady_mah(polar, f)
        _, shipped = _steady_mah(SITL_PLANE, f)
        ok = f.steady()
        rms = float(np.sqrt(np.mean((f.model_throttle(polar)[ok] - f.throttle[ok]) ** 2)))
        minutes = float(f.t_s[ok][-1] - f.t_s[ok][0]) / 60.0
        print(f"{name:12s} {minutes:7.1f} {sitl:9.1f} {held:9.1f} {held / sitl:6.3f} {shipped:8.1f} "
              f"{shipped / sitl:6.3f} {100 * rms:6.1f}%")
    print()
    print("whole flights: the simulator's flight of each SITL mission through the model, beside SITL's own draw")
    print(f"{'flight':12s} {'end s':>6s} {'SITL mAh':>9s} {'model':>7s} {'ratio':>6s} {'worst minute, mAh':>18s}")
    for name in MISSIONS:
        minutes, sitl, model = whole_flight_mah(name)
        worst = float(np.max(np.abs(model - sitl)))
        print(f"{name:12s} {minutes[-1]:6.0f} {sitl[-1]:9.0f} {model[-1]:7.0f} {model[-1] / sitl[-1]:6.3f} "
              f"{worst:18.0f}")
    print(f"shipped polar: cd0_area {SITL_PLANE.cd0_area_m2:.5f} m^2, induced {SITL_PLANE.induced_n_pa:.2f} N Pa, "
          f"climb factor {SITL_PLANE.climb_factor:.4f}, thrust max {SITL_PLANE.thrust_max_n:.2f} N")


if __name__ == "__main__":
    main()
