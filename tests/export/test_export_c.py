"""Issue 14: generated C controllers compiled, driven by the twin's recorded error, and put in the loop.

Measured bounds (stated in docs/export.md), over 10^6 samples of the twin's own record:

* SS, double: **bit-identical** (0 ulp) to the command the twin's loop kernel computed (the
  kernel's controller arithmetic is strict IEEE in the generated code's order,
  :func:`nanopos.sim.engine.controller_update`); the same for both axes of the XY twin.
* SOS, double: bit-identical to :func:`scipy.signal.sosfilt` of the same sections; against the
  twin's command it differs by at most 2.6e-10 max|u|, the difference of the two realisations'
  coefficients (the twin's companion form of the expanded polynomial against sections from the
  factors), not of the arithmetic.
* Single precision: inside the derived bound of :func:`nanopos.export.numerics.sos_error_bound`.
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


def _two_tone(n):
    t = np.arange(n) / FS
    return 2e-6 * np.sin(2 * np.pi * 5 * t) + 0.5e-6 * np.sin(2 * np.pi * 37 * t)


def _exact_dac(tw):
    """The twin with its DAC passing the controller's command through unrounded and unclipped:
    its recorded u is then the loop kernel's own controller output, bit for bit."""
    tw.dac_step = 0.0
    tw.dac_limits = (-np.inf, np.inf)
    return tw


@pytest.fixture(scope="module")
def recorded():
    """The single-axis twin's controller input e = r_loop - y over 10^6 samples, and its record."""
    from nanopos.sim import SingleAxisTwin

    tw = SingleAxisTwin(seed=0)
    rec = tw.run_closed_loop(_two_tone(1_000_000))
    return rec.r_loop - rec.y, rec, tw


@pytest.fixture(scope="module")
def recorded_exact():
    """As :func:`recorded` with the DAC rounding off: (e, the twin kernel's command u) over 10^6."""
    from nanopos.sim import SingleAxisTwin

    rec = _exact_dac(SingleAxisTwin(seed=0)).run_closed_loop(_two_tone(1_000_000))
    return rec.r_loop - rec.y, rec.u


def _ulps(a, b):
    """Largest distance in units in the last place between float64 arrays (0: bit-identical)."""
    ia, ib = (np.asarray(x, np.float64).view(np.int64) for x in (a, b))
    ia = np.where(ia < 0, np.int64(-2 ** 63) - ia, ia)            # monotone integer order
    ib = np.where(ib < 0, np.int64(-2 ** 63) - ib, ib)
    return int(np.max(np.abs(ia - ib))) if ia.size else 0


@needs_cc
def test_ss_double_is_bit_identical_to_the_twin_kernel(tmp_path, recorded_exact):
    e, u_twin = recorded_exact
    src = load_sources("single-axis", 0)[0]
    real, c = _build(tmp_path, src, "ss", "double", "sa_ss_d")
    u = c.block(e)
    assert _ulps(u, u_twin) == 0                                        # measured: 0 ulp over 10^6
    assert np.array_equal(u, ss_run(real.A, real.B, real.C, real.D, e))    # the reference is the kernel's


@needs_cc
def test_sos_double_is_bit_identical_to_sosfilt_and_near_the_twin(tmp_path, recorded, recorded_exact):
    e, rec, tw = recorded
    src = load_sources("single-axis", 0)[0]
    real, c = _build(tmp_path, src, "sos", "double", "sa_sos_d")
    u = c.block(e)
    assert np.array_equal(u, sos_run(real.sos, real.gain, e))          # 0 ulp
    # the twin's recorded command is this one through the 16-bit DAC (round to nearest step)
    assert np.max(np.abs(u - rec.u)) <= 0.5 * tw.dac_step * (1 + 1e-6)
    # against the twin kernel's own (unrounded) command: the realisations' coefficients differ
    e_x, u_twin = recorded_exact
    c.reset()
    d = np.max(np.abs(c.block(e_x) - u_twin)) / np.max(np.abs(u_twin))
    assert d <= 5e-10                                                   # measured 2.6e-10


@needs_cc
def test_xy_ss_double_is_bit_identical_to_the_twin_kernel_per_axis(tmp_path):
    from nanopos.sim import XYTwin

    n = 200_000
    t = np.arange(n) / FS
    r = 1e-6 * np.column_stack([np.sin(2 * np.pi * 10 * t), np.cos(2 * np.pi * 10 * t) - 1])
    rec = _exact_dac(XYTwin(seed=0)).run_closed_loop(r)
    e = rec.r_loop - rec.y
    for j, src in enumerate(load_sources("xy")):
        _, c = _build(tmp_path, src, "ss", "double", f"xy_ss_{src.label}")
        assert _ulps(c.block(e[:, j]), rec.u[:, j]) == 0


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
    _same_tracking(form, e_in, e_c)


