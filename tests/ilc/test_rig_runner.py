"""LinearLoopRig against analytic steady state; IlcRun logging, resume, stopping rules."""

import h5py
import numpy as np
import pytest

from nanopos.control.ilc import filters as F
from nanopos.control.ilc import rig as R
from nanopos.control.ilc import update as U
from nanopos.control.ilc.analysis import response
from nanopos.control.ilc.runner import IlcRun, read_log
from nanopos.errors import NanoposError

FS = 10_000.0


def test_factored_models_match_printed_tfs_and_xy_loop_is_stable():
    from nanopos.plant.linear import xy_plant

    G = __import__("nanopos").params.load("xy").tf("Gyy").as_ss(True)
    s = 2j * np.pi * np.array([1.0, 30.0, 200.0, 1500.0])
    np.testing.assert_allclose(G(s), xy_plant()(s), rtol=1e-9)
    T, S = R.xy_axis_loop(FS)                    # expanded-polynomial version comes out unstable
    assert np.max(np.abs(T.poles())) < 1.0
    np.testing.assert_allclose(response(T, np.array([0.01])), 1.0, atol=1e-3)   # integral action: T(DC) = 1


def test_linear_rig_sine_steady_state_matches_frequency_response():
    rig = R.LinearLoopRig.single_axis(noise_rms=0.0)
    n = 5000
    r = 1e-3 * np.sin(2 * np.pi * 2.0 * np.arange(n) / FS)
    for _ in range(3):
        y = rig.run_iteration(r, np.zeros(n))
    T, S, Fd = R.single_axis_loop(FS)
    h = response(T, np.array([2.0]))[0] * response(Fd, np.array([2.0]))[0]
    expected = 1e-3 * np.abs(h) * np.sin(2 * np.pi * 2.0 * np.arange(n) / FS + np.angle(h))
    np.testing.assert_allclose(y, expected, atol=1e-9)


def _setup(seed=3):
    rig = R.LinearLoopRig.single_axis(noise_rms=4e-9, seed=seed, loop_gain_factor=0.63)
    law = U.ClassicalIlc(F.phase_lead(0.5, 6, FS), F.butterworth_q(7, 400.0, FS))
    r = 1e-3 * np.sin(2 * np.pi * 2.0 * np.arange(5000) / FS)
    return rig, law, r


def test_interrupted_run_resumes_identically(tmp_path):
    rig, law, r = _setup()
    full = tmp_path / "full.h5"
    IlcRun(rig, law, r, 8, log=full, warmup_iterations=1).run()
    rig2, law2, _ = _setup()
    part = tmp_path / "part.h5"
    res = IlcRun(rig2, law2, r, 8, log=part, warmup_iterations=1).run(callback=lambda j, rms: j < 2)
    assert res.stop_reason == "interrupted" and res.iterations == 3
    rig3, law3, _ = _setup()                     # a fresh process: new rig object, state from the log
    res3 = IlcRun.resume(rig3, law3, part, 8).run()
    assert res3.completed and res3.iterations == 8
    a, b = read_log(full), read_log(part)
    for key in ("u", "e", "y", "rms_error"):
        assert np.array_equal(a[key], b[key]), key
    assert a["rms_error"][-1] < 0.1 * a["rms_error"][0]      # it did learn


def test_existing_log_is_not_overwritten(tmp_path):
    rig, law, r = _setup()
    p = tmp_path / "log.h5"
    IlcRun(rig, law, r, 1, log=p).run()
    with pytest.raises(NanoposError, match="exists"):
        IlcRun(rig, law, r, 1, log=p).run()
    IlcRun(rig, law, r, 2, log=p, overwrite=True).run()
    with h5py.File(p) as f:
        assert f["e"].shape == (2, 5000)


def test_divergence_and_saturation_stop_with_a_message():
    rig, _, r = _setup()
    bad = U.ClassicalIlc(F.phase_lead(0.5, 0, FS))         # criterion > 1 (γ = 0, Q = 1) on this loop
    res = IlcRun(rig, bad, r, 60, diverge_after=3).run()
    assert res.stop_reason == "diverged" and "grew for 3" in res.message
    rig, law, r = _setup()
    res = IlcRun(rig, law, r, 10, input_limit=1e-9).run()
    assert res.stop_reason == "saturated" and "limit" in res.message


def test_resume_refuses_other_sample_rate(tmp_path):
    rig, law, r = _setup()
    p = tmp_path / "log.h5"
    IlcRun(rig, law, r, 1, log=p).run()
    other = R.LinearLoopRig.single_axis(fs=5000.0)
    with pytest.raises(NanoposError, match="Hz"):
        IlcRun.resume(other, law, p, 3)


def test_three_buffer_law_converges_in_continuous_operation_three_times_slower_at_first():
    r = 4e-3 * np.sin(2 * np.pi * 2.0 * np.arange(5000) / FS)
    L, Q = F.phase_lead(0.5, 6, FS), F.butterworth_q(7, 400.0, FS)
    out = {}
    for name, law in (("classical", U.ClassicalIlc(L, Q)), ("three", U.ThreeBufferIlc(L, Q))):
        rig = R.LinearLoopRig.single_axis(noise_rms=0.0, loop_gain_factor=0.63)
        out[name] = IlcRun(rig, law, r, 41, warmup_iterations=1, diverge_after=None).run().rms_error
    c, t = out["classical"], out["three"]
    # Eq. (3.13): the error halves (1 - λ) only every third iteration at first
    np.testing.assert_allclose(t[3] / t[0], 0.5, rtol=0.02)
    np.testing.assert_allclose(t[1] / t[0], 1.0, rtol=0.02)
    assert c[3] / c[0] < 0.2
    assert t[40] < 1e-3 * t[0] and c[40] < 1e-3 * c[0]


def test_actuator_limit_on_the_rig_stops_the_run_and_keeps_completed_iterations(tmp_path):
    """A trial the rig refuses for an actuator limit ends the run (stop_reason "actuator-limit")
    with the iterations before it kept in the result and the log; that trial is not recorded."""
    from nanopos.errors import ActuatorLimitError

    class Rig:
        fs = 10_000.0

        def __init__(self):
            self.calls = 0

        def run_iteration(self, r, u):
            self.calls += 1
            if self.calls == 3:
                raise ActuatorLimitError("experiment exceeds actuator limits: DAC saturated on 4 samples "
                                         "(reduce the amplitude, or pass on_limit='warn' to simulate anyway)")
            return 0.5 * (r + u)

    ref = np.sin(np.linspace(0, 2 * np.pi, 50, endpoint=False)) * 1e-3
    res = IlcRun(Rig(), U.ClassicalIlc(F.phase_lead(0.5, 0)), ref, 10, log=tmp_path / "run.h5").run()
    assert res.stop_reason == "actuator-limit" and res.iterations == 2
    assert "iteration 2: experiment exceeds actuator limits: DAC saturated" in res.message
    assert "on_limit='warn'" not in res.message          # the library hint is not a CLI option
    assert read_log(tmp_path / "run.h5")["rms_error"].shape == (2,)
