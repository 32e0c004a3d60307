"""Offline update I/O (CSV, MAT, HDF5) with refusal of bad logs; band-limited triangle design."""

import numpy as np
import pytest
import scipy.io

from nanopos.control.ilc import io as IO
from nanopos.control.ilc import update as U
from nanopos.control.ilc import filters as F
from nanopos.control.ilc import waveforms as W
from nanopos.errors import NanoposError

FS = 10_000.0
N = 1000


@pytest.fixture
def config(tmp_path):
    p = tmp_path / "ilc.toml"
    p.write_text('fs_hz = 10000.0\nn_samples = 1000\nlaw = "classical"\n[learning]\nkind = "phase-lead"\n'
                 'gain = 0.5\nlead_samples = 6\n[robustness]\nkind = "butterworth"\norder = 7\ncutoff_hz = 400.0\n')
    return IO.load_config(p)


def _signals():
    rng = np.random.default_rng(0)
    return rng.normal(size=N) * 1e-6, rng.normal(size=N) * 1e-7


def _write_csv(path, e, u, fs=FS, nan=False):
    t = np.arange(e.size) / fs
    if nan:
        e = e.copy()
        e[5] = np.nan
    np.savetxt(path, np.column_stack([t, e, u]), delimiter=",", header="t,e,u", comments="")


def test_csv_update_matches_law(tmp_path, config):
    e, u = _signals()
    p = tmp_path / "trial.csv"
    _write_csv(p, e, u)
    rec = IO.read_recorded_iteration(p, config)
    assert rec.fs_hz == pytest.approx(FS)
    un = IO.next_input(rec, config)
    law = U.ClassicalIlc(F.phase_lead(0.5, 6, FS), F.butterworth_q(7, 400.0, FS))
    np.testing.assert_allclose(un, law.update([u], [e]), atol=1e-18)
    out = IO.write_input_csv(tmp_path / "u_next.csv", un, FS)
    back = np.loadtxt(out, delimiter=",", comments="#", skiprows=3)
    np.testing.assert_allclose(back[:, 1], un, rtol=1e-10)
    with pytest.raises(NanoposError, match="--force"):
        IO.write_input_csv(out, un, FS)


@pytest.mark.parametrize("problem,match", [("length", "n_samples"), ("nan", "NaN"), ("rate", "Hz")])
def test_bad_csv_logs_are_refused(tmp_path, config, problem, match):
    e, u = _signals()
    p = tmp_path / "bad.csv"
    if problem == "length":
        _write_csv(p, e[:-1], u[:-1])
    elif problem == "nan":
        _write_csv(p, e, u, nan=True)
    else:
        _write_csv(p, e, u, fs=5000.0)
    with pytest.raises(NanoposError, match=match):
        IO.read_recorded_iteration(p, config)


@pytest.mark.parametrize("body, match", [
    ("t,e,u\n0,1e-6,0\n1e-4,2e-6\n", r"data row 2 has 2 fields, the header has 3 \(line 3\)"),
    ("# note\nt,e,u\n0,1e-6,0\n\n1e-4,abc,0\n", r"non-numeric value in data row 2, column 2 \('e'\): 'abc' \(line 5\)"),
    ("t,e,u\n0,,0\n", r"data row 1, column 2 \('e'\): ''"),
    ("t,e,u\n", "at least one data row"),
    ("# fs_hz = fast\nt,e,u\n0,0,0\n", "bad '# fs_hz = ...' comment"),
])
def test_csv_reader_names_the_bad_row_and_column(tmp_path, config, body, match):
    """The CSV is read by numpy.loadtxt; a row it cannot read is named (data row, column, file line)."""
    p = tmp_path / "bad.csv"
    p.write_text(body)
    with pytest.raises(NanoposError, match=match):
        IO.read_recorded_iteration(p, config)


def test_csv_reader_comments_blank_lines_and_quotes(tmp_path, config):
    e, u = _signals()
    lines = ["# fs_hz = 10000", "t,e,u"] + [f"{k / FS!r}, {float(a)!r} ,\"{float(b)!r}\"" for k, (a, b) in enumerate(zip(e, u))]
    lines.insert(5, "")
    lines.insert(9, "# a comment between rows")
    lines[12] += "   # and one after a row"
    p = tmp_path / "trial.csv"
    p.write_text("\n".join(lines) + "\n")
    rec = IO.read_recorded_iteration(p, config)
    np.testing.assert_array_equal(rec.error, e)
    np.testing.assert_array_equal(rec.ilc_input, u)
    assert rec.fs_hz == pytest.approx(FS)


