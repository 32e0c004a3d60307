"""XYTwin(fidelity="physics"): the plant composed from the XY mechanism, voice coils and current drive
(nanopos.plant.xy_physical), checked against nanopos.flexure at several operating points, run in
closed loop under C_yy, and its scheduling (state carried across, static correction) measured."""

import json
import math

import numpy as np
import pytest

from nanopos.cli.main import main
from nanopos.errors import NanoposError
from nanopos.flexure import analysis as FA
from nanopos.plant import xy_physical as XP
from nanopos.sim import xy_physics as XS
from nanopos.sim import XYTwin
from nanopos.sim import experiments as ex

POINTS = [(0.0, 0.0), (0.0, 5e-3), (5e-3, 0.0), (-5e-3, 5e-3), (3e-3, -4e-3)]
KT, G_AMP, BETA = 11.12, 1.0, 2e-5          # xy system: K_t (§4.1.3), 1 A/V drive, default beta


def _flexure(point):
    return FA.linear_models(FA.compile_description("xy"), np.array([point]), op_inputs=["Fx", "Fy"],
                            op_outputs=["X1", "Y1"])


@pytest.fixture(scope="module")
def physics():
    return XP.XYPhysics()


@pytest.mark.parametrize("point", POINTS)
def test_twin_plant_coupling_matches_flexure_analysis(point):
    """Direct and cross terms of the twin's plant (statics, modes, frequency response) are those of
    nanopos.flexure's XY mechanism linearised at the same nonlinear equilibrium."""
    tw = XYTwin(seed=0, fidelity="physics", schedule=point, noise=False)
    assert tw.schedule_point == pytest.approx(point)
    sys = tw.plant.sys
    fm = _flexure(point)
    ins, outs = ("Fx", "Fy"), ("X1", "Y1")
    # static command -> position map [m/V] = G K_t c K^-1 b, all four pairs
    dc = -sys.C[:2] @ np.linalg.solve(sys.A, sys.B[:, :2])
    for o in range(2):
        for i in range(2):
            b, c = fm.siso(ins[i], outs[o])
            want = G_AMP * KT * float(c[0] @ np.linalg.solve(fm.lin.K[0], b[0]))
            assert dc[o, i] == pytest.approx(want, rel=1e-9, abs=1e-15)
    # modes of the sampled plant = the flexure modes at the point
    f_nl, _ = FA.modes(fm.lin)
    lam = np.log(np.linalg.eigvals(tw._Ap).astype(complex)) * tw.fs
    f_twin = np.sort(np.abs(lam[lam.imag > 1e-6]))[:f_nl.shape[1]] / (2 * math.pi)
    assert f_twin == pytest.approx(np.sort(f_nl[0]), rel=1e-7)
    # cross-axis frequency response X1 <- Fy (and Y1 <- Fx) with D = beta K and the 1 kHz drive pole
    f = np.array([5.0, 17.0, 60.0, 140.0, 400.0])
    s = 2j * math.pi * f
    amp = G_AMP * 2 * math.pi * 1e3 / (s + 2 * math.pi * 1e3)
    for o, i in ((0, 1), (1, 0), (1, 1)):
        b, c = fm.siso(ins[i], outs[o])
        want = KT * amp * FA.frequency_response(fm.lin, b, c, f, beta=BETA)[0]
        got = np.array([(sys.C[o] @ np.linalg.solve(sk * np.eye(sys.nstates) - sys.A, sys.B[:, i])) for sk in s])
        assert np.allclose(got, want, rtol=1e-7, atol=1e-12 * np.max(np.abs(want)) + 1e-18)


def test_cross_axis_coupling_comes_from_the_mechanism():
    """No cross-axis term at the symmetric centre; at (5, 5) mm the mechanism couples the axes (2.3 %
    statically), and the plant records it (no assumed misalignment)."""
    at0 = XYTwin(fidelity="physics", schedule=(0.0, 0.0)).plant
    s0 = at0.sys
    dc0 = -s0.C[:2] @ np.linalg.solve(s0.A, s0.B[:, :2])
    assert abs(dc0[0, 1]) < 1e-12 * dc0[1, 1] and at0.info["coupling"] == 0.0
    at55 = XYTwin(fidelity="physics", schedule=(5e-3, 5e-3)).plant
    fm = _flexure((5e-3, 5e-3))
    b, c = fm.siso("Fy", "X1")
    bd, cd = fm.siso("Fy", "Y1")
    ratio = abs(c[0] @ np.linalg.solve(fm.lin.K[0], b[0])) / abs(cd[0] @ np.linalg.solve(fm.lin.K[0], bd[0]))
    assert at55.info["coupling"] == pytest.approx(ratio, rel=1e-9) and 0.01 < ratio < 0.05
    with pytest.raises(NanoposError, match="mechanism"):
        XYTwin(fidelity="physics", coupling=0.01)


