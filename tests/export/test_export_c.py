"""Issue 14: generated C controllers compiled, driven by the twin's recorded error, and put in the loop.

Measured bounds (stated in docs/export.md): SOS double is bit-identical (0 ulp) to
scipy.signal.sosfilt of the same sections over 10^6 twin samples; the twin's state space in
C double is bit-identical to a strict IEEE evaluation and within 1e-10 max|u| of the twin's
numba kernel (which reorders and fuses multiply-adds); single precision stays inside the
derived bound of :func:`nanopos.export.numerics.sos_error_bound`.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from nanopos.errors import NanoposError
from nanopos.export import check, export_c, load_sources, realise
from nanopos.export.numerics import sos_error_bound
from nanopos.export.realise import Source
from nanopos.export.reference import run_with_limits, sos_run, ss_run

sys.path.insert(0, str(Path(__file__).parent))
from cbuild import Compiled, compiler  # noqa: E402

needs_cc = pytest.mark.skipif(compiler() is None, reason="no C compiler (cc) on PATH: cannot compile the generated code")
FS = 10_000.0


def _build(tmp_path, src, form, precision, name, **kw):
    real = realise(src, form)
    ex = export_c(real, tmp_path, name, precision=precision, form=form, **kw)
    return real, Compiled(ex.source, name, precision, real.n_states, tmp_path)


@pytest.fixture(scope="module")
def recorded():
    """The single-axis twin's controller input e = r_loop - y over 10^6 samples, and its record."""
    from nanopos.sim import SingleAxisTwin

    t = np.arange(1_000_000) / FS
    r = 2e-6 * np.sin(2 * np.pi * 5 * t) + 0.5e-6 * np.sin(2 * np.pi * 37 * t)
    tw = SingleAxisTwin(seed=0)
    rec = tw.run_closed_loop(r)
    return rec.r_loop - rec.y, rec, tw


@needs_cc
def test_sos_double_is_bit_identical_over_a_million_twin_samples(tmp_path, recorded):
    e, rec, tw = recorded
    src = load_sources("single-axis", 0)[0]
    real, c = _build(tmp_path, src, "sos", "double", "sa_sos_d")
    u = c.block(e)
    assert np.array_equal(u, sos_run(real.sos, real.gain, e))          # 0 ulp
    ss = realise(src, "ss")
    u_twin = ss_run(ss.A, ss.B, ss.C, ss.D, e)                          # the twin's kernel arithmetic
    assert np.max(np.abs(u - u_twin)) <= 1e-9 * np.max(np.abs(u_twin))   # measured 2.6e-10
    # the twin's recorded command is this one through the 16-bit DAC (round to nearest step)
    assert np.max(np.abs(u - rec.u)) <= 0.5 * tw.dac_step * (1 + 1e-6)


@needs_cc
def test_ss_double_matches_strict_ieee_and_the_twin_kernel(tmp_path, recorded):
    e = recorded[0][:20_000]
    src = load_sources("single-axis", 0)[0]
    real, c = _build(tmp_path, src, "ss", "double", "sa_ss_d")
    u = c.block(e)
    A, B, C, D = real.A, real.B[:, 0], real.C[0], real.D[0, 0]
    x, strict = np.zeros(A.shape[0]), np.empty_like(e)
    for k, ek in enumerate(e.tolist()):                # strict IEEE, left-to-right, the C order
        s = 0.0
        for j in range(x.size):
            s += C[j] * x[j]
        strict[k] = s + D * ek
        x = np.array([sum((A[j, i] * x[i] for i in range(x.size)), 0.0) + B[j] * ek for j in range(x.size)])
    assert np.array_equal(u, strict)
    u_twin = ss_run(real.A, real.B, real.C, real.D, e)
    assert np.max(np.abs(u - u_twin)) <= 1e-10 * np.max(np.abs(u_twin))  # measured 1.3e-11 (10^6 samples)


@needs_cc
def test_single_precision_within_the_derived_bound(tmp_path, recorded):
    e = recorded[0][:100_000]
    src = load_sources("single-axis", 0)[0]
    real, c = _build(tmp_path, src, "sos", "single", "sa_sos_s")
    u = c.block(e).astype(float)
    err = np.max(np.abs(u - sos_run(real.sos, real.gain, e)))
    b = sos_error_bound(real, e, "single")
    assert err <= b["bound"]
    assert err > 0                                    # it is single precision


def _closed_loop(twin_cls, kw, compiled, n, r):
    """The twin with compiled controllers in the loop: peek at y_k, step C, apply u_k (noise off)."""
    builtin = twin_cls(**kw)
    rec = builtin.run_closed_loop(r)
    tw = twin_cls(**kw)
    rl = rec.r_loop.reshape(n, -1)
    y = np.empty_like(rl)
    for k in range(n):
        st = tw.get_state()
        y[k] = np.atleast_1d(tw.run_open_loop(np.zeros_like(rec.u[k:k + 1])))[0]
        tw.set_state(st)
        u = np.array([c.step(rl[k, j] - y[k, j]) for j, c in enumerate(compiled)])
        tw.run_open_loop(u.reshape(1, -1) if len(compiled) > 1 else u)
    return rec.error.reshape(n, -1), rec.r.reshape(n, -1) - y


@needs_cc
@pytest.mark.parametrize("form", ["sos", "ss"])
def test_closed_loop_single_axis_same_tracking_error(tmp_path, form):
    from nanopos.sim import SingleAxisTwin

    n = 3000
    r = 1e-6 * np.sin(2 * np.pi * 20 * np.arange(n) / FS)
    src = load_sources("single-axis", 0)[0]
    _, c = _build(tmp_path, src, form, "double", f"cl_{form}")
    e_in, e_c = _closed_loop(SingleAxisTwin, dict(seed=0, noise=False, on_limit="ignore"), [c], n, r)
    # a last-bit difference may flip one 5 nm encoder step; the tracking error is otherwise the same
    assert np.max(np.abs(e_in - e_c)) <= 1e-8
    assert abs(np.sqrt(np.mean(e_c ** 2)) / np.sqrt(np.mean(e_in ** 2)) - 1) < 1e-3


