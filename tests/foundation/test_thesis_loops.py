"""The printed Chapter III / V models: units, structure and the registered loop claims."""

import numpy as np
import pytest

from nanopos import params
from nanopos.control import analysis as an
from nanopos.plant import linear
from nanopos.reproduce.producers import loops


def test_plant_units_si_vs_printed():
    P_si, P_um = linear.single_axis_plant(), linear.single_axis_plant(si=False)
    assert abs(an.freqresp(P_um, 0.0)) == pytest.approx(1e6 * abs(an.freqresp(P_si, 0.0)))
    # loop gain is unit-independent
    L_si = P_si * linear.single_axis_controller()
    L_pr = P_um * linear.single_axis_controller(si=False)
    f = np.array([1.0, 50.0, 300.0])
    np.testing.assert_allclose(an.freqresp(L_si, f), an.freqresp(L_pr, f), rtol=1e-12)


def test_plant_structure_matches_printed_factors():
    P = linear.single_axis_plant(si=False)
    assert P.num[0][0][0] == pytest.approx(1.28e10)
    poles = np.sort(np.abs(P.poles()))
    assert poles[0] == pytest.approx(np.sqrt(3.31e4), rel=1e-9)
    assert np.min(np.abs(poles - 333.1)) < 1e-6
    assert np.abs(P.zeros()) == pytest.approx([np.sqrt(3.34e5)] * 2, rel=1e-9)
    G = linear.xy_plant()
    assert len(G.poles()) == 11 and len(G.zeros()) == 9
    assert an.freqresp(G, 0.0).real > 0  # -8.38e6 * (s-7500)/(s+7500) -> positive DC gain
    F = linear.single_axis_feedforward()
    assert abs(an.freqresp(F, 0.0)) == pytest.approx(1.0, rel=1e-3)
    assert abs(an.freqresp(F, 1e6)) == pytest.approx(3.807, rel=1e-3)


def test_printed_single_axis_loop_numbers():
    m = loops.single_axis_metrics(1.0)
    # Known from the printed models (issue #2): PM ~ 22 deg, GM ~ 3.5 dB at ~ 446 Hz, crossover ~ 343 Hz
    assert m["pm"] == pytest.approx(21.87, abs=0.05)
    assert m["gm"] == pytest.approx(3.49, abs=0.02)
    assert m["fc"] == pytest.approx(343.1, abs=0.5)
    assert m["s10"] == pytest.approx(-28.08, abs=0.05)
    assert an.is_closed_loop_stable(linear.single_axis_plant() * linear.single_axis_controller())


def test_reconciling_gains_differ_per_claim():
    # No single gain factor reconciles all reported numbers (issue #2 planning facts).
    k_fc = loops._k_for("fc", 240.0)
    k_s10 = loops._k_for("s10", -25.0)
    k_e = loops._k_for("e_fb", 46.0)
    assert 0.60 < k_fc < 0.68
    assert k_s10 == pytest.approx(0.70, abs=0.01)
    assert 0.72 < k_e < 0.78


def test_xy_loop_numbers():
    Ly = linear.xy_plant() * linear.xy_controller()
    m = an.loop_margins(Ly)
    assert m.phase_margin_deg == pytest.approx(38.4, abs=0.2)
    assert m.gain_crossover_hz == pytest.approx(68.5, abs=0.3)
    assert m.gain_margin_db == pytest.approx(7.41, abs=0.05)
    Tdi = an.input_disturbance_tf(linear.xy_plant(), linear.xy_controller())
    assert an.area_ratio(linear.xy_plant(), Tdi) == pytest.approx(3.9, abs=0.05)


def test_parameter_sets_have_provenance():
    for name in params.available():
        ps = params.load(name)
        for p in ps.params.values():
            assert p.source.strip(), f"{name}.{p.name} has no source"
            assert p.unit.strip(), f"{name}.{p.name} has no unit"
        for tf in ps.tfs.values():
            assert tf.source.strip()


def test_state_space_form_is_accurate_and_samples_well():
    import control

    G_tf, G_ss = linear.xy_plant(), linear.xy_plant(form="ss")
    f = np.logspace(0, 3.3, 200)
    np.testing.assert_allclose(an.freqresp(G_ss, f), an.freqresp(G_tf, f), rtol=1e-9)
    # sampled at 10 kHz the cascade realisation still matches the continuous response times the ZOH lag
    Gd = control.sample_system(G_ss, 1e-4, "zoh")
    fz = np.array([10.0, 100.0, 420.0])
    ratio = an.freqresp(Gd, fz) / (an.freqresp(G_tf, fz) * np.exp(-1j * np.pi * fz * 1e-4))
    np.testing.assert_allclose(np.abs(ratio), 1.0, atol=0.02)
    L = an.sampled_loop(G_ss, linear.xy_controller(form="ss"), 1e4)
    assert an.is_closed_loop_stable(L)
    with pytest.raises(Exception, match="form"):
        linear.xy_plant(form="zpk")
