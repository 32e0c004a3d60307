"""Experiments and metrics against hand calculations."""

import numpy as np
import pytest

from nanopos.errors import NanoposError
from nanopos.sim import SingleAxisTwin, XYTwin
from nanopos.sim import experiments as ex
from nanopos.sim import metrics as M


def test_metrics_hand_values():
    x = np.array([3.0, -4.0, 0.0, 1.0])
    assert M.rms(x) == pytest.approx(np.sqrt(26 / 4))
    assert M.peak(x) == 4.0 and M.peak_to_peak(x) == 7.0
    t = np.linspace(0, 2 * np.pi, 1000, endpoint=False)
    xy = np.column_stack([1.001 * np.cos(t), 1.001 * np.sin(t)])
    assert np.allclose(M.contour_error(xy, radius=1.0), 0.001)
    assert M.energy(np.full(100, 2.0), 100.0) == pytest.approx(2.0)
    f, p = M.psd(np.random.default_rng(0).standard_normal(20000), 1000.0)
    assert np.mean(p[5:-5]) == pytest.approx(2 / 1000.0, rel=0.1)  # one-sided white PSD 2 sigma^2/fs


def test_band_limited_triangle_has_only_three_odd_harmonics():
    tri = ex.BandLimitedTriangle(amplitude=4e-3, frequency=2.0, periods=4, fade_s=0.0)
    r = tri.reference(10_000.0)
    assert np.max(np.abs(r)) == pytest.approx(4e-3, rel=1e-3)
    X = np.abs(np.fft.rfft(r)) / r.size
    f = np.fft.rfftfreq(r.size, 1e-4)
    lines = f[X > 1e-6 * X.max()]
    assert set(np.round(lines).astype(int)) == {2, 6, 10}


def test_sine_metrics_measured_over_last_period():
    res = ex.Sine(amplitude=1e-3, frequency=2.0, periods=3).run(SingleAxisTwin(seed=0, fidelity="linear"))
    w = res.window
    assert w.stop - w.start == 5000
    assert res.metrics["peak_error_m"] == pytest.approx(np.max(np.abs(res.record.error[w])))
    assert "output_thd_db" not in res.metrics  # too few periods to separate the harmonics
    full = ex.Sine(amplitude=4e-3, frequency=2.0, periods=12).run(SingleAxisTwin(seed=0))
    lin = ex.Sine(amplitude=4e-3, frequency=2.0, periods=12).run(SingleAxisTwin(seed=0, fidelity="linear"))
    # the nonlinear twin (K_t(x), reluctance force, driver THD) distorts more than the linear one
    assert full.metrics["output_thd_db"] > lin.metrics["output_thd_db"] + 10


def test_small_step_resolved_and_large_step_within_limits():
    tw = SingleAxisTwin(seed=0)
    big = ex.Step(size=2e-3, n_steps=1, dwell=0.3).run(tw)
    assert big.metrics["settling_time_s"] < 0.2
    tw.reset()
    small = ex.Step(size=20e-9, n_steps=3, dwell=0.3).run(tw)
    y = small.record.y
    means = [np.mean(y[j * 3000 + 1500:(j + 1) * 3000]) for j in range(4)]
    assert np.allclose(np.diff(means), 20e-9, atol=3e-9)  # 20 nm steps resolved (Fig. 3.6 inset)


def test_raw_2mm_step_is_reported_not_clipped():
    with pytest.raises(NanoposError, match="limits"):
        ex.Step(size=2e-3, n_steps=1, rise_time=0.0, dwell=0.2).run(SingleAxisTwin(seed=0))


def test_circle_on_xy_and_refused_on_single_axis():
    res = ex.Circle(diameter=2e-3, frequency=1.0, periods=2).run(XYTwin(seed=0))
    assert 0 < res.metrics["contour_rms_m"] < 50e-6
    # the metric is the radial deviation of the measured path over the last period, by hand
    y = res.record.y[res.window]
    radial = np.hypot(y[:, 0], y[:, 1]) - 1e-3
    assert res.metrics["contour_rms_m"] == pytest.approx(np.sqrt(np.mean(radial ** 2)), rel=1e-12)
    # the contour error is far below the per-axis errors (the lag lies along the path, §5.4)
    assert res.metrics["contour_rms_m"] < 0.5 * min(res.metrics["rms_error_x_m"], res.metrics["rms_error_y_m"])
    with pytest.raises(NanoposError, match="XY"):
        ex.Circle().run(SingleAxisTwin(seed=0))


def test_chirp_open_loop():
    res = ex.Chirp(amplitude=0.002, duration=1.0).run(SingleAxisTwin(seed=0, fidelity="linear"))
    assert 0 < res.metrics["peak_displacement_m"] < 10e-6  # §3.2.1: keep the chirp below 10 um


def test_bad_experiment_parameters():
    with pytest.raises(NanoposError):
        ex.Sine(amplitude=-1.0).reference(1e4)
    with pytest.raises(NanoposError):
        ex.Hold(duration=1.0, settle=2.0).run(SingleAxisTwin(seed=0))