@needs_cc
def test_closed_loop_xy_same_tracking_error(tmp_path):
    from nanopos.sim import XYTwin

    n = 1500
    t = np.arange(n) / FS
    r = 1e-6 * np.column_stack([np.sin(2 * np.pi * 10 * t), np.cos(2 * np.pi * 10 * t) - 1])
    cs = [_build(tmp_path, s, "sos", "double", f"xy_{s.label}")[1] for s in load_sources("xy")]
    e_in, e_c = _closed_loop(XYTwin, dict(seed=0, fidelity="linear", noise=False, on_limit="ignore"), cs, n, r)
    assert np.max(np.abs(e_in - e_c)) <= 1e-8
    assert abs(np.sqrt(np.mean(e_c ** 2)) / np.sqrt(np.mean(e_in ** 2)) - 1) < 1e-3


@needs_cc
@pytest.mark.parametrize("form", ["sos", "ss"])
def test_saturation_antiwindup_scaling_and_ilc_playback(tmp_path, form):
    src = load_sources("single-axis", 0)[0]
    table = np.array([1e-9, -2e-9, 3e-9, 4e-9, 0.0])
    q, dac = 5e-9, 3276.8
    real, c = _build(tmp_path, src, form, "double", f"lim_{form}", saturation=0.5, in_scale=q, out_scale=dac,
                     ilc_table=table)
    e = np.concatenate([np.full(300, 4e-6), np.full(300, -1e-6), np.zeros(200)])   # drives into the limit
    u = c.block(e / q) / dac
    ref = run_with_limits(real, e, -0.5, 0.5, real.integrator_sign())
    assert np.max(np.abs(u - ref)) <= 1e-9 and np.max(np.abs(u)) <= 0.5 + 1e-12
    assert np.max(np.abs(ref - np.clip(sos_run(*_sos(src), e), -0.5, 0.5))) > 0.1    # the clamp acted
    c.reset()
    got = [c.ilc_next() * q for _ in range(2 * table.size + 1)]
    assert np.allclose(got, np.concatenate([table, table, table[:1]]), rtol=1e-15, atol=0)


def _sos(src):
    r = realise(src, "sos")
    return r.sos, r.gain


def test_expanded_polynomial_direct_form_is_refused():
    from nanopos.system import load_system

    s = load_system("xy")
    gyy = Source(s.axes[1].plant, s.rate_hz, "Eq. (5.2) expanded")
    with pytest.raises(NanoposError, match="moves by"):
        check(realise(gyy, "tf"), "double")
    with pytest.raises(NanoposError, match="unstable"):
        check(realise(gyy, "tf"), "single")
    cyy = load_sources("xy", 0)[0]
    with pytest.raises(NanoposError, match="unstable"):         # Eq. (5.3) expanded, float32 integrator
        check(realise(cyy, "tf"), "single")
    assert check(realise(gyy, "sos"), "single")["ok"]           # the factored sections are fine
    assert check(realise(cyy, "sos"), "single")["max_pole_radius"] == 1.0


def test_cli_writes_refuses_and_labels(tmp_path):
    from nanopos import __version__
    from nanopos.cli.main import main

    out = tmp_path / "rig"
    assert main(["export", "c", "--controller", "single-axis", "--out", str(out)]) == 0
    text = (out / "nanopos_single_axis_x.c").read_text()
    for word in (f"nanopos {__version__}", "Eq. (3.2)", "10000 Hz", "Precision    : double", "Form         : sos"):
        assert word in text
    assert (out / "nanopos_single_axis_ff.h").exists()                    # F(s) of Eq. (3.4)
    assert main(["export", "c", "--controller", "single-axis", "--out", str(out)]) == 1     # no overwrite
    assert main(["export", "c", "--controller", "single-axis", "--out", str(out), "--force"]) == 0
    assert main(["export", "c", "--controller", "xy", "--out", str(out), "--form", "ss",
                 "--precision", "single"]) == 1                            # refused: unstable after rounding
    assert not (out / "nanopos_xy_x.c").exists()


def test_cli_controller_file_and_ilc_csv(tmp_path, capsys):
    from nanopos.cli.main import main

    ctrl = tmp_path / "c.toml"
    ctrl.write_text('[controller]\nkind = "tf"\ngain = 2.6e8\nnum = [[1.0, 100.0], [1.0, 100.0]]\n'
                    'den = [[1.0, 0.0], [1.0, 2000.0], [1.0, 3000.0]]\n')
    ilc = tmp_path / "u.csv"
    ilc.write_text("# fs_hz = 10000\n# nanopos ILC input\nt_s,u_m\n0,1e-9\n0.0001,2e-9\n")
    assert main(["export", "c", "--controller", str(ctrl), "--out", str(tmp_path / "o"), "--ilc-table", str(ilc),
                 "--json"]) == 0
    assert '"ok": true' in capsys.readouterr().out
    assert "_ilc[2]" in (tmp_path / "o" / "nanopos_c.c").read_text()
    ilc.write_text("# fs_hz = 5000\nt_s,u_m\n0,1e-9\n")
    assert main(["export", "c", "--controller", str(ctrl), "--out", str(tmp_path / "p"), "--ilc-table", str(ilc)]) == 1
    assert "learned at 5000 Hz" in capsys.readouterr().err
