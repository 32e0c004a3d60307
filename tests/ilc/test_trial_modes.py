"""Trial modes (issue #13 item 1): reset, settle and periodic trials, each held against its analysis.

The loop: a two-mode flexure plant (60 Hz, ζ = 0.02 and 900 Hz, ζ = 0.01, 1 µm/V static) under a
lead-lag + notch controller (lead 50-450 Hz, lag zero 5.5 Hz / pole 0.275 Hz, notch at 900 Hz,
crossover 150 Hz), sampled at 10 kHz: its slowest closed-loop pole is 0.9977 (43 ms, 1 %
settling 198 ms).  The law ClassicalIlc(zpetc(T, 0.8), butterworth_q(4, 1000 Hz)) has
max|Q(1 - LT)| = 0.227.  The trial is one period of a 10 Hz, 100 µm sine (100 ms).
"""

import warnings

import control
import numpy as np
import pytest

from nanopos.control.ilc import analysis as A
from nanopos.control.ilc import filters as F
from nanopos.control.ilc import rig as R
from nanopos.control.ilc import update as U
from nanopos.control.ilc.runner import IlcRun, read_log
from nanopos.errors import NanoposError

FS = 10_000.0
N = 1000
TRIALS = 10


def example_loop():
    """(T, S) of the lead-lag + notch loop on the two-mode plant, sampled at 10 kHz."""
    s = control.tf("s")
    w1, w2, wc = 2 * np.pi * 60.0, 2 * np.pi * 900.0, 2 * np.pi * 150.0
    P = 1e-6 * (w1 ** 2 / (s ** 2 + 2 * 0.02 * w1 * s + w1 ** 2) + 0.02 * w2 ** 2 / (s ** 2 + 2 * 0.01 * w2 * s + w2 ** 2))
    lead = (s / (wc / 3) + 1) / (s / (wc * 3) + 1)
    lag = (s + 2 * np.pi * 5.5) / (s + 2 * np.pi * 5.5 / 20)
    notch = (s ** 2 + 2 * 0.02 * w2 * s + w2 ** 2) / (s ** 2 + 2 * 0.5 * w2 * s + w2 ** 2)
    C0 = lead * lag * notch
    C = C0 / abs((P * C0)(1j * wc))
    return R.closed_loop(P, C, FS)


@pytest.fixture(scope="module")
def loop():
    T, S = example_loop()
    law = U.ClassicalIlc(F.zpetc(T, 0.8), F.butterworth_q(4, 1000.0, FS))
    r = 1e-4 * np.sin(2 * np.pi * 10.0 * np.arange(N) / FS)
    crit = A.convergence_criterion(T, law.L, law.Q).max_value
    return T, S, law, r, crit


def _run(loop, mode, settle=0, **kw):
    T, S, law, r, _ = loop
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        run = IlcRun(R.LinearLoopRig(T, S, fs=FS), law, r, TRIALS, warmup_iterations=1, diverge_after=None,
                     trial_mode=mode, settle_periods=settle, **kw)
        res = run.run()
    slow = [w for w in caught if issubclass(w.category, RuntimeWarning) and "settles" in str(w.message)]
    return res.rms_error, slow


def test_example_loop_is_slow_and_its_criterion_monotonic(loop):
    T, _, _, _, crit = loop
    assert np.max(np.abs(control.poles(T))) == pytest.approx(0.9977, abs=1e-4)
    assert A.settling_time(T) == pytest.approx(0.198, abs=0.002)          # 1 %: 4.6 x 43 ms
    assert 0.2 < crit < 0.25


def test_back_to_back_without_settling_is_not_monotonic_and_warns(loop):
    rms, slow = _run(loop, "settle", 0)
    assert len(slow) == 1
    msg = str(slow[0].message)
    assert "'settle'" in msg and "198" in msg and "100 ms trial" in msg
    assert np.any(np.diff(rms) > 0)                       # the error grows in some trials
    cov = A.trial_coupling("settle", A.settling_time(loop[0]), N / FS, 0)
    assert not cov.covered and "does not describe" in cov.statement


def test_settle_mode_converges_at_the_criterion_rate(loop):
    crit = loop[4]
    rms, slow = _run(loop, "settle", 2)                  # 2 x 100 ms covers the 198 ms settling
    assert not slow
    assert A.trial_coupling("settle", A.settling_time(loop[0]), N / FS, 2).covered
    assert np.all(np.diff(rms) < 0)                       # decreases every trial
    ratios = rms[1:6] / rms[:5]
    assert np.all(ratios < 1.05 * crit)                   # at most the criterion per trial
    assert rms[5] < 1e-3 * rms[0]                         # below 0.1 % within 5 trials


def test_settle_mode_with_too_few_periods_warns(loop):
    _, slow = _run(loop, "settle", 1)
    assert len(slow) == 1 and "settle_periods >= 2" in str(slow[0].message)


def test_reset_mode_converges_monotonically(loop):
    rms, slow = _run(loop, "reset")
    assert not slow
    assert np.all(np.diff(rms) <= 1e-9 * rms[0])          # never grows
    assert rms[4] < 0.005 * rms[0]                        # below 0.5 % within 4 trials (finite-trial floor)