def test_runs_too_long_for_memory_are_refused_before_allocating():
    from nanopos.sim.twin import MAX_SAMPLES

    tw = SingleAxisTwin(seed=0, fidelity="linear")
    for exp in (ex.Hold(duration=1e9), ex.Sine(frequency=1e-9), ex.Step(n_steps=10**9),
                ex.Chirp(duration=1e12), ex.Sine(frequency=6000.0)):
        with pytest.raises(NanoposError, match="at most|Nyquist"):
            exp.run(tw)
    with pytest.raises(NanoposError, match="at most"):
        tw.run_batch([np.zeros(MAX_SAMPLES // 4 + 1)] * 5)
    with pytest.raises(NanoposError, match="finite"):
        ex.Step(size=float("nan")).run(tw)


def test_physical_options_refused_on_the_linear_twin():
    with pytest.raises(NanoposError, match="fidelity='full'"):
        SingleAxisTwin(fidelity="linear", eddy=True)
    with pytest.raises(NanoposError, match="fidelity='full'"):
        SingleAxisTwin(fidelity="linear", mma="thesis")


# ---------------------------------------------------------------- frictions of issue 15
def test_step_metrics_agree_with_control_step_info_on_its_own_cases():
    import control

    from nanopos.sim.experiments import step_metrics

    fs = 10_000.0
    for zeta, wn in ((0.2, 200.0), (0.7, 100.0), (1.2, 300.0)):
        sys = control.tf([wn ** 2], [1, 2 * zeta * wn, wn ** 2])
        t = np.arange(5000) / fs
        _, y = control.step_response(sys, t)
        size = 2e-3
        ref = control.step_info(size * y, t, None, size, SettlingTimeThreshold=0.02)
        got = step_metrics(size * y, fs, size)
        assert got["settling_band_m"] == pytest.approx(0.02 * size)
        assert got["settling_time_s"] == pytest.approx(ref["SettlingTime"])
        assert got["overshoot_m"] == pytest.approx(ref["Overshoot"] / 100 * size)


def test_settling_band_accounts_for_the_measurement_noise():
    from nanopos.sim.experiments import step_metrics

    fs = 10_000.0
    t = np.arange(5000) / fs
    size, sigma = 200e-9, 5e-9
    y = size * (1 - np.exp(-t / 2e-3)) + np.random.default_rng(0).normal(0, sigma, t.size)
    got = step_metrics(y, fs, size, noise_rms=sigma)
    assert got["settling_band_m"] == pytest.approx(4 * sigma)
    assert 0.002 < got["settling_time_s"] < 0.05          # not the whole 0.5 s record
    # a step not resolved against the noise: not reached, with the reason
    small = step_metrics(20e-9 * (1 - np.exp(-t / 2e-3)) + np.random.default_rng(1).normal(0, sigma, t.size),
                         fs, 20e-9, noise_rms=sigma)
    assert np.isnan(small["settling_time_s"]) and "noise" in small["note"]
    assert np.isnan(small["overshoot_m"])                  # noise, not overshoot: not reported


def test_experiment_result_echoes_its_inputs():
    res = ex.Step(size=1e-4, n_steps=1, dwell=0.2).run(SingleAxisTwin(seed=0, fidelity="linear"))
    assert res.inputs["size_m"] == 1e-4 and res.inputs["dwell_s"] == 0.2 and res.inputs["n_steps"] == 1
    assert np.isfinite(res.metrics["settling_time_s"]) and res.notes == []
    assert ex.experiment_inputs(ex.Chirp(amplitude=0.01))["amplitude_v"] == 0.01


def test_twins_build_their_plant_from_the_parameter_set_passed_in():
    """ps was read for the encoder only; the plants came from the bundled twin set whatever ps said."""
    from nanopos import params
    from nanopos.sim.twin import XYTwin

    tw = params.bundled("twin")
    e = tw.value("cross_axis_coupling")
    r = np.zeros((2000, 2))
    r[:, 0] = 1e-4 * np.sin(2 * np.pi * 5.0 * np.arange(2000) / 10_000.0)
    cross = []
    for ps in (None, tw.with_values(cross_axis_coupling=4 * e)):
        rec = XYTwin(seed=0, fidelity="linear", noise=False, ps=ps).run_closed_loop(r)
        cross.append(float(np.sqrt(np.mean(rec.y[:, 1] ** 2))))
    assert cross[0] > 0 and cross[1] == pytest.approx(4 * cross[0], rel=0.05)
    k0 = SingleAxisTwin(seed=0, fidelity="linear").plant.kt0[0]
    k1 = SingleAxisTwin(seed=0, fidelity="linear",
                        ps=tw.with_values(force_constant=2 * tw.value("force_constant"))).plant.kt0[0]
    assert k1 == pytest.approx(2 * k0)
