"""Loop-shaping design (issue 12, item 3): blocks, controller files, tuning checked on the sampled loop."""

import math

import control
import numpy as np
import pytest

from nanopos.control import analysis as an
from nanopos.control import frf_loop as fl
from nanopos.control import shaping as sh
from nanopos.errors import NanoposError
from nanopos.plant import linear
from nanopos.plant.compose import lti

FS = 10_000.0
W = 2 * np.pi


def _at(tf, f_hz):
    return complex(an.freqresp(tf, f_hz))


# --------------------------------------------------------------------------- blocks
@pytest.mark.parametrize("phase", [10.0, 45.0, 70.0, -30.0])
def test_lead_phase_and_unit_gain_at_its_centre(phase):
    a = sh.lead_ratio(phase)
    h = _at(sh.lead(240.0, a), 240.0)
    assert abs(h) == pytest.approx(1.0, rel=1e-12)
    assert math.degrees(np.angle(h)) == pytest.approx(phase, abs=1e-9)
    assert math.degrees(math.asin((a - 1) / (a + 1))) == pytest.approx(phase, abs=1e-9)
    if phase > 0:  # the phase peaks at the centre
        assert np.argmax([np.angle(_at(sh.lead(240.0, a), f)) for f in np.geomspace(24, 2400, 201)]) == 100


@pytest.mark.parametrize("phase, x", [(40.0, 1.0), (40.0, 0.7), (60.0, 1.4), (-20.0, 1.2)])
def test_lead_ratio_off_centre_gives_the_phase_there(phase, x):
    a = sh.lead_ratio_off_centre(phase, x)
    assert math.degrees(np.angle(_at(sh.lead(100.0, a), 100.0 * x))) == pytest.approx(phase, abs=1e-9)


def test_building_blocks_values():
    assert abs(_at(sh.integrator(50.0), 50.0)) == pytest.approx(1.0)
    assert math.degrees(np.angle(_at(sh.integrator(50.0), 3.0))) == pytest.approx(-90.0)
    wi = sh.weak_integrator(20.0)
    assert abs(_at(wi, 20.0)) == pytest.approx(math.sqrt(2)) and abs(_at(wi, 2e4)) == pytest.approx(1.0, rel=1e-6)
    lg = sh.lag(10.0, 5.0)
    assert abs(_at(lg, 1e-4)) == pytest.approx(5.0, rel=1e-6) and abs(_at(lg, 1e6)) == pytest.approx(1.0, rel=1e-6)
    n = sh.notch(300.0, -40.0, 0.2)
    assert 20 * np.log10(abs(_at(n, 300.0))) == pytest.approx(-40.0, abs=1e-9)
    assert abs(_at(n, 3.0)) == pytest.approx(1.0, rel=1e-4) and abs(_at(n, 3e4)) == pytest.approx(1.0, rel=1e-4)
    # a deep notch is 3 dB down at f (1 ± width/2) to first order
    edges = an.level_crossings_hz(n, -3.0103, np.geomspace(200, 450, 20001))
    assert (edges[1] - edges[0]) / 300.0 == pytest.approx(0.2, rel=0.02)
    sk = sh.skewed_notch(300.0, 400.0, 0.01, 0.3)
    assert abs(_at(sk, 1e-3)) == pytest.approx(1.0) and abs(_at(sk, 1e7)) == pytest.approx((400 / 300) ** 2, rel=1e-6)
    assert abs(_at(sk, 300.0)) < 0.05
    assert 20 * np.log10(abs(_at(sh.lowpass1(100.0), 100.0))) == pytest.approx(-3.0103, abs=1e-3)
    lp2 = sh.lowpass2(100.0, 0.5)
    assert abs(_at(lp2, 100.0)) == pytest.approx(1.0) and math.degrees(np.angle(_at(lp2, 100.0))) == pytest.approx(-90)
    s = 1j * W * 37.0
    assert _at(sh.pid(2.0, 30.0, 0.01, 500.0), 37.0) == pytest.approx(2.0 + 30.0 / s + 0.01 * s / (1 + s / (W * 500)))
    assert _at(sh.gain(-3.0), 1.0) == pytest.approx(-3.0)


