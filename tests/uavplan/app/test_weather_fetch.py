"""``uavplan weather fetch`` against a local HTTP mirror in ECMWF open data's layout (``{date}/{HH}z/ifs/0p25/oper/
{stamp}-{step}h-oper-fc.grib2`` with its JSON-lines ``.index``, byte ranges served): the file written plans the same
as the mirror's own files read directly; the newest run not yet published is passed over; offline is exit 4 naming
the file to fetch by hand; an existing output is never replaced unasked."""

from __future__ import annotations

import json
import re
import shutil
import threading
from functools import partial
from http.server import SimpleHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import numpy as np
import pytest

from tests.conftest import free_udp_port
from uavplan.app.cli import main
from uavplan.model.scenario import load_scenario

pytest.importorskip("ecmwf.opendata")
eccodes = pytest.importorskip("eccodes")

RUN = "20260601"
LEVELS = (1000, 925, 850, 700, 600, 500)


def _write_step(path: Path, step: int) -> list[dict]:
    """One forecast file of a global 1-degree grid (north to south, 0..359 E, as ECMWF writes it) and its index."""
    lats = np.arange(90.0, -90.5, -1.0)
    lons = np.arange(0.0, 360.0, 1.0)
    la, lo = np.meshgrid(lats, lons, indexing="ij")
    entries = []
    with open(path, "wb") as fh:
        for p in LEVELS:
            shear = (1000 - p) / 100.0
            h_m = 44330.8 * (1 - (p / 1013.25) ** 0.190263)         # ISA pressure altitude (standard formula)
            fields = {"u": 4.0 + 1.5 * shear + 3 * np.cos(np.radians(la)) + 0.02 * step * np.sin(np.radians(lo)),
                      "v": -2.0 + 0.8 * shear + 2 * np.sin(np.radians(lo + la)) - 0.01 * step,
                      "t": 288.15 - 0.0065 * h_m + 3.0 + 2 * np.cos(np.radians(la)),
                      "gh": h_m + 40.0 + 0.1 * la}
            for name, grid in fields.items():
                h = eccodes.codes_grib_new_from_samples("regular_ll_pl_grib2")
                for key, val in (("Ni", lons.size), ("Nj", lats.size),
                                 ("latitudeOfFirstGridPointInDegrees", 90.0),
                                 ("latitudeOfLastGridPointInDegrees", -90.0),
                                 ("longitudeOfFirstGridPointInDegrees", 0.0),
                                 ("longitudeOfLastGridPointInDegrees", 359.0), ("iDirectionIncrementInDegrees", 1.0),
                                 ("jDirectionIncrementInDegrees", 1.0), ("dataDate", int(RUN)), ("dataTime", 0),
                                 ("stepUnits", 1), ("forecastTime", step), ("typeOfLevel", "isobaricInhPa"),
                                 ("level", p), ("shortName", name)):
                    eccodes.codes_set(h, key, val)
                eccodes.codes_set_values(h, grid.reshape(-1))
                offset = fh.tell()
                eccodes.codes_write(h, fh)
                eccodes.codes_release(h)
                entries.append({"domain": "g", "date": RUN, "time": "0000", "expver": "0001", "class": "od",
                                "type": "fc", "stream": "oper", "step": str(step), "levelist": str(p),
                                "levtype": "pl", "param": name, "_offset": offset, "_length": fh.tell() - offset})
    path.with_suffix(".index").write_text("".join(json.dumps(e) + "\n" for e in entries))
    return entries


class _Ranges(SimpleHTTPRequestHandler):
    """A static server that answers ``Range: bytes=a-b`` as a cloud store does (206)."""

    def log_message(self, *args):
        pass

    def send_head(self):
        rng = self.headers.get("Range")
        path = Path(self.translate_path(self.path))
        if not rng or not path.is_file():
            return super().send_head()
        m = re.fullmatch(r"bytes=(\d+)-(\d+)", rng.strip())
        data = path.read_bytes()
        a, b = int(m.group(1)), min(int(m.group(2)), len(data) - 1)
        self.send_response(206)
        self.send_header("Content-Type", "application/octet-stream")
        self.send_header("Content-Range", f"bytes {a}-{b}/{len(data)}")
        self.send_header("Content-Length", str(b - a + 1))
        self.send_header("Accept-Ranges", "bytes")
        self.end_headers()
        import io
        return io.BytesIO(data[a:b + 1])


@pytest.fixture(scope="module")
def mirror(tmp_path_factory):
    root = tmp_path_factory.mktemp("mirror")
    run_dir = root / RUN / "00z" / "ifs" / "0p25" / "oper"
    run_dir.mkdir(parents=True)
    for step in range(0, 25, 3):
        _write_step(run_dir / f"{RUN}000000-{step}h-oper-fc.grib2", step)
    server = ThreadingHTTPServer(("127.0.0.1", 0), partial(_Ranges, directory=str(root)))
    threading.Thread(target=server.serve_forever, daemon=True).start()
    yield f"http://127.0.0.1:{server.server_address[1]}", run_dir
    server.shutdown()
    server.server_close()


