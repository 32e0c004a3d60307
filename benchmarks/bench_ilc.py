"""ILC benchmark: one update (5,000 samples, 7th-order zero-phase Q, ZPETC L), a 40-iteration experiment,
one gradient-ILC update and one constrained (QP) update (N = 20,000, key ``constrained_update_s``).

Ratios are against a straightforward scipy implementation run in the same process
(sosfilt of the advanced error through the causal ZPETC, then filtfilt for Q, per call); the
constrained update's against the earlier dense active-set solver on three periods (N = 1500).
The last line printed is one JSON object.
"""

from __future__ import annotations

import json
import time
import warnings

import numpy as np
import scipy.signal as sps


def _best(fn, repeat: int = 7, number: int = 200) -> float:
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        best = min(best, (time.perf_counter() - t0) / number)
    return best


def _gradient_update(T, L, Q, fs: float, n: int = 20_000) -> dict:
    """One gradient-ILC update (time-reversed adjoint, N = 20,000, one core) vs the classical update."""
    from nanopos.control.ilc import gradient as GR
    from nanopos.control.ilc import update as U

    rng = np.random.default_rng(1)
    u, e = rng.normal(size=n) * 1e-6, rng.normal(size=n) * 1e-8
    grad = GR.GradientIlc(T, fs, 1.0, Q, boundary="pad")
    classical = U.ClassicalIlc(L, Q, boundary="pad")
    grad.update([u], [e])
    classical.update([u], [e])
    t_g = _best(lambda: grad.update([u], [e]), repeat=5, number=10)
    t_c = _best(lambda: classical.update([u], [e]), repeat=5, number=10)
    print(f"gradient ILC update, {n} samples (trial from rest): {t_g * 1e3:.2f} ms vs classical "
          f"Q[u + L e] {t_c * 1e3:.2f} ms")
    return {"gradient_update_s": t_g, "classical_update_pad_s": t_c, "gradient_update_samples": n}


