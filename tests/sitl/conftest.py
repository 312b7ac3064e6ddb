"""Real ArduPlane SITL, where ``ARDUPILOT_DIR`` points at a built ArduPilot tree (``build/sitl/bin/arduplane``).

Everywhere else these tests are skipped: the binary is never part of the repository.  Each test
starts its own SITL in a temporary directory (its eeprom and logs), with the SITL plane's default
parameters plus the test's own (wind: SIM_WIND_SPD, SIM_WIND_DIR), talking MAVLink over UDP on
loopback to a free port, and stops it.
"""

from __future__ import annotations

import os
import signal
import subprocess
import time
from pathlib import Path

import pytest

from ..conftest import free_udp_port

ARDUPILOT_DIR = os.environ.get("ARDUPILOT_DIR")
BINARY = Path(ARDUPILOT_DIR) / "build" / "sitl" / "bin" / "arduplane" if ARDUPILOT_DIR else None
SPEEDUP = 10


def pytest_collection_modifyitems(config, items):
    if BINARY is not None and BINARY.is_file():
        return
    skip = pytest.mark.skip(reason="real ArduPlane SITL: set ARDUPILOT_DIR to a tree with build/sitl/bin/arduplane")
    for item in items:
        if "tests/sitl/" in str(item.fspath).replace(os.sep, "/"):
            item.add_marker(skip)


def _worker_instances() -> int:
    """The first SITL instance of this xdist worker: each worker its own four (-I moves SITL's own ports by 10 each),
    so ``pytest tests/sitl`` in parallel (the default ``-n auto``) starts no two SITLs on the same ports."""
    worker = os.environ.get("PYTEST_XDIST_WORKER", "gw0")
    return 4 * int(worker[2:]) if worker[2:].isdigit() else 0


class Sitl:
    """One ArduPlane SITL process; ``url`` is the ground station's end (udpin)."""

    def __init__(self, workdir: Path, home: tuple[float, float, float], params: dict[str, float] | None = None,
                 speedup: int = SPEEDUP, instance: int = 0, sysid: int | None = None):
        self.port, self.port2 = free_udp_port(), free_udp_port()
        self.url = f"udpin:127.0.0.1:{self.port}"
        self.url2 = f"udpin:127.0.0.1:{self.port2}"     # a second ground station (SERIAL1)
        workdir.mkdir(parents=True, exist_ok=True)
        defaults = [str(Path(ARDUPILOT_DIR) / "Tools" / "autotest" / "models" / "plane.parm")]
        if params:
            extra = workdir / "test.parm"
            extra.write_text("".join(f"{k} {v}\n" for k, v in params.items()))
            defaults.append(str(extra))
        self.log = open(workdir / "sitl.out", "wb")
        self.proc = subprocess.Popen(
            [str(BINARY), "--model", "plane", "--speedup", str(speedup), "--home",
             f"{home[0]:.7f},{home[1]:.7f},{home[2]:.1f},0", "--defaults", ",".join(defaults), "--wipe",
             f"-I{_worker_instances() + instance}",
             "--serial0", f"udpclient:127.0.0.1:{self.port}", "--serial1", f"udpclient:127.0.0.1:{self.port2}",
             *([] if sysid is None else ["--sysid", str(sysid)])],
            cwd=workdir, stdout=self.log, stderr=subprocess.STDOUT, start_new_session=True)
        time.sleep(1.0)

    def stop(self) -> None:
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGTERM)
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
        self.log.close()


@pytest.fixture
def sitl_factory(tmp_path):
    started = []

    def start(home, params=None, speedup=SPEEDUP):
        s = Sitl(tmp_path / f"sitl{len(started)}", home, params, speedup)
        started.append(s)
        return s

    yield start
    for s in started:
        s.stop()
