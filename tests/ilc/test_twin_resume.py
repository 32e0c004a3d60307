"""Exact resume of an interrupted ILC run on the digital twin (rig state logged as arrays)."""

import h5py
import numpy as np
import pytest

from nanopos.control.ilc import experiments as X
from nanopos.control.ilc import filters as F
from nanopos.control.ilc import update as U
from nanopos.control.ilc.runner import IlcRun, read_log
from nanopos.sim.ilc_experiments import make_rig

FS = 10_000.0


def _single_axis(seed=7):
    rig = make_rig("single_axis", "twin", seed, 0.63)      # noise on, F(s) on, full fidelity
    assert rig.noise and rig.seed == seed
    law = U.ClassicalIlc(F.phase_lead(0.5, 6, FS), F.butterworth_q(7, 400.0, FS))
    r = 1e-3 * np.sin(2 * np.pi * 5.0 * np.arange(2000) / FS)
    return rig, law, r


def _xy(seed=7):
    rig = make_rig("xy", "twin", seed, 1.0)
    ref = X.xy_sine_reference(0.5e-3, 5.0, FS)
    return rig, X.xy_law(q_cutoff_hz=200.0), ref


class _NoState:
    """The same twin, hiding its state API (a rig that can only be warmed up again)."""

    def __init__(self, twin):
        self.twin, self.fs = twin, twin.fs

    def run_iteration(self, reference, ilc_input):
        return self.twin.run_iteration(reference, ilc_input)


@pytest.mark.parametrize("setup", [_single_axis, _xy], ids=["single_axis", "xy"])
def test_interrupted_twin_run_resumes_identically(tmp_path, setup):
    n = 6
    rig, law, r = setup()
    full = tmp_path / "full.h5"
    IlcRun(rig, law, r, n, log=full, warmup_iterations=1, diverge_after=None).run()
    rig2, law2, _ = setup()
    part = tmp_path / "part.h5"
    res = IlcRun(rig2, law2, r, n, log=part, warmup_iterations=1,
                 diverge_after=None).run(callback=lambda j, rms: j < 2)
    assert res.stop_reason == "interrupted" and res.iterations == 3
    with h5py.File(part) as f:                          # the twin's state is logged as arrays, per iteration
        assert sorted(f["rig_states"]) == ["0", "1", "2"]
        assert {"xc", "xp", "rng_words"} <= set(f["rig_states/2"])
    rig3, law3, _ = setup()                              # a fresh process: new twin, state from the log
    res3 = IlcRun.resume(rig3, law3, part, n, diverge_after=None).run()
    assert res3.completed and res3.iterations == n
    a, b = read_log(full), read_log(part)
    for key in ("u", "e", "y", "rms_error"):
        assert np.array_equal(a[key], b[key]), key
    assert np.all(np.diff(a["rms_error"][:3]) < 0)      # it is learning

    # without the logged state the resumed run is only approximately the same (noise and transients)
    plain = tmp_path / "plain.h5"
    rig4, law4, _ = setup()
    IlcRun(_NoState(rig4), law4, r, n, log=plain, warmup_iterations=1,
           diverge_after=None).run(callback=lambda j, rms: j < 2)
    rig5, law5, _ = setup()
    IlcRun.resume(_NoState(rig5), law5, plain, n, diverge_after=None).run()
    c = read_log(plain)
    assert np.array_equal(a["e"][:3], c["e"][:3])
    assert not np.array_equal(a["e"][3:], c["e"][3:])
