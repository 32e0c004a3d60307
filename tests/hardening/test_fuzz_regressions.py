"""Regressions of defects the fuzz suite found (tests/fuzz, docs/fuzz.md): damaged HDF5 / MAT v7.3
files, montecarlo --out on a full disk, unbounded options, non-finite numbers in JSON and text."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from nanopos import fileio
from nanopos.errors import NanoposError

from .conftest import one_line_error, write_mat73

N, FS = 200, 10_000.0
CONFIG = ('fs_hz = 10000.0\nn_samples = 200\nlaw = "classical"\n[learning]\nkind = "phase-lead"\n'
          'gain = 0.5\nlead_samples = 6\n[robustness]\nkind = "none"\n')
GOOD = ('[tf.fit]\nsource = "x"\ngain = 2.0\nnum = []\nden = [[1.0, 10.0]]\nto_si = 1.0\n'
        '[identify]\ndelay_s = 0.0\n')
BAND = ('[[identify.quality]]\nband_hz = [1.0, 10.0]\npoints = 5\nmedian_rel_error = 0.01\n'
        'max_rel_error = 0.02\nrms_mag_error_db = 0.1\nrms_phase_error_deg = 1.0\n')


def _signals():
    rng = np.random.default_rng(1)
    return np.arange(N) / FS, rng.normal(size=N) * 1e-6, rng.normal(size=N) * 1e-7


def _h5(path, **cols):
    import h5py

    with h5py.File(path, "w") as f:
        f.attrs["fs_hz"] = FS
        for k, v in cols.items():
            f.create_dataset(k, data=v)


def _damage(path, how: str) -> None:
    data = bytearray(path.read_bytes())
    n = len(data)
    if how == "tail zeroed":
        data[n // 2:] = bytes(n - n // 2)
    elif how == "middle zeroed":
        data[n // 4: 3 * n // 4] = bytes(3 * n // 4 - n // 4)
    else:   # bytes flipped all over the file past the superblock
        rng = np.random.default_rng(4)
        for i in rng.integers(600, n, size=max(8, n // 50)):
            data[i] ^= 0xFF
    path.write_bytes(bytes(data))


# ------------------------------------------------------------------ 1. damaged HDF5 / MAT v7.3
@pytest.mark.parametrize("how", ["tail zeroed", "middle zeroed", "bytes flipped"])
@pytest.mark.parametrize("kind", ["h5", "mat"])
def test_damaged_hdf5_is_one_line(tmp_path, cli, how, kind):
    t, e, u = _signals()
    p = tmp_path / f"rec.{kind}"
    (write_mat73(p, t=t, u=u, y=e) if kind == "mat" else _h5(p, t=t, u=u, y=e))
    _damage(p, how)
    code, _, err = cli("identify", "--data", p, "--orders", "2/4", "--f-max", "400")
    assert code != 0 and err.count("\n") == 1 and err.startswith("nanopos: error:"), err
    assert "internal error" not in err and str(p) in err


@pytest.mark.parametrize("how", ["tail zeroed", "middle zeroed", "bytes flipped"])
@pytest.mark.parametrize("kind", ["h5", "mat", "ilc-log"])
def test_damaged_hdf5_in_ilc_update_is_one_line(tmp_path, cli, how, kind):
    import h5py

    cfg = tmp_path / "ilc.toml"
    cfg.write_text(CONFIG)
    t, e, u = _signals()
    p = tmp_path / ("it.mat" if kind == "mat" else "it.h5")
    if kind == "mat":
        write_mat73(p, t=t, e=e, u=u)
    elif kind == "h5":
        _h5(p, t=t, e=e, u=u)
    else:   # an ILC log used as the recording: its last iteration is read
        from nanopos.control.ilc.runner import LOG_FORMAT

        with h5py.File(p, "w") as f:
            f.attrs["format"] = LOG_FORMAT
            f.attrs["fs_hz"] = FS
            f.create_dataset("e", data=np.vstack([e, e]))
            f.create_dataset("u", data=np.vstack([u, u]))
    _damage(p, how)
    code, _, err = cli("ilc", "update", "--log", p, "--config", cfg, "--out", tmp_path / "next.csv")
    if code == 0:    # the damage missed everything HDF5 reads (zeroed sample data is still data)
        assert (tmp_path / "next.csv").is_file()
        return
    assert err.count("\n") == 1 and err.startswith("nanopos: error:"), err
    assert "internal error" not in err
    assert not (tmp_path / "next.csv").exists()


@pytest.mark.parametrize("exc", [KeyError("unable to determine object type"), RuntimeError("bad object header"),
                                 ValueError("Insufficient precision"), OSError("B-tree signature")])
def test_any_h5py_error_becomes_damaged_hdf5_file(tmp_path, monkeypatch, exc):
    import h5py

    p = tmp_path / "r.h5"
    _h5(p, u=np.zeros(4))

    def boom(self, fn):
        raise exc

    monkeypatch.setattr(h5py.Group, "visititems", boom)
    with pytest.raises(NanoposError, match=r"r\.h5: damaged HDF5 file \("):
        fileio._read_hdf5_numeric_here(p)      # what the time-bounded child process runs


def test_hdf5_reader_bounds_the_objects_it_visits(tmp_path, monkeypatch):
    """A damaged index that loops makes h5py visit objects forever: the reader stops with one line."""
    p = tmp_path / "r.h5"
    _h5(p, **{f"d{i}": np.zeros(2) for i in range(20)})
    monkeypatch.setattr(fileio, "MAX_HDF5_OBJECTS", 5)
    with pytest.raises(NanoposError, match="damaged HDF5 file .*objects"):
        fileio._read_hdf5_numeric_here(p)      # what the time-bounded child process runs


def test_good_hdf5_still_reads(tmp_path):
    p = tmp_path / "r.h5"
    _h5(p, u=np.arange(5.0))
    cols, attrs = fileio.read_hdf5_numeric(p, ("fs_hz",))
    np.testing.assert_array_equal(cols["u"], np.arange(5.0))
    assert attrs["fs_hz"] == FS


# ------------------------------------------------------------------ 2. montecarlo --out on a full disk
MC = """
import resource, signal, sys
resource.setrlimit(resource.RLIMIT_FSIZE, (4_000, 4_000))
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
from nanopos.cli.main import main
sys.exit(main(["flexure", "montecarlo", "mech1", "--out", "mc.h5", "--samples", "50", "--grid", "3",
               "--workers", "0"]))