@pytest.fixture(scope="module")
def gfs_mirror(tmp_path_factory):
    """NOAA's layout: ``gfs.YYYYMMDD/HH/atmos/gfs.tHHz.pgrb2.0p25.fFFF`` with wgrib2's ``.idx`` inventory."""
    root = tmp_path_factory.mktemp("gfs")
    run_dir = root / f"gfs.{RUN}" / "00" / "atmos"
    run_dir.mkdir(parents=True)
    names = {"u": "UGRD", "v": "VGRD", "t": "TMP", "gh": "HGT"}
    for step in range(0, 25, 3):
        path = run_dir / f"gfs.t00z.pgrb2.0p25.f{step:03d}"
        entries = _write_step(path, step)
        path.with_suffix(".index").unlink()
        when = "anl" if step == 0 else f"{step} hour fcst"
        (run_dir / (path.name + ".idx")).write_text("".join(
            f"{k + 1}:{e['_offset']}:d={RUN}00:{names[e['param']]}:{e['levelist']} mb:{when}:\n"
            for k, e in enumerate(entries)))
    server = ThreadingHTTPServer(("127.0.0.1", 0), partial(_Ranges, directory=str(root)))
    threading.Thread(target=server.serve_forever, daemon=True).start()
    yield f"http://127.0.0.1:{server.server_address[1]}", run_dir
    server.shutdown()
    server.server_close()


EXAMPLE = Path(__file__).resolve().parents[3] / "examples" / "small_uav.toml"


def _scene(tmp_path: Path, name: str, hh: str = "07", weather: str = "") -> Path:
    """examples/small_uav.toml on the clock (a 5-minute service from ``hh``:00 UTC), with ``weather``."""
    text = EXAMPLE.read_text().replace('params_file = "arduplane_sitl_plane.parm"',
                                       f'params_file = "{EXAMPLE.parent / "arduplane_sitl_plane.parm"}"')
    text = text.replace("[time]\n", f'[time]\nstart_utc = "2026-06-01T{hh}:00:00Z"\n', 1)
    path = tmp_path / name
    path.write_text(text + "\n" + weather + "\n")
    return path


def _reads_as_its_files(tmp_path: Path, fetched_name: str, mirror_files: list[Path]) -> None:
    """The fetched file, as ``[weather] grib2``, gives the weather the mirror's own files (all steps, every level)
    give: the levels up to the first above the band's top (400 m: 1000 and 925 hPa), the ISA deviation."""
    with open(tmp_path / "full.grib2", "wb") as fh:
        for path in mirror_files:
            fh.write(path.read_bytes())
    fetched = load_scenario(_scene(tmp_path, "a.toml", weather=f'[weather]\ngrib2 = "{fetched_name}"'))
    direct = load_scenario(_scene(tmp_path, "b.toml", weather='[weather]\ngrib2 = "full.grib2"'))
    n = len(fetched.weather.layers)
    assert n == 2 and fetched.weather.layers == direct.weather.layers[:n]
    assert fetched.weather.isa_deviation_c == direct.weather.isa_deviation_c


def test_fetched_file_plans_as_the_mirror_read_directly(tmp_path, mirror, capsys):
    url, run_dir = mirror
    scene = _scene(tmp_path, "scene.toml")
    out = tmp_path / "fc.grib2"
    assert main(["weather", "fetch", str(scene), "--mirror", url, "--out", str(out)]) == 0
    said = capsys.readouterr().out
    assert "06z run" in said and "00z run" in said           # the newest run (06z) is not on the mirror: passed over
    assert 'grib2 = "fc.grib2"' in said
    assert out.stat().st_size < 0.02 * sum(p.stat().st_size for p in run_dir.glob("*.grib2"))   # cut to the area
    _reads_as_its_files(tmp_path, "fc.grib2", [run_dir / f"{RUN}000000-{step}h-oper-fc.grib2"
                                               for step in range(0, 25, 3)])
    plans = []
    for name in ("a.toml", "b.toml"):
        assert main(["plan", str(tmp_path / name), "--out", str(tmp_path / f"out_{name}"), "--no-check",
                     "--plots", "none"]) == 0
        plans.append(json.loads((tmp_path / f"out_{name}" / "result.json").read_text())["min_snr_db"])
    assert plans[0] == plans[1]


def test_gfs_from_noaas_layout_reads_as_its_files(tmp_path, gfs_mirror, capsys):
    url, run_dir = gfs_mirror
    scene = _scene(tmp_path, "scene.toml")
    out = tmp_path / "gfs.grib2"
    assert main(["weather", "fetch", str(scene), "--source", "gfs", "--mirror", url, "--out", str(out)]) == 0
    said = capsys.readouterr().out
    assert "NOAA GFS" in said and "06z run" in said and "00z run" in said
    _reads_as_its_files(tmp_path, "gfs.grib2", [run_dir / f"gfs.t00z.pgrb2.0p25.f{step:03d}"
                                                for step in range(0, 25, 3)])


def test_offline_exit_4_names_the_file(tmp_path, capsys):
    scene = _scene(tmp_path, "scene.toml")
    out = tmp_path / "fc.grib2"
    port = free_udp_port()          # nothing listens on it over TCP either
    assert main(["weather", "fetch", str(scene), "--mirror", f"http://127.0.0.1:{port}", "--out", str(out)]) == 4
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert "cannot reach" in err and "-oper-fc.grib2" in err and "by hand" in err
    assert not out.exists() and not list(tmp_path.glob(".fetch-*"))


def test_an_existing_file_is_not_replaced_unasked(tmp_path, mirror, capsys):
    url, _ = mirror
    scene = _scene(tmp_path, "scene.toml")
    out = tmp_path / "fc.grib2"
    out.write_text("mine")
    assert main(["weather", "fetch", str(scene), "--mirror", url, "--out", str(out)]) == 2
    assert out.read_text() == "mine" and "--force" in capsys.readouterr().err
    assert main(["weather", "fetch", str(scene), "--mirror", url, "--out", str(out), "--force"]) == 0
    assert out.read_bytes()[:4] == b"GRIB"
    shutil.rmtree(tmp_path / "x", ignore_errors=True)