def test_periodic_mode_converges_every_two_periods_at_the_criterion_rate(loop):
    crit = loop[4]
    rms, slow = _run(loop, "periodic")
    assert not slow
    assert A.trial_coupling("periodic", A.settling_time(loop[0]), N / FS).covered
    assert np.all(rms[2:] <= 1.05 * crit * rms[:-2])      # the stream recursion e(t) = Q(1-LT) e(t - 2N)
    assert np.all(rms[1:] <= 1.1 * rms[:-1])              # never grows by more than 10 % between trials
    assert rms[-1] < 1e-3 * rms[0]                        # below 0.1 % within 10 trials


def test_periodic_stream_update_equals_circular_law_in_steady_state(loop):
    _, _, law, r, _ = loop
    rng = np.random.default_rng(1)
    u, e = rng.normal(size=N), rng.normal(size=N)
    stream = U.PeriodicStreamIlc(law)
    # the same period recorded again and again (periodic steady state): stream = circular law
    np.testing.assert_allclose(stream.update([u] * 5, [e] * 5), law.update([u], [e]), atol=1e-10)
    np.testing.assert_allclose(stream.update([u], [e]), law.update([u], [e]), atol=0)
    with pytest.raises(NanoposError, match="periodic trial mode needs"):
        U.PeriodicStreamIlc(U.NormOptimalIlc(loop[0], FS))


def test_trial_mode_is_part_of_the_log_identity(loop, tmp_path):
    T, S, law, r, _ = loop
    log = tmp_path / "run.h5"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        IlcRun(R.LinearLoopRig(T, S, fs=FS), law, r, 3, log=log, trial_mode="periodic").run()
        assert read_log(log)["attrs"]["trial_mode"] == "periodic"
        with pytest.raises(NanoposError, match="the trial mode .* is 'periodic' in the log but 'settle'"):
            IlcRun.resume(R.LinearLoopRig(T, S, fs=FS), law, log, 5, trial_mode="settle").run()
        res = IlcRun.resume(R.LinearLoopRig(T, S, fs=FS), law, log, 5).run()      # mode from the log
        assert res.iterations == 5
        log2 = tmp_path / "settle.h5"
        IlcRun(R.LinearLoopRig(T, S, fs=FS), law, r, 2, log=log2, trial_mode="settle", settle_periods=2).run()
        with pytest.raises(NanoposError, match="the settle periods .* is 2 in the log but 3"):
            IlcRun.resume(R.LinearLoopRig(T, S, fs=FS), law, log2, 4, trial_mode="settle", settle_periods=3).run()


def test_bad_trial_modes_are_refused(loop):
    T, S, law, r, _ = loop
    rig = R.LinearLoopRig(T, S, fs=FS)
    with pytest.raises(NanoposError, match="trial mode must be one of"):
        IlcRun(rig, law, r, 2, trial_mode="continuous")
    with pytest.raises(NanoposError, match="settle trial mode only"):
        IlcRun(rig, law, r, 2, trial_mode="reset", settle_periods=2)


def test_twin_rest_keeps_the_noise_going():
    from nanopos.sim.ilc_experiments import make_rig

    twin = make_rig("single-axis", "twin", seed=4)
    r = 1e-4 * np.sin(2 * np.pi * 10.0 * np.arange(N) / FS)
    a = twin.run_iteration(r, np.zeros(N))
    twin.rest()
    b = twin.run_iteration(r, np.zeros(N))
    twin.reset()
    c = twin.run_iteration(r, np.zeros(N))
    assert np.array_equal(a, c)                            # reset restarts the noise
    assert not np.array_equal(a, b)                        # rest does not
    assert np.max(np.abs(a - b)) < 1e-6                    # but both start from rest


def test_config_file_trial_mode(tmp_path):
    from nanopos.control.ilc import io as IO

    cfg = tmp_path / "ilc.toml"
    cfg.write_text('fs_hz = 10000.0\nn_samples = 100\ntrial_mode = "reset"\n')
    c = IO.load_config(cfg)
    assert c.trial_mode == "reset" and c.boundary == "pad" and c.build_law().boundary == "pad"
    cfg.write_text('fs_hz = 10000.0\nn_samples = 100\ntrial_mode = "reset"\nboundary = "periodic"\n')
    with pytest.raises(NanoposError, match="boundary"):
        IO.load_config(cfg)
    cfg.write_text('fs_hz = 10000.0\nn_samples = 100\ntrial_mode = "periodic"\n')
    with pytest.raises(NanoposError, match="stream update"):
        IO.load_config(cfg)
    cfg.write_text('fs_hz = 10000.0\nn_samples = 100\ntrial_mode = "rest"\n')
    with pytest.raises(NanoposError, match="trial_mode must be one of"):
        IO.load_config(cfg)
    assert IO.load_config.__module__ and 'trial_mode = "settle"' in IO.config_template()


def test_cli_run_trial_mode_is_logged_and_checked_on_resume(tmp_path, capsys):
    from nanopos.cli.main import main

    log = tmp_path / "run.h5"
    base = ["ilc", "run", "--backend", "linear", "--frequency-hz", "5", "--log", str(log)]
    assert main(base + ["--iterations", "2", "--trial-mode", "settle", "--settle-periods", "1", "--json"]) == 0
    attrs = read_log(log)["attrs"]
    assert attrs["trial_mode"] == "settle" and int(attrs["settle_periods"]) == 1
    capsys.readouterr()
    assert main(base + ["--iterations", "3", "--resume", "--trial-mode", "reset"]) != 0
    assert "trial mode (--trial-mode)" in capsys.readouterr().err
    assert main(base + ["--iterations", "3", "--force", "--trial-mode", "bogus"]) != 0
    assert "--trial-mode must be one of" in capsys.readouterr().err
