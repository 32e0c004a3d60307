"""End-to-end chirp identification (§3.2.1) on a linear rig and on the digital twin."""

import numpy as np
import pytest

from nanopos.identify.experiment import ChirpDesign, LinearRig, chirp_identification, twin_setup
from nanopos.identify.fit import first_resonance_hz, modal_table, real_poles_hz
from nanopos.plant.linear import single_axis_plant, xy_plant
from nanopos.sim.identification import identify_on_twin, identify_on_twin_closed_loop


def test_linear_rig_is_the_exact_zoh_equivalent():
    # first-order lag a/(s + a): sampled step response is 1 - exp(-a k T), one sample late (ZOH)
    import control

    a, fs = 300.0, 10_000.0
    rig = LinearRig(control.tf([a], [1, a]), fs)
    y = rig(np.ones(50))
    k = np.arange(50)
    np.testing.assert_allclose(y, 1 - np.exp(-a * k / fs), atol=1e-12)


def test_linear_rig_matches_eq_5_2_at_order_11():
    G = xy_plant()
    fs = 10_000.0
    rig = LinearRig(G, fs)
    f0 = 20.0
    n = int(fs)  # 1 s of a 20 Hz sine, then compare the last cycle with the steady state
    t = np.arange(3 * n) / fs
    y = rig(np.sin(2 * np.pi * f0 * t))
    H = G(2j * np.pi * f0) * np.exp(-1j * np.pi * f0 / fs)  # ZOH: half-sample lag
    expect = np.abs(H) * np.sin(2 * np.pi * f0 * t + np.angle(H))
    np.testing.assert_allclose(y[-500:], expect[-500:], atol=2e-3 * np.abs(H))


def _prior(G):
    return lambda f: np.abs(G(2j * np.pi * np.asarray(f)))


def test_chirp_identification_recovers_eq_3_1_with_noise_and_bound():
    P = single_axis_plant()
    rig = LinearRig(P, 10_000.0, noise_rms=4e-9, quantum=5e-9, seed=1)
    res = chirp_identification(rig, 10_000.0, 2, 5, ChirpDesign(u_max=4.0), _prior(P))
    assert res.peak_displacement_m <= 10e-6
    assert first_resonance_hz(res.fit) == pytest.approx(28.96, rel=0.05)
    assert real_poles_hz(res.fit)[0] == pytest.approx(53.01, rel=0.05)
    # the half-sample ZOH lag (50 us) is found by the delay search
    assert res.fit.delay_s == pytest.approx(50e-6, rel=0.2)
    assert res.report[0]["median_rel_error"] < 0.02


def test_chirp_identification_rescales_to_the_bound():
    P = single_axis_plant()
    rig = LinearRig(P, 10_000.0)
    # margin 1 and a bound far below what the schedule would give: the pilot must rescale
    d = ChirpDesign(u_max=4.0, margin=1.0, bound_m=1e-6, n_periods=2, period_s=1.0)
    res = chirp_identification(rig, 10_000.0, 2, 5, d, _prior(P), delay_s=5e-5)
    assert res.peak_displacement_m <= 1e-6
    assert res.notes and "scaled" in res.notes[0]


def test_chirp_identification_recovers_eq_5_2_first_mode_with_fixed_nmp_pair():
    from nanopos.identify.fit import nmp_pair

    G = xy_plant()
    rig = LinearRig(G, 10_000.0, noise_rms=4e-9, quantum=5e-9, seed=2)
    res = chirp_identification(rig, 10_000.0, 9, 11, ChirpDesign(u_max=2.0), _prior(G), known=nmp_pair(7500.0))
    assert res.peak_displacement_m <= 10e-6
    assert first_resonance_hz(res.fit) == pytest.approx(np.sqrt(1.164e4) / (2 * np.pi), rel=0.01)
    # the NMP zero is kept exactly where it was fixed
    z = res.fit.zeros()
    assert np.min(np.abs(z - 7500.0)) < 1e-6 * 7500


def test_twin_setup_is_the_thesis_structure():
    sa, xy = twin_setup("single-axis"), twin_setup("xy")
    assert (sa["nb"], sa["na"], sa["known"]) == (2, 5, None)
    assert (xy["nb"], xy["na"]) == (9, 11)
    np.testing.assert_array_equal(xy["known"][0], [1.0, -7500.0])


def test_twin_identification_single_axis():
    """§3.2.1 on the twin: 25 Hz-class resonance and 53 Hz coil pole within 5 % of the twin's own plant."""
    from nanopos.sim import SingleAxisTwin

    res = identify_on_twin("single-axis", seed=0)
    truth = modal_table(SingleAxisTwin(seed=0).plant.position_tf().poles())
    wn_true = next(m["f_hz"] for m in truth if m["kind"] == "complex")
    coil_true = next(m["f_hz"] for m in truth if m["kind"] == "real")
    assert res.peak_displacement_m <= 10e-6
    assert first_resonance_hz(res.fit) == pytest.approx(wn_true, rel=0.05)
    real = real_poles_hz(res.fit)
    assert real[np.argmin(abs(real - 53))] == pytest.approx(coil_true, rel=0.05)
    # the 92 Hz zero / 98.6 Hz pole pair (§3.2.2: "two zero-pole pairs at approximately 85-90 Hz")
    zeros = [m for m in modal_table(res.fit.zeros()) if m["kind"] == "complex"]
    poles = [m for m in modal_table(res.fit.poles()) if m["kind"] == "complex"]
    assert zeros[0]["f_hz"] == pytest.approx(91.94, rel=0.05)
    assert poles[1]["f_hz"] == pytest.approx(98.65, rel=0.05)


def test_twin_identification_xy():
    res = identify_on_twin("xy", seed=0)
    assert res.peak_displacement_m <= 10e-6
    assert first_resonance_hz(res.fit) == pytest.approx(17.17, rel=0.05)


def test_twin_closed_loop_three_point_identification_single_axis():
    """Identification with the loop closed (Eq. 3.2 controller): three-point multisine method."""
    from nanopos.sim import SingleAxisTwin

    res = identify_on_twin_closed_loop("single-axis", seed=0, n_periods=10)
    truth = modal_table(SingleAxisTwin(seed=0).plant.position_tf().poles())
    wn_true = next(m["f_hz"] for m in truth if m["kind"] == "complex")
    assert res.peak_displacement_m <= 10e-6
    assert first_resonance_hz(res.fit) == pytest.approx(wn_true, rel=0.05)
    real = real_poles_hz(res.fit)
    assert real[np.argmin(abs(real - 53))] == pytest.approx(53.01, rel=0.06)


def test_closed_loop_identification_refuses_an_unknown_delay_before_running():
    """Any string used to mean "estimate" here (chirp_identification refused it); now both refuse it."""
    from nanopos.errors import NanoposError
    from nanopos.identify.experiment import closed_loop_identification

    ran = []
    with pytest.raises(NanoposError, match="delay must be a number of seconds or 'estimate', got 'estimat'"):
        closed_loop_identification(lambda r: ran.append(r), 10_000.0, 0, 2, lambda s: 1 / s ** 2, lambda s: s,
                                   delay_s="estimat")
    assert ran == []