@pytest.mark.parametrize("call, match", [
    (lambda: sh.lead(-1.0, 3.0), "lead centre frequency must be a positive"),
    (lambda: sh.lead(100.0, 0.0), "lead ratio must be a positive"),
    (lambda: sh.notch(100.0, 3.0), "notch depth must be a negative"),
    (lambda: sh.notch(100.0, -20.0, 5.0), r"notch width must be a relative bandwidth in \(0, 2\]"),
    (lambda: sh.skewed_notch(100.0, 120.0, 0.1, 0.0), "zeta_pole must be > 0"),
    (lambda: sh.lowpass2(100.0, 0.0), "damping ratio"),
    (lambda: sh.pid(0.0), "at least one non-zero gain"),
    (lambda: sh.pid(1.0, kd=1.0), "derivative filter frequency"),
    (lambda: sh.lead_ratio(95.0), r"lead phase must be in \(-90, 90\)"),
    (lambda: sh.Block.make("pi", f_hz=1.0), "unknown block kind 'pi'"),
    (lambda: sh.Block.make("lead", f_hz=1.0), "block lead"),
])
def test_bad_block_parameters(call, match):
    with pytest.raises(NanoposError, match=match):
        call()


# --------------------------------------------------------------------------- controller
def _controller():
    return sh.Controller((sh.Block.make("weak_integrator", f_hz=40.0), sh.Block.make("lead", f_hz=220.0, ratio=9.0),
                          sh.Block.make("notch", f_hz=900.0, depth_db=-30.0, width=0.3),
                          sh.Block.make("lowpass2", f_hz=1500.0, zeta=0.7)), 3.0e5)


def test_controller_forms_agree():
    C = _controller()
    f = np.geomspace(1, 4900, 300)
    ref = an.freqresp(C.tf(), f)
    np.testing.assert_allclose(C.response(f), ref, rtol=1e-9)
    np.testing.assert_allclose(an.freqresp(C.ss(), f), ref, rtol=1e-9)
    z, p, k = C.zpk()
    np.testing.assert_allclose(an.freqresp(control.zpk(z, p, k), f), ref, rtol=1e-9)
    Cd = control.sample_system(C.ss(), 1 / FS, "tustin")
    np.testing.assert_allclose(C.response(f, FS), an.freqresp(Cd, f), rtol=1e-8)
    assert "lead(f_hz=220, ratio=9)" in C.describe()


@pytest.mark.parametrize("domain", ["s", "z"])
def test_controller_file_round_trip_through_the_system_loader(tmp_path, domain):
    C = _controller()
    spec = sh.controller_spec(C, domain, FS)
    p = sh.write_controller_file(tmp_path / "c.toml", spec, {"target_crossover_hz": 240.0, "met": True,
                                                             "achieved": {"phase_margin_deg": 43.0},
                                                             "blocks": [b.as_dict() for b in C.blocks]})
    back = sh.read_controller_file(p)
    assert (back.kind, back.domain, back.unit) == ("tf", domain, "V/m")
    f = np.geomspace(1, 4900, 200)
    np.testing.assert_allclose(an.freqresp(lti(back, 1 / FS), f), C.response(f, FS if domain == "z" else None),
                               rtol=1e-8)
    import tomllib

    design = tomllib.loads(p.read_text())["design"]
    assert design["blocks"][1] == {"kind": "lead", "f_hz": 220.0, "ratio": 9.0}
    with pytest.raises(NanoposError, match="exists"):
        sh.write_controller_file(p, spec)


