"""The fast paths of the twin (issue 11 item 5) give what the general paths give.

* the loop kernel skips the plant's force and voltage inputs when the position-dependent actuator
  terms are off (they stay zero): checked against the kernel's general path, which multiplies
  every input, on the physics-composed XY plant;
* the physics XY twin re-scheduled along a trajectory caches per scheduling point (discrete
  matrices, the fitted static force, the noise model's current response): a run on warm caches is
  bit-identical to the same run recomputing everything at every call;
* run_batch runs its experiments concurrently: bit-identical to one thread, and a run exceeding
  the limits still raises.
Speed itself is measured by benchmarks/bench_sim.py, not here.
"""

import numba
import numpy as np
import pytest

from nanopos.errors import NanoposError
from nanopos.sim import SingleAxisTwin, XYTwin
from nanopos.sim.engine import loop_kernel

FS = 10_000.0


def _circle(n, diameter=2e-3, f=1.0, fade=0.5):
    t = np.arange(n) / FS
    w = 0.5 - 0.5 * np.cos(np.pi * np.minimum(t / fade, 1.0))
    R = diameter / 2
    return np.column_stack([R * np.cos(2 * np.pi * f * t) * w, R * np.sin(2 * np.pi * f * t) * w])


def _kernel(tw, rf, noise, nl_on, kt_poly, fr_poly):
    n, nch = rf.shape
    y, yt, u = np.empty((n, nch)), np.empty((n, nch)), np.empty((n, nch))
    aux = np.empty((n, tw._Cp.shape[0]))
    kappa, q2, _, lo, hi = tw._probe
    counts = loop_kernel(rf, np.zeros_like(rf), *noise, tw._Ac, tw._Bc, tw._Cc, tw._Dc, tw._xc.copy(),
                         tw._Ap, tw._Bp, tw._Cp, tw._xp.copy(), 1, tw._rlo, tw._rhi, True, False, np.zeros(nch),
                         tw.dac_step, tw.dac_limits[0], tw.dac_limits[1], np.full(nch, tw.amp.c2),
                         np.full(nch, tw.amp.c3), tw._rail(), nl_on, tw.plant.kt0.astype(float),
                         kt_poly, fr_poly, tw.encoder_step, q2, kappa, lo, hi, 1.0, y, yt, u, aux)
    return y, yt, u, aux, counts


def test_kernel_without_actuator_terms_matches_the_general_path():
    """nl_on=False (inactive inputs skipped) against nl_on=True with zero K_t(x) and reluctance
    polynomials (every input multiplied, the inactive ones by zero): the same loop, so the same
    records within floating-point rounding (fastmath may order the sums differently): 1e-12 of
    each signal's peak."""
    tw = XYTwin(seed=0, fidelity="physics")
    n = 8000
    rf = _circle(n)
    rng = np.random.default_rng(1)
    noise = [np.ascontiguousarray(rng.standard_normal((n, 2)) * s) for s in (1e-4, 2e-9, 1e-9, 1e-9)]
    assert tw._Bp.shape[1] == 6  # command, force, voltage inputs x 2 axes
    zero = np.zeros((2, 2))
    fast = _kernel(tw, rf, noise, False, zero, zero)
    general = _kernel(tw, rf, noise, True, zero, zero)
    for a, b in zip(fast[:4], general[:4]):
        assert np.all(np.isfinite(a))
        assert np.max(np.abs(a - b)) <= 1e-12 * np.max(np.abs(b))
    assert np.array_equal(fast[4], general[4])
    # the general path does use the force inputs: a constant reluctance force moves the stage
    pushed = _kernel(tw, rf, noise, True, zero, np.array([[0.5, 0.0], [0.0, 0.0]]))
    assert np.max(np.abs(pushed[1] - general[1])) > 1e-9


def _clear_caches(tw):
    tw._disc.clear()
    tw._per_point.clear()
    tw._xyp._cache.clear()
    tw._xyp._f0.clear()
    if hasattr(tw, "_iresp"):
        tw._iresp = None


def test_rescheduled_run_on_warm_caches_is_bit_identical_to_recomputing():
    n, block = 8000, 500                      # 0.8 s of a circle in 0.05 s calls: re-scheduled often
    r = _circle(n, diameter=4e-3, f=1.5)

    def run(tw, clear):
        tw.reset()
        out, points = [], set()
        for i in range(0, n, block):
            if clear:
                _clear_caches(tw)
            rec = tw.run_closed_loop(r[i:i + block])
            out.append(np.column_stack([rec.y, rec.y_true, rec.u, rec.current, rec.voltage]))
            points.add(tw.schedule_point)
        return np.vstack(out), points

    warm = XYTwin(seed=4, fidelity="physics")
    run(warm, False)                          # fills the caches
    a, points = run(warm, False)
    b, _ = run(XYTwin(seed=4, fidelity="physics"), True)
    assert len(points) > 4
    assert np.array_equal(a, b)


def test_batch_is_bit_identical_on_one_and_several_threads():
    t = np.arange(4000) / FS
    r = 1e-3 * np.sin(2 * np.pi * 2 * t) * (0.5 - 0.5 * np.cos(np.pi * np.minimum(t / 0.2, 1.0)))
    refs = [r, 0.5 * r, -r, 0.25 * r, np.zeros_like(r)]
    tw = SingleAxisTwin(seed=2, fidelity="full", feedforward=True)
    saved = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        serial = tw.run_batch(refs)
        numba.set_num_threads(saved)
        parallel = tw.run_batch(refs)
    finally:
        numba.set_num_threads(saved)
    for a, b in zip(serial, parallel):
        for name in ("y", "y_true", "u", "current", "voltage", "power", "r_loop"):
            assert np.array_equal(getattr(a, name), getattr(b, name))
        assert a.limits == b.limits
    assert tw.time == 0.0


def test_batch_run_beyond_the_limits_raises():
    r = 8e-3 * np.sin(2 * np.pi * 20 * np.arange(5000) / FS)
    with pytest.raises(NanoposError, match="limits"):
        SingleAxisTwin(seed=0).run_batch([0.1 * r, r, 0.1 * r])


@pytest.mark.parametrize("n", [1, 2, 3, 5000])
def test_current_drive_electrical_is_the_numpy_expression(n):
    """The compiled drive voltage / coil power of a current drive: exactly the numpy expressions
    (gradient at spacing dt, then R i + L di/dt + K_e v, and i^2 R) it replaced."""
    from nanopos.sim.engine import current_drive_electrical

    rng = np.random.default_rng(n)
    aux = rng.standard_normal((n, 8))
    cur, vel = aux[:, 2:4], aux[:, 4:6]           # strided views, as in the twin
    R, L, Ke, dt = np.array([3.1, 2.7]), np.array([2e-3, 1.5e-3]), np.array([11.12, 11.0]), 1e-4
    didt = np.gradient(cur, dt, axis=0) if n > 1 else np.zeros_like(cur)
    want_v = cur * R + didt * L + vel * Ke
    want_p = cur ** 2 * R
    volt, power = np.empty_like(cur), np.empty_like(cur)
    current_drive_electrical(cur, vel, R, L, Ke, dt, volt, power)
    assert np.array_equal(volt, want_v) and np.array_equal(power, want_p)
