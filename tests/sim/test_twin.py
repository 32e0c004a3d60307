"""The digital twin: engine vs python-control, continuation, limits, interface contract."""

import math
import warnings

import control
import numpy as np
import pytest

from nanopos.control import analysis as an
from nanopos.errors import NanoposError
from nanopos.plant.linear import single_axis_controller, single_axis_plant
from nanopos.sim import SingleAxisTwin, XYTwin
from nanopos.sim.engine import discrete_controller, loop_kernel, zoh_matrices

FS = 10_000.0


def _sine(n, amp=4e-3, f=2.0, fade=0.5):
    t = np.arange(n) / FS
    w = np.minimum(t / fade, 1.0)
    return amp * np.sin(2 * np.pi * f * t) * (0.5 - 0.5 * np.cos(np.pi * w))


def test_kernel_matches_python_control_sampled_loop():
    """Without quantization/noise the kernel is the ZOH plant under the Tustin controller."""
    P = control.ss(single_axis_plant())
    C = single_axis_controller()
    Ap, Bp, Cp, _ = zoh_matrices(P, 1 / FS)
    Ac, Bc, Cc, Dc = discrete_controller(C, 1 / FS)
    n = 3000
    r = (1e-3 * np.sin(2 * np.pi * 5 * np.arange(n) / FS))[:, None]
    z = np.zeros((n, 1))
    Bp3 = np.hstack([Bp, np.zeros((Bp.shape[0], 2))])
    Cp4 = np.vstack([Cp, np.zeros((3, Cp.shape[1]))])
    y = np.empty((n, 1)); yt = np.empty((n, 1)); u = np.empty((n, 1)); aux = np.empty((n, 4))
    loop_kernel(r, z, z, z, z, z, Ac, Bc, Cc, Dc, np.zeros(Ac.shape[0]), Ap, Bp3, Cp4, np.zeros(Ap.shape[0]), 1,
                np.zeros(Ap.shape[0], np.int64), np.full(Ap.shape[0], Ap.shape[0], np.int64),
                True, False, np.zeros(1), 1e-15, -1e9, 1e9, np.zeros(1), np.zeros(1), np.full(1, np.inf), False,
                np.ones(1),
                np.zeros((1, 1)), np.zeros((1, 1)), 1e-18, 1.0, 0.0, -1.0, 1.0, 1.0, y, yt, u, aux)
    Pd = control.ss(Ap, Bp, Cp, 0, 1 / FS)
    Cd = control.ss(Ac, Bc, Cc, Dc, 1 / FS)
    T = control.feedback(Pd * Cd)
    ref = control.forced_response(T, U=r[:, 0]).outputs
    assert np.max(np.abs(y[:, 0] - ref)) < 1e-9 * np.max(np.abs(ref)) + 1e-15


def test_linear_twin_tracking_error_matches_sensitivity():
    twin = SingleAxisTwin(seed=0, fidelity="linear", noise=False)
    n = 30_000
    rec = twin.run_closed_loop(_sine(n))
    e = np.abs(rec.error[-5000:]).max()
    L = an.sampled_loop(single_axis_plant(), single_axis_controller(), FS)
    S = an.sensitivity(L)
    expect = 4e-3 * abs(an.freqresp(S, 2.0))
    assert e == pytest.approx(expect, rel=0.02)


def test_feedforward_reduces_error():
    a = SingleAxisTwin(seed=0, fidelity="linear", noise=False).run_closed_loop(_sine(20_000))
    b = SingleAxisTwin(seed=0, fidelity="linear", noise=False, feedforward=True).run_closed_loop(_sine(20_000))
    assert np.abs(b.error[-5000:]).max() < 0.5 * np.abs(a.error[-5000:]).max()