@pytest.mark.parametrize("text, match", [
    ("[design]\nx = 1\n", r"needs a \[controller\] table"),
    ("[controller]\nkind = 'tf'\nnum = [[1.0]]\nden = [[1.0, 1.0]]\n[other]\n", r"unknown table\(s\) other"),
    ("[controller]\nkind = 'tf'\nnum = [[1.0]]\nden = [[1.0, 1.0]]\nzeta = 1\n", r"unknown key\(s\) zeta"),
    ("[controller]\nkind = 'pid'\n", "kind must be one of tf, zpk, ss, model"),
    ("[controller]\nkind = 'tf'\nnum = [[1.0]]\n", "needs den"),
    ("[controller\n", "not valid TOML"),
])
def test_bad_controller_files(tmp_path, text, match):
    p = tmp_path / "c.toml"
    p.write_text(text)
    with pytest.raises(NanoposError, match=match) as exc:
        sh.read_controller_file(p)
    assert "\n" not in str(exc.value)


# --------------------------------------------------------------------------- tuning
def _check_on_sampled_loop(P, res, fc, pm, delay=0, gm=None):
    """Independent check: analysis.sampled_loop + loop_margins and python-control."""
    L = an.sampled_loop(P, res.controller.ss(), FS, "tustin", delay)
    m = an.loop_margins(L)
    assert m.closed_loop_stable
    assert m.phase_margin_deg == pytest.approx(pm, abs=sh.PM_TOL_DEG)
    assert any(abs(x / fc - 1) < 0.01 for x in m.gain_crossovers_hz)
    if gm is not None:
        assert abs(m.gain_margin_db) >= gm - 0.05
    f = an.default_grid(L)  # python-control's margins on accurate response data of the same loop
    gm_pc, pm_pc, sm, wpc, wgc, wms = control.stability_margins(control.frd(an.freqresp(L, f), W * f))
    assert pm_pc == pytest.approx(m.phase_margin_deg, abs=0.05)
    assert 20 * np.log10(gm_pc) == pytest.approx(m.gain_margin_db, abs=0.05)
    return m


@pytest.mark.parametrize("delay", [0, 1])
def test_shape_single_axis_model_meets_its_targets_on_the_sampled_loop(delay):
    P = linear.single_axis_plant()
    res = sh.shape(P, 240.0, 43.0, fs_hz=FS, delay_samples=delay, min_gain_margin_db=9.0)
    assert res.met, res.violations
    m = _check_on_sampled_loop(P, res, 240.0, 43.0, delay, 9.0)
    assert res.achieved["phase_margin_deg"] == pytest.approx(m.phase_margin_deg, abs=1e-6)
    assert res.achieved["s_peak_db"] <= sh.DEFAULT_MAX_S_PEAK_DB + 0.05
    assert res.achieved["closed_loop_stable"] is True
    assert any(b.kind == "lead" for b in res.controller.blocks)


def test_shape_xy_model_with_a_notch_and_limits():
    P = linear.xy_plant()
    res = sh.shape(P, 70.0, 37.0, fs_hz=FS, notches=[(337.0, -20.0, 0.3)], max_hf_gain_db=20.0)
    assert res.met, res.violations
    assert res.controller.blocks[1] == sh.Block.make("notch", f_hz=337.0, depth_db=-20.0, width=0.3)
    _check_on_sampled_loop(P, res, 70.0, 37.0)
    assert res.achieved["hf_gain_db"] <= 20.05


def test_shape_continuous_design_without_a_loop_rate():
    P = control.tf([1.0], [0.1, 2.0, 4.0e4])  # mass-spring, 100 Hz resonance
    res = sh.shape(P, 300.0, 45.0, min_gain_margin_db=6.0)
    assert res.met, res.violations
    L = P * res.controller.tf()
    gm, pm, sm, wpc, wgc, wms = control.stability_margins(L)
    assert pm == pytest.approx(45.0, abs=0.5) and wgc / W == pytest.approx(300.0, rel=0.01)
    assert res.achieved["phase_margin_deg"] == pytest.approx(pm, abs=0.05)


def test_shape_reports_what_it_cannot_meet():
    P = linear.single_axis_plant()
    res = sh.shape(P, 240.0, 43.0, fs_hz=FS, max_s_peak_db=1.0, max_hf_gain_db=0.0)
    assert not res.met
    assert any("|S| peak" in v for v in res.violations)
    assert any("high-frequency gain" in v for v in res.violations)
    assert res.achieved["phase_margin_deg"] == pytest.approx(43.0, abs=0.5)