def _same_tracking(form, e_in, e_c):
    if form == "ss":                  # the twin's own controller arithmetic: the same loop, bit for bit
        assert np.array_equal(e_in, e_c)
    # sos: a last-bit difference of the command may flip one 16-bit DAC step and then a 5 nm
    # encoder step (measured: it does not, the errors are equal); otherwise the same
    assert np.max(np.abs(e_in - e_c)) <= 1e-8
    assert abs(np.sqrt(np.mean(e_c ** 2)) / np.sqrt(np.mean(e_in ** 2)) - 1) < 1e-3


@needs_cc
@pytest.mark.parametrize("form", ["sos", "ss"])
def test_closed_loop_xy_same_tracking_error(tmp_path, form):
    from nanopos.sim import XYTwin

    n = 1500
    t = np.arange(n) / FS
    r = 1e-6 * np.column_stack([np.sin(2 * np.pi * 10 * t), np.cos(2 * np.pi * 10 * t) - 1])
    cs = [_build(tmp_path, s, form, "double", f"xy_{form}_{s.label}")[1] for s in load_sources("xy")]
    e_in, e_c = _closed_loop(XYTwin, dict(seed=0, fidelity="linear", noise=False, on_limit="ignore"), cs, n, r)
    _same_tracking(form, e_in, e_c)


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


@needs_cc
@pytest.mark.parametrize("precision", ["double", "single"])
def test_header_exposes_the_scaling_and_the_limits(tmp_path, precision):
    import re
    import subprocess

    src = load_sources("single-axis", 0)[0]
    ex = export_c(realise(src, "sos"), tmp_path, "hdr", precision=precision, in_scale=5e-9, out_scale=3276.8,
                  saturation=(-2.0, 10.0))
    h = ex.header.read_text()
    got = {m: float.fromhex(v.rstrip("f")) for m, v in
           re.findall(r"#define HDR_(IN_SCALE|OUT_SCALE|SAT_LO|SAT_HI) \(?(-?0x[0-9a-fp.+-]+f?)\)?", h)}
    rnd = (lambda v: float(np.float32(v))) if precision == "single" else float
    assert got == {"IN_SCALE": rnd(5e-9), "OUT_SCALE": rnd(3276.8), "SAT_LO": -2.0, "SAT_HI": 10.0}
    assert "HDR_IN_SCALE =" not in ex.source.read_text()       # one definition: the .c uses the header's
    user = tmp_path / "user.c"                       # a caller converting with the header's constants
    user.write_text('#include "hdr.h"\n'
                    "hdr_real to_volts(hdr_real out) { return out / HDR_OUT_SCALE; }\n"
                    "hdr_real counts(hdr_real metres) { return metres / HDR_IN_SCALE; }\n"
                    "int in_range(hdr_real v) { return v >= HDR_SAT_LO && v <= HDR_SAT_HI; }\n")
    subprocess.run([compiler(), "-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-c", str(user), "-o",
                    str(tmp_path / "user.o")], check=True, capture_output=True, cwd=tmp_path)
    ex2 = export_c(realise(src, "sos"), tmp_path, "nosat", precision=precision)
    assert "#define NOSAT_IN_SCALE" in ex2.header.read_text()
    assert "#define NOSAT_SAT_LO" not in ex2.header.read_text()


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


def test_a_shaped_controller_file_is_exported_at_its_design_rate(tmp_path):
    """`control shape` records [design] loop_rate_hz, which the export did not read: a 5 kHz design was
    discretised at 10 kHz; a z-domain one is refused at another rate."""
    from nanopos.errors import NanoposError

    c = tmp_path / "c.toml"
    c.write_text('[controller]\nkind = "tf"\ndomain = "s"\ngain = 4.9e4\nnum = [[1.0, 75.4]]\nden = [[1.0, 0.0]]\n'
                 'unit = "V/m"\nsource = "nanopos control shape"\n[design]\nloop_rate_hz = 5000.0\n')
    assert load_sources(str(c))[0].fs_hz == 5000.0
    assert load_sources(str(c), fs_hz=8000.0)[0].fs_hz == 8000.0          # an s-domain design: any rate
    c.write_text(c.read_text().replace('domain = "s"', 'domain = "z"').replace("[[1.0, 75.4]]", "[[1.0, -0.9]]")
                 .replace("[[1.0, 0.0]]", "[[1.0, -1.0]]"))
    assert load_sources(str(c))[0].fs_hz == 5000.0
    with pytest.raises(NanoposError, match="designed at 5000 Hz .* cannot run at the loop rate 10000 Hz"):
        load_sources(str(c), fs_hz=10_000.0)