def test_modes_match_the_flexure_cli(capsys):
    """The twin scheduled at (0, 5 mm) has the modes `nanopos flexure modes xy --y-op 5e-3` prints."""
    assert main(["flexure", "modes", "xy", "--y-op", "5e-3", "--json"]) == 0
    cli = np.array(json.loads(capsys.readouterr().out)["modes_hz"])
    tw = XYTwin(fidelity="physics", schedule=(0.0, 5e-3))
    lam = np.log(np.linalg.eigvals(tw._Ap).astype(complex)) * tw.fs
    f = np.sort(np.abs(lam[lam.imag > 1e-6]))[:cli.size] / (2 * math.pi)
    assert f == pytest.approx(np.sort(cli), rel=1e-7)


def test_static_map_is_the_nonlinear_equilibrium(physics):
    """Linear model at (0, 0) + the fitted correction = the nonlinear equilibrium forces at +-5 mm;
    the model at (0, 0) alone is 0.93 N (58 um) off at the corners; the correction is the tangent at its point."""
    err = XS.scheduling_errors()
    assert err["force_map_fit_residual_n"] < 1e-5
    corners = [p for p in err["points"] if abs(p["point_mm"][0]) == 5 and abs(p["point_mm"][1]) == 5]
    assert all(p["static_force_error_n"] < 1e-5 for p in err["points"])
    assert all(0.5 < p["static_force_error_uncorrected_n"] < 2 for p in corners)
    assert all(p["modes_scheduled_max_error_hz"] < 1e-6 for p in err["points"])
    lin = physics.linearise((2e-3, -3e-3))
    h = 1e-7
    jac = np.column_stack([(physics.static_force(lin.point + h * e) - physics.static_force(lin.point - h * e)) / (2 * h)
                           for e in np.eye(2)])
    assert jac == pytest.approx(lin.stiffness, rel=1e-5, abs=1e-2)
    assert np.abs(physics.correction(lin.point[None], lin)).max() < 1e-9


def test_twin_holds_corners_with_the_nonlinear_equilibrium_force():
    """End to end: scheduled at (0, 0), the twin holding (5, -5) mm draws the coil force of the nonlinear
    equilibrium there (within 1e-4 N of 79.6 N), not that of the linear model (0.93 N more)."""
    n = 30_000
    P = np.array([5e-3, -5e-3])
    ramp = 0.5 - 0.5 * np.cos(np.pi * np.minimum(np.arange(n) / 10_000, 1.0))
    tw = XYTwin(seed=0, fidelity="physics", noise=False, schedule=(0.0, 0.0), on_limit="ignore")
    rec = tw.run_closed_loop(np.outer(ramp, P))
    F = rec.current[-2000:].mean(axis=0) * KT
    want = _flexure(tuple(P)).equilibrium.load_scale[0]
    assert np.abs(F - want).max() < 1e-4
    assert np.abs(rec.y_true[-1] - P).max() < 10e-9


def test_physics_twin_runs_a_circle_stably_under_cyy():
    res = ex.Circle(diameter=2e-3, frequency=1.0, periods=3).run(XYTwin(seed=0, fidelity="physics"))
    m = res.metrics
    assert 0 < m["contour_rms_m"] < 10e-6 and m["rms_error_x_m"] < 30e-6
    rec = res.record
    assert np.all(np.isfinite(rec.y)) and rec.limits["exceeded"] == []
    assert np.max(np.abs(rec.y_true)) < 1.01e-3
    # the same loop, sampled, is stable at the centre (spectral radius < 1)
    assert XS.closed_loop_radius(None, (0.0, 0.0))[0] < 1.0


