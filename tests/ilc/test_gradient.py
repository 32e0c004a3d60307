"""Gradient (adjoint) and model-free ILC, contour references and the path contour error."""

import warnings

import control
import numpy as np
import pytest
import scipy.signal as sps
from scipy.linalg import toeplitz

from nanopos.control.ilc import gradient as GR
from nanopos.control.ilc import rig as R
from nanopos.control.ilc import waveforms as W
from nanopos.control.ilc.runner import IlcRun
from nanopos.errors import NanoposError
from nanopos.sim import metrics as M

DT = 1e-4


def _sys(b, a):
    return control.tf(b, a, DT)


def _lower_toeplitz(g, n):
    imp = np.zeros(n)
    imp[0] = 1.0
    return toeplitz(GR.LiftedModel(g, 1 / DT).apply(imp, "pad"), np.zeros(n))


G11, G22 = _sys([0.0, 0.3, 0.1], [1.0, -0.9, 0.2]), _sys([0.0, 0.5], [1.0, -0.6])
G12, G21 = _sys([0.0, 0.2], [1.0, -0.5]), _sys([0.0, 0.0, -0.1], [1.0, -0.3])   # G12 != G21


def test_time_reversed_adjoint_equals_dense_transpose():
    n = 200
    e = np.random.default_rng(0).normal(size=n)
    G = _lower_toeplitz(G11, n)
    adj = GR.time_reversed_adjoint(G11, e, "pad", 1 / DT)
    assert np.max(np.abs(adj - G.T @ e)) < 1e-12 * np.max(np.abs(G.T @ e))
    m = GR.LiftedModel(G11, 1 / DT)
    Gc = np.column_stack([m.apply(np.eye(n)[:, k], "periodic") for k in range(n)])
    assert np.max(np.abs(m.adjoint(e, "periodic") - Gc.T @ e)) < 1e-12


def test_mimo_adjoint_swaps_cross_terms():
    n = 120
    chans = [[G11, G12], [G21, G22]]
    blocks = [[_lower_toeplitz(g, n) for g in row] for row in chans]
    G = np.block(blocks)
    e = np.random.default_rng(1).normal(size=(n, 2))
    adj = GR.LiftedModel(chans, 1 / DT).adjoint(e, "pad")
    want = (G.T @ e.T.ravel()).reshape(2, n).T
    assert np.max(np.abs(adj - want)) < 1e-12
    # without the swap (J G_ab J at (a, b)) the result differs by the cross terms
    no_swap = np.column_stack([(blocks[0][0].T @ e[:, 0] + blocks[0][1].T @ e[:, 1]),
                               (blocks[1][0].T @ e[:, 0] + blocks[1][1].T @ e[:, 1])])
    assert np.max(np.abs(adj - no_swap)) > 1e-3


def _run(rig, law, ref, iterations, mode="reset"):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        run = IlcRun(rig, law, ref, iterations, trial_mode=mode, diverge_after=None)
        return run.run().rms_error, run


def _loop():
    T, S, F = R.single_axis_loop(loop_gain_factor=0.63)
    t = np.arange(2000) * DT
    return T, S, F, 1e-3 * (1 - np.cos(2 * np.pi * 5 * t))


def test_gradient_monotonic_inside_condition_refused_and_divergent_outside():
    T, S, F, ref = _loop()
    rms, _ = _run(R.LinearLoopRig(T, S, F), GR.GradientIlc(T, beta=1.5), ref, 15)
    assert np.all(np.diff(rms) <= 1e-15) and rms[-1] < 0.05 * rms[0]
    with pytest.raises(NanoposError, match="0 < beta < 2"):
        GR.GradientIlc(T, beta=2.5)
    bad = GR.GradientIlc(T, beta=2.5, check=False)
    assert bad.criterion() > 1.0
    rms, _ = _run(R.LinearLoopRig(T, S, F), bad, ref, 40)
    assert rms[-1] > rms[0]


def test_model_free_converges_on_linear_rig_in_reset_mode():
    T, S, F, ref = _loop()
    rms, run = _run(R.LinearLoopRig(T, S, F), GR.ModelFreeIlc(), ref, 8)
    assert np.all(np.diff(rms) < 0) and rms[-1] < 1e-2 * rms[0]
    assert run.extra_trials == 2 * 7 + 2              # adjoint + line-search trial per update
    with pytest.raises(NanoposError, match="reset"):
        IlcRun(R.LinearLoopRig(T, S, F), GR.ModelFreeIlc(), ref, 3, trial_mode="settle")


class _CoupledRig:
    """A coupled 2x2 LTI rig from rest (sosfilt per channel) for the model-free MIMO test."""

    fs = 1 / DT

    def __init__(self, chans):
        self.m = GR.LiftedModel(chans, self.fs)

    def rest(self):
        pass

    def run_iteration(self, reference, u):
        return self.m.apply(np.asarray(reference) + np.asarray(u), "pad")


def test_model_free_mimo_adjoint_trial_matches_model():
    chans = [[G11, G12], [G21, G22]]
    rig = _CoupledRig(chans)
    e = np.random.default_rng(2).normal(size=(150, 2))
    want = rig.m.adjoint(e, "pad")
    g, used = GR._measured_adjoint(e, lambda v: rig.run_iteration(np.zeros_like(v), v), True)
    assert used == 4 and np.max(np.abs(g - want)) < 1e-12
    g1, _ = GR._measured_adjoint(e, lambda v: rig.run_iteration(np.zeros_like(v), v), False)
    assert np.max(np.abs(g1 - want)) > 1e-3
    t = np.arange(150) * DT
    ref = np.column_stack([1 - np.cos(2 * np.pi * 200 * t), np.sin(np.pi * 100 * t) ** 2]) * 1e-3
    rms, _ = _run(rig, GR.ModelFreeIlc(1 / DT), ref, 6)
    assert np.all(np.diff(rms) < 0) and rms[-1] < 0.2 * rms[0]


@pytest.mark.parametrize("path", [W.rounded_square(2e-3, 0.2e-3, 10e-3), W.figure_eight(2e-3, 0.2e-3, 10e-3)])
def test_contour_references_periodic_with_continuous_velocity(path):
    fs = 10_000.0
    v = np.diff(np.vstack([path, path[:1]]), axis=0) * fs            # includes the wrap-around step
    acc = np.diff(np.vstack([v, v[:1]]), axis=0) * fs
    speed = np.linalg.norm(v, axis=1)
    assert speed.max() < 10.01e-3 and speed.min() > 0
    assert np.linalg.norm(acc, axis=1).max() < 1.01 * (10e-3) ** 2 / 0.2e-3   # v²/ρ bounds the acceleration
    assert np.linalg.norm(v[-1] - v[0]) < 0.01 * speed.max()               # velocity continuous across the lap


def test_path_contour_error_equals_circle_metric():
    c = W.circle(2e-3, 2.0)
    rng = np.random.default_rng(0)
    pts = c * (1 + rng.normal(size=(c.shape[0], 1)) * 1e-5)
    assert np.max(np.abs(M.path_contour_error(pts, c) - M.contour_error(pts, radius=1e-3))) < 1e-12
