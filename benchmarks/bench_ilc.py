"""ILC benchmark: one update (5,000 samples, 7th-order zero-phase Q, ZPETC L) and a 40-iteration experiment.

Ratios are against a straightforward scipy implementation run in the same process
(sosfilt of the advanced error through the causal ZPETC, then filtfilt for Q, per call).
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
    return {**grad, "ilc_update_ms": t_fast * 1e3, "scipy_update_ms": t_scipy * 1e3, "speedup_vs_scipy": t_scipy / t_fast,
            "experiment_40_iterations_s": t_exp, "experiment_backend": backend}


if __name__ == "__main__":
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        out = main()
    print(json.dumps(out))