def test_mat_flat_and_dspace_struct(tmp_path, config):
    e, u = _signals()
    p = tmp_path / "flat.mat"
    scipy.io.savemat(p, {"error": e, "ilc_input": u, "fs_hz": FS})
    rec = IO.read_recorded_iteration(p, config)
    np.testing.assert_allclose(rec.error, e)
    p2 = tmp_path / "dspace.mat"
    Y = np.zeros((2,), dtype=[("Name", object), ("Data", object)])
    Y[0] = ("Model Root/ILC/e", e)
    Y[1] = ("Model Root/ILC/u", u)
    X = np.zeros((1,), dtype=[("Data", object)])
    X[0] = (np.arange(N) / FS,)
    scipy.io.savemat(p2, {"trial": {"X": X, "Y": Y}})
    rec2 = IO.read_recorded_iteration(p2, config)
    np.testing.assert_allclose(rec2.ilc_input, u)
    assert rec2.fs_hz == pytest.approx(FS)
    p3 = tmp_path / "wrong.mat"
    scipy.io.savemat(p3, {"e": e, "u": u, "fs": 20000.0})
    with pytest.raises(NanoposError, match="20000"):
        IO.read_recorded_iteration(p3, config)


def test_h5_log_and_bad_files(tmp_path, config):
    from nanopos.control.ilc import rig as R
    from nanopos.control.ilc.runner import IlcRun

    rig = R.LinearLoopRig.single_axis(noise_rms=0.0)
    r = 1e-4 * np.sin(2 * np.pi * 10 * np.arange(N) / FS)
    p = tmp_path / "run.h5"
    IlcRun(rig, config.build_law(), r, 2, log=p).run()
    rec = IO.read_recorded_iteration(p, config)
    assert rec.error.shape == (N,)
    junk = tmp_path / "junk.h5"
    junk.write_text("not hdf5")
    with pytest.raises(NanoposError, match="HDF5"):
        IO.read_recorded_iteration(junk, config)
    with pytest.raises(NanoposError, match="unsupported"):
        IO.read_recorded_iteration(tmp_path / "ilc.toml", config)


def test_config_errors(tmp_path):
    p = tmp_path / "c.toml"
    p.write_text("fs_hz = 10000.0\nn_samples = 100\nlaww = 'classical'\n")
    with pytest.raises(NanoposError, match="unknown key"):
        IO.load_config(p)
    p.write_text("fs_hz = 10000.0\nn_samples = 100\n[learning]\nkind = 'magic'\n")
    with pytest.raises(NanoposError, match="learning.kind"):
        IO.load_config(p)


def test_band_limited_triangle_design():
    tri = W.band_limited_triangle(2.0, 2e-3, speed=32e-3, amplitude=None, fs=FS)
    x = tri.x
    n = x.size
    t = np.arange(n) / FS
    k = np.arange(n)
    tt = np.where(k > n // 2, t - n / FS, t)
    rising = np.abs(32e-3 * tt) <= 2e-3 * (1 + 1e-12)        # the imposed linear region
    np.testing.assert_allclose(x[rising], 32e-3 * tt[rising], atol=1e-12)    # exactly linear at 32 mm/s
    np.testing.assert_allclose(x[: n // 2], -x[n // 2:], atol=1e-15)           # half-wave symmetric
    assert abs(W.linear_region_speed(x, FS, 2e-3) - 32e-3) < 1e-9
    # far less power beyond the 3rd harmonic than the ideal triangle (Σ_{k>=5} k^-4 / Σ k^-4 = 0.23 %)
    ks = np.arange(1, 2001, 2)
    ideal = np.sum(ks[ks >= 5] ** -4.0) / np.sum(ks ** -4.0)
    assert tri.high_harmonic_fraction < 1e-2 * ideal
    assert np.max(np.abs(np.diff(x, 2))) < 2e-8              # smooth: no jump where the linear region ends
    assert tri.peak < 4e-3                                   # 32 mm/s with ±2 mm linear does not reach 4 mm
    tri4 = W.band_limited_triangle(2.0, 2e-3, speed=None, amplitude=4e-3, fs=FS)
    assert abs(tri4.peak - 4e-3) < 1e-9
    assert tri4.high_harmonic_fraction <= W.band_limited_triangle(2.0, 2e-3, 32e-3, 4e-3, FS).high_harmonic_fraction


def test_circle_contour_error_is_sampled_at_the_rigs_rate():
    """circle_rms_radial_error used the module's 10 kHz for every rig (a 5 kHz rig got twice the samples)."""
    from nanopos.control.ilc import experiments as X
    from nanopos.control.ilc.rig import LinearLoopRig, MultiAxisRig

    rms = {}
    for fs in (5_000.0, 10_000.0):
        rig = MultiAxisRig([LinearLoopRig.xy_axis(noise_rms=0.0, fs=fs) for _ in range(2)])
        rms[fs], ref, y, hist = X.circle_rms_radial_error(rig, 2e-3, 10.0, warmup_s=0.2)
        assert ref.shape == y.shape == (int(fs / 10.0), 2) and hist is None
        np.testing.assert_allclose(np.hypot(ref[:, 0], ref[:, 1]), 1e-3, rtol=1e-12)
    # the same loop sampled twice as fast: the same contour error (1.021e-4 m at both rates, 0.2 % apart)
    assert rms[5_000.0] == pytest.approx(rms[10_000.0], rel=0.01)