"""


def test_montecarlo_out_on_a_full_disk(tmp_path):
    r = subprocess.run([sys.executable, "-c", MC], cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert r.returncode == 1, (r.returncode, r.stderr[-2000:])
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("nanopos: error:") and "mc.h5" in lines[0], r.stderr[-2000:]
    assert list(tmp_path.iterdir()) == []          # no temporary .mc.*.h5 left, no partial mc.h5


def test_guarded_file_is_shared():
    from nanopos.control.ilc import log as LOG

    assert LOG._GuardedFile is fileio.GuardedFile


# ------------------------------------------------------------------ 3. design thermal --hours
@pytest.mark.parametrize("hours", ["1e-300", "5e-324", "1e-4", "49"])
def test_thermal_hours_range(cli, hours):
    code, _, err = cli("design", "thermal", "--hours", hours, "--no-tms")
    assert one_line_error(code, err) and "--hours" in err and " h " in err, err


def test_thermal_network_refuses_sub_second_durations():
    from nanopos.thermal import tms_run

    with pytest.raises(NanoposError, match="duration must be in"):
        tms_run(False, duration=1e-300)


# ------------------------------------------------------------------ 4. model TOML, JSON null
def test_emit_json_writes_non_finite_as_null(capsys):
    from nanopos.cli.common import emit_json

    emit_json({"a": float("inf"), "b": [np.float64("nan"), 1.0], "c": np.array([np.inf, 2.0]), "d": -np.inf})
    out = capsys.readouterr().out
    assert json.loads(out) == {"a": None, "b": [None, 1.0], "c": [None, 2.0], "d": None}


def test_show_pole_at_zero(tmp_path, cli):
    p = tmp_path / "m.toml"
    p.write_text(GOOD.replace("den = [[1.0, 10.0]]", "den = [[1.0, 10.0, 0.0]]"))
    code, out, err = cli("identify", "show", p, "--json")
    assert code == 0, err
    assert json.loads(out)["dc_gain"] is None
    code, out, err = cli("identify", "show", p)
    assert code == 0, err
    assert "inf" not in out.replace("infinite", "") and "nan" not in out.lower()


def test_show_20_digit_coefficient(tmp_path, cli):
    p = tmp_path / "m.toml"
    p.write_text(GOOD.replace("den = [[1.0, 10.0]]", "den = [[1.0, 99999999999999999999]]"))
    code, _, err = cli("identify", "show", p)
    assert code == 0, err
    p.write_text(GOOD.replace("den = [[1.0, 10.0]]", "den = [[1.0, " + "9" * 400 + "]]"))
    code, _, err = cli("identify", "show", p)
    assert one_line_error(code, err) and "den must be a list of factors" in err, err


@pytest.mark.parametrize("old,new,needle", [
    ("median_rel_error = 0.01", "median_rel_error = [1.0, 2.0]", "median_rel_error must be a finite number"),
    ("rms_phase_error_deg = 1.0", "rms_phase_error_deg = inf", "rms_phase_error_deg must be a finite number"),
    ("band_hz = [1.0, 10.0]", "band_hz = []", "band_hz must be two finite"),
    ("band_hz = [1.0, 10.0]", 'band_hz = ["a", 1.0]', "band_hz must be two finite"),
    ("points = 5", "points = 2.5", "points must be a non-negative integer"),
])
@pytest.mark.parametrize("as_json", [False, True])
def test_show_refuses_bad_quality_bands(tmp_path, cli, old, new, needle, as_json):
    p = tmp_path / "m.toml"
    p.write_text(GOOD + BAND.replace(old, new))
    code, out, err = cli("identify", "show", p, *(["--json"] if as_json else []))
    assert one_line_error(code, err) and needle in err, err
    assert out == ""


def test_show_good_quality_band(tmp_path, cli):
    p = tmp_path / "m.toml"
    p.write_text(GOOD + BAND)
    code, out, err = cli("identify", "show", p, "--json")
    assert code == 0, err
    assert json.loads(out)["quality"][0]["points"] == 5


# ------------------------------------------------------------------ 5.-7. option ranges
@pytest.mark.parametrize("argv,needle", [
    (["identify", "--on-twin", "single-axis", "--period-s", "0.2", "--periods", "1", "--u-max", "5e-324"], "--u-max"),
    (["identify", "excite", "e.csv", "--u-max", "1e-300"], "--u-max"),
    (["identify", "--on-twin", "single-axis", "--period-s", "0.2", "--periods", "1", "--nmp-pair", "5e-324"],
     "--nmp-pair"),
    (["design", "proportions", "--magnet-length", "1e308"], "--magnet-length"),
    (["design", "proportions", "--max-outer-radius", "1e308"], "--max-outer-radius"),
    (["design", "proportions", "--coil-separation", "1e308"], "--coil-separation"),
    (["flexure", "zeros", "mech1", "--y-op", "8.482558098100873e+214"], "--y-op"),
    (["flexure", "modes", "mech1", "--y-op", "-2"], "--y-op"),
    (["flexure", "bode", "mech1", "--points", "50", "--y-op", "1e300"], "--y-op"),
    (["flexure", "nmp-check", "mech2", "--points", "5", "--y-max", "2.084357963209601e+170"], "--y-max"),
    (["flexure", "bode", "mech1", "--points", "50", "--thickness", "1e308"], "--thickness"),
])
def test_out_of_range_options_are_refused(tmp_path, monkeypatch, cli, argv, needle):
    monkeypatch.chdir(tmp_path)
    code, out, err = cli(*argv)
    assert one_line_error(code, err) and needle in err, err
    assert list(tmp_path.iterdir()) == []


def test_bearing_without_negative_stiffness(cli):
    code, out, err = cli("design", "bearing", "--negative-stiffness", "0", "--json")
    assert code == 0, err
    assert json.loads(out)        # valid JSON (the infinite snap-in margin is null)
    code, out, err = cli("design", "bearing", "--negative-stiffness", "0")
    assert code == 0, err
    assert "inf" not in out.lower().replace("infinite", "")