def _constrained_update(fs: float, n: int = 20_000) -> dict:
    """One constrained ILC update (issue 13 item 6): N = 20,000 periodic, the 4 mm band-limited
    triangle at 20 Hz (2 s, 40 periods) on the single axis, limits at 0.97x the command and 0.9x the
    slew of the unconstrained optimum's peaks (thousands of active rows); also N = 500, 1500, 5000
    (1, 3, 10 periods) and N = 20,000 from rest (first period faded in, the limits from the
    middle half of the trial).  Times are the best of a few calls after the first (the first also
    computes the paths' responses on the N-point grid, cached in the PathModel).  Baseline, same
    process: the earlier dense active-set solver (``method="dense"``) at N = 1500 (about 1 s); its
    time grows as about N^2.5 (159 s at N = 5000), so it is not run at N = 20,000."""
    from nanopos.control.ilc import constrained as K
    from nanopos.control.ilc import waveforms as W

    paths = K.system_paths("single-axis", 0.63)
    one = W.band_limited_triangle(20.0, 2e-3, None, 4e-3, fs).x

    def case(m, periodic=True):
        ref = np.tile(one, m // one.size)
        if not periodic:
            ref[:one.size] *= 0.5 * (1 - np.cos(np.pi * np.arange(one.size) / one.size))
        e = ref - paths.apply("output", ref, periodic)
        u0 = np.zeros(m)
        free = K.constrained_step(u0, e, paths, K.IlcConstraints(), reference=ref, periodic=periodic).u_next
        v = paths.offsets(ref, periodic)["command_v"] + paths.apply("command", free, periodic)
        du = np.diff(np.append(free, free[0])) if periodic else np.append(np.diff(free), 0.0)
        mid = slice(None) if periodic else slice(m // 4, 3 * m // 4)
        lim = K.IlcConstraints(command_max_v=0.97 * np.max(np.abs(v[mid])),
                               slew_max_m_per_s=0.9 * np.max(np.abs(du[mid])) * fs)
        return lambda method="auto": K.constrained_step(u0, e, paths, lim, reference=ref, periodic=periodic,
                                                        method=method)

    out, res = {}, {}
    for m in (500, 1500, 5000, n):
        step = case(m)
        t0 = time.perf_counter()
        res[m] = step()                                   # JIT (numba cache) and the response cache
        first = time.perf_counter() - t0
        out[m] = _best(step, repeat=3, number=1)
        print(f"constrained ILC update, N = {m} periodic: {out[m]:.3f} s (first call {first:.3f} s); {res[m].status}")
    c0 = time.process_time()
    res[n] = case(n)()
    cpu = time.process_time() - c0
    t_dense = _best(lambda: case(1500)("dense"), repeat=2, number=1)
    rest = case(n, periodic=False)
    rest()
    t_rest = _best(rest, repeat=2, number=1)
    r_rest = rest()
    worst = max(max(r.violation.values()) for r in (*res.values(), r_rest))
    print(f"constrained ILC update, N = {n} from rest: {t_rest:.3f} s; {r_rest.status}")
    print(f"constrained ILC update, N = {n}: {out[n]:.3f} s wall, {cpu:.3f} s cpu (one core); worst limit "
          f"excess {worst:.1e} of the limit; N = 1500: {out[1500] * 1e3:.1f} ms vs the earlier dense "
          f"active-set solver {t_dense * 1e3:.1f} ms: x{t_dense / out[1500]:.1f}")
    return {"constrained_update_s": out[n], "constrained_update_samples": n,
            "constrained_update_iterations": res[n].iterations, "constrained_update_gap": res[n].gap,
            "constrained_update_500_s": out[500], "constrained_update_5000_s": out[5000],
            "constrained_update_rest_s": t_rest, "constrained_update_worst_excess": worst,
            "constrained_update_1500_s": out[1500], "constrained_dense_1500_s": t_dense,
            "constrained_speedup_vs_dense_1500": t_dense / out[1500]}


def main() -> dict:
    from nanopos.control.ilc import experiments as X
    from nanopos.control.ilc import filters as F
    from nanopos.control.ilc import rig as R
    from nanopos.control.ilc import update as U
    from nanopos.sim import ilc_experiments as SX

    fs, n = 10_000.0, 5000
    Ty, _ = R.xy_axis_loop(fs)
    L = F.zpetc(Ty, 0.5)
    Q = F.butterworth_q(7, 200.0, fs)
    law = U.ClassicalIlc(L, Q)
    rng = np.random.default_rng(0)
    u, e = rng.normal(size=n) * 1e-6, rng.normal(size=n) * 1e-8
    law.update([u], [e])                                   # warm the response cache
    t_fast = _best(lambda: law.update([u], [e]))

    sos_l = L.sos
    bq, aq = sps.butter(7, 200.0, fs=fs)
    m = L.lead

    def scipy_update():
        le = sps.sosfilt(sos_l, np.roll(e, -m))
        return sps.filtfilt(bq, aq, u + le)

    t_scipy = _best(scipy_update, number=50)
    # the two agree away from the record ends (filtfilt pads, the FFT law is periodic)
    d = np.max(np.abs(scipy_update()[1000:-1000] - law.update([u], [e])[1000:-1000]))

    # 40-iteration single-axis experiment on the twin
    backend = "twin"
    r = X.sine_reference(4e-3, 2.0, fs)
    kfc = X.reconciling_loop_gain_factor()
    X.run_experiment(SX.make_rig("single_axis", backend, 0, kfc), X.single_axis_law(), r, 2)   # JIT warm-up
    t0 = time.perf_counter()
    ex = X.run_experiment(SX.make_rig("single_axis", backend, 0, kfc), X.single_axis_law(), r, 40)
    t_exp = time.perf_counter() - t0
    print(f"ILC update, 5000 samples, ZPETC L ({L.zeros.size} zeros) + 7th-order zero-phase Q: "
          f"{t_fast * 1e3:.4f} ms (FFT law) vs {t_scipy * 1e3:.4f} ms (scipy sosfilt + filtfilt): "
          f"x{t_scipy / t_fast:.1f}; max interior difference {d:.2e} m")
    print(f"40-iteration experiment on {backend}: {t_exp:.3f} s (final RMS {ex.rms_error[-1] * 1e9:.1f} nm)")
    grad = _gradient_update(Ty, L, Q, fs)
    con = _constrained_update(fs)
    return {**grad, **con, "ilc_update_ms": t_fast * 1e3, "scipy_update_ms": t_scipy * 1e3, "speedup_vs_scipy": t_scipy / t_fast,
            "experiment_40_iterations_s": t_exp, "experiment_backend": backend}


if __name__ == "__main__":
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        out = main()
    print(json.dumps(out))
