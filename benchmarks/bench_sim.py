"""Benchmark of the digital-twin engine (issue 5).

Prints controller samples per second of the full-fidelity single-axis and XY loops (end to
end through ``run_closed_loop``, and the compiled kernel alone on warm buffers) and the
speed-up against python-control's ``input_output_response`` running the *same* sampled
loop (ZOH plant, Tustin controller, DAC/encoder quantization, K_t(x) and distortion) as a
discrete-time nonlinear I/O system over a shorter horizon, in the same process.
The last line is one JSON object.

    .venv/bin/python benchmarks/bench_sim.py [--quick]
"""

from __future__ import annotations

import json
import sys
import time

import control
import numpy as np

from nanopos.sim import SingleAxisTwin, XYTwin


def _rate(twin, n: int, shape) -> float:
    r = np.zeros(shape(n))
    twin.run_closed_loop(r[:1000])  # compile / warm caches
    twin.reset()
    best = 0.0
    for _ in range(3):
        twin.reset()
        t0 = time.perf_counter()
        twin.run_closed_loop(r)
        best = max(best, n / (time.perf_counter() - t0))
    return best


def _kernel_rate(twin, n: int) -> float:
    """Samples/s of the compiled loop alone on warm (pre-touched) buffers, no Python wrapper."""
    from nanopos.sim.engine import loop_kernel

    nch = twin.nch
    z = np.zeros((n, nch))
    y, yt, u = np.empty((n, nch)), np.empty((n, nch)), np.empty((n, nch))
    aux = np.empty((n, twin._Cp.shape[0]))
    pl = twin.plant
    kappa, q2, _, lo, hi = twin._probe

    def call():
        return loop_kernel(z, z, z, z, z, z, twin._Ac, twin._Bc, twin._Cc, twin._Dc, twin._xc.copy(),
                           twin._Ap, twin._Bp, twin._Cp, twin._xp.copy(), 1, twin._rlo, twin._rhi, True, False,
                           np.zeros(nch), twin.dac_step, twin.dac_limits[0], twin.dac_limits[1],
                           np.full(nch, twin.amp.c2), np.full(nch, twin.amp.c3), twin._rail(), bool(pl.kt_poly.any()),
                           pl.kt0.astype(float), np.ascontiguousarray(pl.kt_poly, float),
                           np.ascontiguousarray(pl.fr_poly, float), twin.encoder_step, q2, kappa, lo, hi, 1.0,
                           y, yt, u, aux)

    call()
    best = 0.0
    for _ in range(3):
        t0 = time.perf_counter()
        call()
        best = max(best, n / (time.perf_counter() - t0))
    return best


def _python_control_loop(twin: SingleAxisTwin):
    """The twin's single-axis loop as a python-control discrete nonlinear system (same maths)."""
    Ap, Bp, Cp = twin._Ap, twin._Bp, twin._Cp
    Ac, Bc, Cc, Dc = twin._Ac, twin._Bc, twin._Cc, twin._Dc
    nxp, nxc = Ap.shape[0], Ac.shape[0]
    pl = twin.plant
    a1, a2 = pl.kt_poly[0]
    fr = pl.fr_poly[0]
    kt0 = pl.kt0[0]
    q1, dq = twin.encoder_step, twin.dac_step
    lo, hi = twin.dac_limits
    c2, c3 = twin.amp.c2, twin.amp.c3

    def upd(t, x, u, params):
        xp, xc = x[:nxp], x[nxp:]
        yp = Cp @ xp
        ym = q1 * np.round(yp[0] / q1)
        e = u[0] - ym
        v = (Cc @ xc + Dc[:, 0] * e)[0]
        v = min(max(dq * np.round(v / dq), lo), hi)
        xpos, cur = yp[0], yp[1]
        dk = a1 * xpos + a2 * xpos * xpos
        frc = fr[0] + fr[1] * xpos + fr[2] * xpos * xpos
        uin = np.array([v + c2 * v * v + c3 * v ** 3, kt0 * dk * cur + frc, -kt0 * dk * yp[2]])
        return np.concatenate([Ap @ xp + Bp @ uin, Ac @ xc + Bc[:, 0] * e])

    def out(t, x, u, params):
        return (Cp @ x[:nxp])[:1]

    return control.nlsys(upd, out, inputs=1, outputs=1, states=nxp + nxc, dt=twin.dt)


def main(quick: bool = False) -> dict:
    n1 = 500_000 if quick else 2_000_000
    n2 = 200_000 if quick else 1_000_000
    sa = SingleAxisTwin(seed=0, fidelity="full", noise=False)
    rate1 = _rate(sa, n1, lambda n: (n,))
    xy = XYTwin(seed=0, fidelity="full", noise=False)
    rate2 = _rate(xy, n2, lambda n: (n, 2))
    bt = SingleAxisTwin(seed=0, fidelity="full", noise=False)
    nb = n1 // 8
    bt.run_batch([np.zeros(1000)] * 2)
    t0 = time.perf_counter()
    bt.run_batch([np.zeros(nb)] * 8)
    rate_b = 8 * nb / (time.perf_counter() - t0)
    k1 = _kernel_rate(SingleAxisTwin(seed=0, fidelity="full", noise=False), n1)
    k2 = _kernel_rate(XYTwin(seed=0, fidelity="full", noise=False), n2)
    # python-control baseline on the same loop, shorter horizon
    sys_pc = _python_control_loop(SingleAxisTwin(seed=0, fidelity="full", noise=False))
    m = 2000 if quick else 5000
    T = np.arange(m) * 1e-4
    r = 1e-3 * np.sin(2 * np.pi * 2 * T)
    t0 = time.perf_counter()
    res = control.input_output_response(sys_pc, T, r)
    rate_pc = m / (time.perf_counter() - t0)
    # same loop in the twin (noise off) gives the same trajectory
    tw = SingleAxisTwin(seed=0, fidelity="full", noise=False)
    rec = tw.run_closed_loop(r)
    agree = float(np.max(np.abs(rec.y_true - np.asarray(res.outputs).ravel())))
    out = {"single_axis_samples_per_s": rate1, "xy_samples_per_s": rate2,
           "single_axis_kernel_samples_per_s": k1, "single_axis_batch8_samples_per_s": rate_b, "xy_kernel_samples_per_s": k2,
           "python_control_samples_per_s": rate_pc, "speedup_vs_python_control": rate1 / rate_pc,
           "single_axis_real_time_factor": rate1 / 1e4, "xy_real_time_factor": rate2 / 1e4,
           "max_trajectory_difference_m": agree,
           "targets": {"single_axis_samples_per_s": 5e6, "xy_samples_per_s": 1e6, "speedup_vs_python_control": 1000}}
    print(f"single-axis full loop : {rate1:12.4g} samples/s ({rate1 / 1e4:.0f}x real time), end to end")
    print(f"XY full loop          : {rate2:12.4g} samples/s ({rate2 / 1e4:.0f}x real time), end to end")
    print(f"batch of 8 (parallel) : {rate_b:12.4g} samples/s (single-axis, all cores)")
    print(f"kernel alone (warm)   : {k1:12.4g} / {k2:.4g} samples/s (single-axis / XY; excludes allocation,")
    print("                        noise generation and post-processing)")
    print(f"python-control loop   : {rate_pc:12.4g} samples/s  -> speed-up {rate1 / rate_pc:.0f}x")
    print(f"same-trajectory check : max |y_twin - y_python_control| = {agree:.3g} m")
    print(json.dumps(out))
    return out


if __name__ == "__main__":
    main("--quick" in sys.argv)