@pytest.mark.parametrize("kw, match", [
    ({"crossover_hz": -1.0}, "crossover must be a positive"),
    ({"phase_margin_deg": 95.0}, r"phase margin must be in \(0, 90\)"),
    ({"crossover_hz": 4600.0}, "below 0.45 x the loop rate"),
    ({"delay_samples": -1}, "delay must be >= 0"),
    ({"min_gain_margin_db": -3.0}, "gain margin must be a positive"),
    ({"notches": [(100.0, 5.0)]}, "notch depth must be a negative"),
])
def test_shape_refuses_bad_targets(kw, match):
    args = {"crossover_hz": 240.0, "phase_margin_deg": 43.0, **kw}
    with pytest.raises(NanoposError, match=match):
        sh.shape(linear.single_axis_plant(), args.pop("crossover_hz"), args.pop("phase_margin_deg"), fs_hz=FS, **args)


def test_shape_on_frf_needs_the_crossover_inside_the_data():
    P = linear.single_axis_plant()
    f = np.geomspace(1, 200, 500)
    Pd = control.sample_system(an.conditioned_ss(P), 1 / FS, "zoh")
    with pytest.raises(NanoposError, match="inside the FRF's band"):
        sh.shape(fl.FrfData(fl.FRF(f, an.freqresp(Pd, f)), FS), 240.0, 43.0)


# --------------------------------------------------------------------------- on the twin's measured FRF
@pytest.fixture(scope="module")
def twin_frf():
    """The single-axis twin's FRF from a periodic chirp, 1-3900 Hz (as `nanopos identify --on-twin` measures it)."""
    from nanopos.identify import experiment as ex
    from nanopos.identify.frf import periodic_estimate
    from nanopos.sim import identification as ti

    setup = ex.twin_setup("single-axis")
    rig, fs = ti.open_loop_rig("single-axis", 0)
    d = ex.ChirpDesign(f_min=1.0, f_max=3900.0, period_s=1.0, n_periods=3, u_max=setup["u_max"])
    u1, u = ex.chirp_excitation(d, fs, lambda f: np.abs(setup["prior"](2j * np.pi * np.asarray(f))))
    frf = periodic_estimate(u, rig(u), fs, u1.size, d.n_skip).band(d.f_min, d.f_max)
    return fl.FrfData(frf, fs, d.n_periods)


def test_shape_on_the_twin_frf_and_run_it_on_the_twin(twin_frf, tmp_path):
    from nanopos.sim.twin import SingleAxisTwin

    res = sh.shape(twin_frf, 240.0, 43.0, min_gain_margin_db=9.0)
    assert res.met, res.violations
    assert res.plant_kind == "frf" and res.fs_hz == FS
    a = res.achieved
    assert a["phase_margin_deg"] == pytest.approx(43.0, abs=0.5) and a["gain_margin_db"] >= 9.0
    assert a["closed_loop_stable"] is True
    lo, hi = a["confidence"]["phase_margin_deg"]
    assert lo < a["phase_margin_deg"] < hi
    # the same controller on the fitted model of Eq. (3.1) keeps its margins within a few dB/deg
    m = an.loop_margins(an.sampled_loop(linear.single_axis_plant(), res.controller.ss(), FS))
    assert m.closed_loop_stable and abs(m.phase_margin_deg - 43.0) < 5.0
    # written, read back and run in closed loop on the twin (full fidelity): it tracks
    p = sh.write_controller_file(tmp_path / "c.toml", sh.controller_spec(res.controller), sh.design_table(res))
    C = lti(sh.read_controller_file(p), 1 / FS, "tf")
    t = np.arange(20_000) / FS
    r = 1e-4 * np.sin(2 * np.pi * 5.0 * t)
    rec = SingleAxisTwin(seed=0, controller=C).run_closed_loop(r)
    e = (rec.y - r)[5000:]
    assert np.all(np.isfinite(e)) and np.max(np.abs(e)) < 2e-6