@pytest.mark.parametrize("fidelity", ["linear", "full"])
def test_run_iteration_continues_state(fidelity):
    r = _sine(10_000, amp=0.2e-3)
    one = SingleAxisTwin(seed=0, fidelity=fidelity, noise=False).run_iteration(np.concatenate([r, r]),
                                                                              np.zeros(20_000))
    tw = SingleAxisTwin(seed=0, fidelity=fidelity, noise=False)
    y1 = tw.run_iteration(r, np.zeros_like(r))
    y2 = tw.run_iteration(r, np.zeros_like(r))
    assert np.array_equal(np.concatenate([y1, y2]), one)
    assert tw.time == pytest.approx(2.0)
    tw.reset()
    assert np.array_equal(tw.run_iteration(r, np.zeros_like(r)), y1)


def test_seed_determinism_and_independence():
    r = np.zeros(5000)
    a = SingleAxisTwin(seed=3).run_iteration(r, r)
    b = SingleAxisTwin(seed=3).run_iteration(r, r)
    c = SingleAxisTwin(seed=4).run_iteration(r, r)
    assert np.array_equal(a, b) and not np.array_equal(a, c)


def test_ilc_input_adds_to_loop_reference():
    tw = SingleAxisTwin(seed=0, fidelity="linear", noise=False, feedforward=True)
    r = _sine(4000)
    ilc = 1e-6 * np.ones_like(r)
    rec = tw.run_closed_loop(r, ilc)
    tw2 = SingleAxisTwin(seed=0, fidelity="linear", noise=False, feedforward=True)
    rec2 = tw2.run_closed_loop(r)
    assert np.allclose(rec.r_loop - rec2.r_loop, 1e-6)


def test_measured_is_quantized_to_encoder_step():
    y = SingleAxisTwin(seed=0).run_iteration(_sine(3000), np.zeros(3000))
    assert np.allclose(y / 5e-9, np.round(y / 5e-9), atol=1e-6)


def test_limit_violation_raises_instead_of_clipping():
    tw = SingleAxisTwin(seed=0)
    r = 8e-3 * np.sin(2 * np.pi * 20 * np.arange(5000) / FS)
    with pytest.raises(NanoposError, match="limits"):
        tw.run_closed_loop(r)
    tw = SingleAxisTwin(seed=0, on_limit="warn")
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        rec = tw.run_closed_loop(r)
    assert rec.limits["exceeded"] and any("limits" in str(x.message) for x in w)
    assert rec.limits["dac_saturated_samples"] > 0
    assert np.max(np.abs(rec.u)) <= 10.0


def test_open_loop_dc_gain_and_power():
    tw = SingleAxisTwin(seed=0, fidelity="linear", noise=False)
    rec = tw.run_open_loop(np.full(20_000, 0.5), record=True)
    assert rec.y_true[-1] == pytest.approx(0.5 * control.dcgain(single_axis_plant()), rel=1e-3)
    assert rec.current[-1] == pytest.approx(2.5 / 44.3, rel=1e-3)
    assert rec.power[-1] == pytest.approx((2.5 / 44.3) ** 2 * 44.3, rel=1e-3)


def test_input_validation():
    tw = SingleAxisTwin(seed=0)
    with pytest.raises(NanoposError):
        tw.run_iteration(np.zeros((10, 2)), None)
    with pytest.raises(NanoposError):
        tw.run_iteration(np.zeros(10), np.zeros(9))
    with pytest.raises(NanoposError):
        tw.run_iteration(np.array([np.nan]), None)
    with pytest.raises(NanoposError):
        SingleAxisTwin(fidelity="medium")
    for bad in (dict(seed="x"), dict(seed=-1), dict(floor_vibration_rms=-1e-9), dict(thermal_delta_t=float("nan")),
                dict(on_limit="shrug"), dict(n_sub=0), dict(mma="maxwell"), dict(thd="none")):
        with pytest.raises(NanoposError):
            SingleAxisTwin(**bad)
    with pytest.raises(NanoposError):
        XYTwin().run_iteration(np.zeros(10), None)