def test_schedule_follows_the_call_and_carries_the_state():
    """Rescheduling between calls keeps the position continuous and the twin at rest where it is;
    get_state/set_state carry the scheduling point and continue bit-identically."""
    n = 6000
    t = np.arange(n) / 1e4
    ramp = 0.5 - 0.5 * np.cos(np.pi * np.minimum(t / 0.3, 1.0))
    r1 = np.column_stack([1.5e-3 * ramp, 1.5e-3 * ramp])
    r2 = np.column_stack([1.5e-3 * (1 - ramp), np.full(n, 1.5e-3)])
    tw = XYTwin(seed=3, fidelity="physics", noise=False)
    a = tw.run_closed_loop(r1)
    assert tw.schedule_point == pytest.approx((1e-3, 1e-3))
    st = tw.get_state()
    b = tw.run_closed_loop(r2)
    assert tw.schedule_point == pytest.approx((0.5e-3, 1.5e-3))
    step = np.abs(b.y_true[0] - a.y_true[-1])
    assert np.all(step < 5 * np.abs(np.diff(a.y_true[-20:], axis=0)).max() + 1e-9)
    other = XYTwin(seed=11, fidelity="physics", noise=False)
    other.set_state({k: v.copy() for k, v in st.items()})
    assert other.schedule_point == pytest.approx((1e-3, 1e-3))
    assert np.array_equal(other.run_closed_loop(r2).y, b.y)
    bad = dict(st)
    bad.pop("op_point")
    with pytest.raises(NanoposError, match="op_point"):
        other.set_state(bad)
    # at rest on a schedule away from the centre the stage stays at rest (consistent rest state)
    rest = XYTwin(seed=0, fidelity="physics", noise=False, schedule=(2e-3, 2e-3)).run_closed_loop(np.zeros((n, 2)))
    assert np.abs(rest.y_true).max() < 1e-9


def test_run_batch_and_open_loop():
    n = 4000
    r = np.column_stack([np.linspace(0, 1e-3, n), np.zeros(n)])
    recs = XYTwin(seed=0, fidelity="physics").run_batch([r, 0.5 * r])
    single = XYTwin(seed=0, fidelity="physics", schedule=(0.0, 0.0)).run_closed_loop(r)
    assert np.array_equal(recs[0].y, single.y) and np.allclose(recs[0].current, single.current)
    with pytest.raises(NanoposError, match="rest"):
        XYTwin(fidelity="physics", schedule=(1e-3, 0.0)).run_batch([r])
    tw = XYTwin(seed=0, fidelity="physics", noise=False)
    u = np.zeros((2000, 2))
    u[:, 1] = 0.02
    rec = tw.run_open_loop(u, record=True)
    assert tw.time == pytest.approx(0.2)
    assert rec.current[-1, 1] == pytest.approx(0.02, rel=0.02) and abs(rec.y_true[-1, 0]) < 1e-12


def test_physics_fidelity_arguments():
    for bad in (dict(schedule="centre"), dict(schedule=(0.0, float("nan"))), dict(schedule_step=-1.0)):
        with pytest.raises(NanoposError):
            XYTwin(fidelity="physics", **bad)
    with pytest.raises(NanoposError, match="physics"):
        XYTwin(fidelity="full", schedule=(0.0, 0.0))


def test_cli_simulate_xy_physics(capsys):
    assert main(["simulate", "xy", "circle", "--diameter", "2e-3", "--frequency", "1", "--periods", "2",
                 "--fidelity", "physics", "--no-log", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert 0 < out["metrics"]["contour_rms_m"] < 10e-6


def test_eq52_comparison_numbers():
    """The producer's numbers follow from the system description (no fit): DC gain G K_t / k, the mass
    line G K_t / m, Eq. (5.2) read factor by factor."""
    from nanopos.reproduce.producers import xy_physics as prod

    cmp = prod.comparison(boundary=False)
    p0, e = cmp["physics"]["(0, 0)"], cmp["eq52"]
    assert p0["dc_gain_m_per_v"] == pytest.approx(G_AMP * KT / p0["stiffness_n_per_m"], rel=1e-9)
    assert p0["dc_gain_m_per_v"] == pytest.approx(p0["dc_gain_formula_m_per_v"], rel=1e-9)
    assert p0["first_mode"]["f_hz"] == pytest.approx(17.97, abs=0.01)           # Ch. IV: about 18 Hz
    assert p0["first_mode"]["zeta"] == pytest.approx(BETA * 2 * math.pi * 17.974 / 2, rel=1e-3)
    assert [round(z["f_hz"], 1) for z in p0["zeros_in_band"]] == [150.5]
    assert [round(m["f_hz"], 1) for m in p0["modes_in_band"]] == [151.6]
    assert e["poles"][0]["f_hz"] == pytest.approx(17.17, abs=0.01)
    assert e["dc_gain_m_per_v"] == pytest.approx(537.4e-6, rel=1e-3)
    assert e["mass_line_m_per_v"] == pytest.approx(8.38, rel=1e-9)
    assert cmp["physics"]["(0, 5 mm)"]["dc_gain_m_per_v"] == pytest.approx(p0["dc_gain_m_per_v"], rel=1e-9)
    assert cmp["sampled_loop_radius"]["(0, 0)"][0] < 1 < cmp["sampled_loop_radius"]["(0, 5 mm)"][0]
    assert cmp["cross_axis_dc_at_5_5mm"] == pytest.approx(0.0233, abs=5e-4)