def test_xy_twin_stable_hold_and_cross_coupling():
    xy = XYTwin(seed=0, noise=False, fidelity="linear")
    n = 20_000
    u = np.zeros((n, 2))
    u[:, 0] = 0.01  # constant X command
    y = xy.run_open_loop(u, record=True).y_true
    assert y[-1, 1] / y[-1, 0] == pytest.approx(0.01, rel=0.02)
    xy = XYTwin(seed=0)
    rec = xy.run_closed_loop(np.zeros((n, 2)))
    assert np.all(np.std(rec.y[n // 2:], axis=0) < 20e-9)


def test_xy_limits_rating_advisory_supply_and_current_hard():
    """XY (Appendix B driver, current mode): 20 W advisory (a warning), 25 V supply and 10 A hard."""
    from nanopos.sim import experiments as ex

    with pytest.warns(RuntimeWarning, match=r"per axis > 20 W advisory rating \(limits.rated_power\)"):
        res = ex.Circle(diameter=8e-3, frequency=1.0, periods=2).run(XYTwin(seed=0, noise=False))
    lim = res.record.limits
    assert lim["exceeded"] == [] and lim["advisory_power_rating_w"] == 20.0 and lim["run_mean_power_w"] > 20.0
    assert len(lim["warnings"]) == 1 and lim["voltage_limit_v"] == 25.0
    with warnings.catch_warnings():
        warnings.simplefilter("error")   # a 2 mm circle is within every rating: no warning at all
        small = ex.Circle(diameter=2e-3, frequency=1.0, periods=2).run(XYTwin(seed=0, noise=False))
    assert small.record.limits["warnings"] == [] and small.record.limits["run_mean_power_w"] < 20.0
    with pytest.raises(NanoposError, match="coil current peaked at .* > 10 A"):
        ex.Circle(diameter=12e-3, frequency=1.0, periods=2).run(XYTwin(seed=0, noise=False))


def test_fade_into_the_measured_period_is_warned():
    from nanopos.sim import experiments as ex

    with pytest.warns(RuntimeWarning, match="run at least 2 periods"):
        ex.Sine(amplitude=1e-5, frequency=1.0, periods=1).reference(FS)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ex.Sine(amplitude=1e-5, frequency=1.0, periods=2).reference(FS)


def test_batch_runs_are_independent_and_match_single_runs():
    tw = SingleAxisTwin(seed=5, fidelity="full", feedforward=True)
    r = _sine(6000, amp=1e-3)
    recs = tw.run_batch([r, 0.5 * r, np.zeros_like(r)])
    assert len(recs) == 3 and not np.array_equal(recs[0].y, recs[1].y)
    for j, amp in enumerate([1.0, 0.5, 0.0]):
        single = SingleAxisTwin(seed=5 + j, fidelity="full", feedforward=True).run_closed_loop(amp * r)
        assert np.array_equal(single.y, recs[j].y)
        assert np.allclose(single.r_loop, recs[j].r_loop)
    assert tw.time == 0.0  # the twin's own state is untouched
    xy = XYTwin(seed=0).run_batch([np.zeros((3000, 2))] * 2)
    assert xy[0].y.shape == (3000, 2)


@pytest.mark.slow
def test_hold_noise_is_sensor_noise_shaped_by_sensitivity():
    """Measured hold noise = 4 nm reading noise x sqrt(mean |S(e^jw)|^2) of the sampled loop."""
    from nanopos.sim import experiments as ex

    L = an.sampled_loop(single_axis_plant(), single_axis_controller(), FS)
    f = np.linspace(0.05, FS / 2 - 0.05, 100_000)
    gain = math.sqrt(np.mean(np.abs(an.freqresp(an.sensitivity(L), f)) ** 2))
    # the sensor path alone: the system file's floor vibration is switched off here
    h = ex.Hold(duration=10.5, settle=0.5).run(SingleAxisTwin(seed=11, fidelity="linear", floor_vibration_rms=0.0))
    assert h.metrics["noise_rms_m"] == pytest.approx(4e-9 * gain, rel=0.05)


def test_clamped_encoder_reads_4nm_rms():
    """Open loop, zero command: the reading noise is the Fig. 3.7 4 nm RMS (stage barely moves)."""
    tw = SingleAxisTwin(seed=2, fidelity="linear", floor_vibration_rms=0.0)   # clamped: no relative floor motion
    y = tw.run_open_loop(np.zeros(50_000))
    assert np.std(y[10_000:]) == pytest.approx(4e-9, rel=0.05)


def test_thermal_expansion_hook_shifts_true_position():
    """A 10 K warmer scale reads 0.6 ppm/K less: holding 4 mm puts the stage 24 nm further out."""
    r = np.full(40_000, 4e-3)
    r[:20_000] = 4e-3 * (0.5 - 0.5 * np.cos(np.pi * np.arange(20_000) / 20_000))
    cold = SingleAxisTwin(seed=0).run_closed_loop(r)
    warm = SingleAxisTwin(seed=0, thermal_delta_t=10.0).run_closed_loop(r)
    shift = np.mean(warm.y_true[-10_000:]) - np.mean(cold.y_true[-10_000:])
    assert shift == pytest.approx(4e-3 * 0.6e-6 * 10.0, rel=0.1)


def test_floor_vibration_is_an_output_disturbance_rejected_at_low_frequency():
    n = 40_000
    quiet = SingleAxisTwin(seed=1, fidelity="linear", noise=False).run_closed_loop(np.zeros(n))
    shaky = SingleAxisTwin(seed=1, fidelity="linear", noise=False, floor_vibration_rms=50e-9).run_closed_loop(np.zeros(n))
    d = shaky.y[n // 4:] - quiet.y[n // 4:]
    # the loop follows the measured (disturbed) output towards the reference: the remaining
    # measured disturbance is S d, well below the 50 nm band-limited (1-100 Hz) input
    assert 0 < np.std(d) < 50e-9


def test_sub_steps_converge():
    """The nonlinear terms held over one 100 us sample vs re-evaluated on 4 sub-steps."""
    r = _sine(15_000)
    a = SingleAxisTwin(seed=0, noise=False, n_sub=1).run_closed_loop(r)
    b = SingleAxisTwin(seed=0, noise=False, n_sub=4).run_closed_loop(r)
    assert np.max(np.abs(a.y_true - b.y_true)) < 1e-3 * np.max(np.abs(a.error[-5000:]))


@pytest.mark.parametrize("cls", ["single", "xy"])
def test_get_set_state_continues_bit_identically(cls):
    """get_state/set_state carry everything (plant, controller, F(s), delay, RNG) as arrays."""
    n = 1500
    r = 1e-4 * np.sin(2 * np.pi * 7.0 * np.arange(n) / 10_000.0)
    if cls == "single":
        def make(seed):
            return SingleAxisTwin(seed=seed, feedforward=True, delay=True, floor_vibration_rms=2e-9,
                                  on_limit="ignore")
    else:
        r = np.column_stack([r, -0.5 * r])

        def make(seed):
            return XYTwin(seed=seed, delay=True, floor_vibration_rms=2e-9, on_limit="ignore")
    a = make(3)
    a.run_iteration(r, 0 * r)
    st = a.get_state()
    assert all(isinstance(v, np.ndarray) for v in st.values())
    y1 = a.run_iteration(r, 0.1 * r)
    b = make(11)                                      # another seed: the RNG comes from the state
    b.set_state({k: v.copy() for k, v in st.items()})
    y2 = b.run_iteration(r, 0.1 * r)
    assert np.array_equal(y1, y2)
    assert b.time == a.time
    c = make(3)                                       # without the state: a different continuation
    assert not np.array_equal(c.run_iteration(r, 0.1 * r), y1)


def test_set_state_rejects_a_state_of_another_twin():
    st = XYTwin(seed=0).get_state()
    with pytest.raises(NanoposError, match="shape"):
        SingleAxisTwin(seed=0).set_state(st)
    st.pop("xp")
    with pytest.raises(NanoposError, match="lacks xp"):
        XYTwin(seed=0).set_state(st)
    with pytest.raises(NanoposError, match="dict of arrays"):
        XYTwin(seed=0).set_state('{"rng": {}, "zi": []}')     # a LinearLoopRig (JSON) state
