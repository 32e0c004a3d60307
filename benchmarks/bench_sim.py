"""Benchmark of the digital-twin engine (issue 5).

Prints controller samples per second of the full-fidelity single-axis and XY loops (end to
end through ``run_closed_loop``, and the compiled kernel alone on warm buffers) and the
speed-up against python-control's ``input_output_response`` running the *same* sampled
loop (ZOH plant, Tustin controller, DAC/encoder quantization, K_t(x) and distortion) as a
discrete-time nonlinear I/O system over a shorter horizon, in the same process.

Issue 11 item 5 adds: ``xy_physical_samples_per_s``, the physics-composed XY twin
(``XYTwin(fidelity="physics")``, noise on) running a 2 mm, 1 Hz circle for 2 s through
``run_closed_loop`` on one numba thread, warm (``xy_physical_blocks_samples_per_s``: the same
circle as 0.1 s calls, re-scheduled at every call); and ``batch_speedup_vs_one_core``, the
samples/s of an 8-run single-axis ``run_batch`` on all numba threads over those of one run of
the same total length on one thread.  On a shared machine the wall-clock ratio follows the
other processes' load, so CPU times come with it: ``batch_speedup_cpu_estimate`` is the one-run
CPU time over max(main-thread CPU, total CPU / threads) of the batch, the wall time the batch
would take on otherwise idle cores (``batch_parallel_speedup_cpu_estimate``: the batch's own total
CPU time over that, i.e. against the same work on one thread); ``xy_physical_cpu_samples_per_s``
counts per CPU second; ``load_average`` is /proc/loadavg at the start and the end.
The last line is one JSON object.

    .venv/bin/python benchmarks/bench_sim.py [--quick]
"""

from __future__ import annotations

import json
import os
import sys
import time

import control
import numba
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


def _loadavg() -> list[float] | None:
    try:
        with open("/proc/loadavg") as f:
            return [float(x) for x in f.read().split()[:3]]
    except OSError:
        return None


def _circle(n: int, fs: float, diameter: float = 2e-3, frequency: float = 1.0, fade_s: float = 0.5) -> np.ndarray:
    t = np.arange(n) / fs
    fade = 0.5 - 0.5 * np.cos(np.pi * np.minimum(t / fade_s, 1.0))
    R = diameter / 2
    return np.column_stack([R * np.cos(2 * np.pi * frequency * t) * fade, R * np.sin(2 * np.pi * frequency * t) * fade])


def _one_thread(fn):
    """Run ``fn`` on one numba thread (the one-core figures), restoring the thread count."""
    saved = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        return fn()
    finally:
        numba.set_num_threads(saved)


def _xy_physical_rate(seconds: float, block_s: float | None = None) -> tuple[float, float]:
    """Samples/s of XYTwin(fidelity="physics") over a 2 mm 1 Hz circle (one call, or calls of
    ``block_s``) on one thread, warm: (per wall-clock second, per CPU second), best of 3."""
    tw = XYTwin(seed=0, fidelity="physics")
    n = int(round(seconds * tw.fs))
    r = _circle(n, tw.fs)
    m = n if block_s is None else int(round(block_s * tw.fs))

    def run():
        tw.reset()
        t0, c0 = time.perf_counter(), time.process_time()
        for i in range(0, n, m):
            tw.run_closed_loop(r[i:i + m])
        return n / (time.perf_counter() - t0), n / max(time.process_time() - c0, 1e-9)

    run()  # compile and linearise at the points this circle visits
    rows = _one_thread(lambda: [run() for _ in range(3)])
    return max(w for w, _ in rows), max(c for _, c in rows)


def _batch_speedup(n_total: int, batch: int = 8, repeats: int = 3) -> dict:
    """One single-axis run of n_total samples on one thread against a batch of ``batch`` runs of
    n_total / batch samples on all numba threads: best-of wall-clock rates, CPU times and load."""
    one = SingleAxisTwin(seed=0, fidelity="full", noise=False)
    bt = SingleAxisTwin(seed=0, fidelity="full", noise=False)
    nb = n_total // batch
    one.run_closed_loop(np.zeros(1000))
    bt.run_batch([np.zeros(1000)] * 2)
    threads = numba.get_num_threads()
    rows = []
    for _ in range(repeats):
        load = _loadavg()

        def single():
            one.reset()
            t0, c0 = time.perf_counter(), time.process_time()
            one.run_closed_loop(np.zeros(n_total))
            return time.perf_counter() - t0, time.process_time() - c0

        w1, c1 = _one_thread(single)
        t0, c0, m0 = time.perf_counter(), time.process_time(), time.thread_time()
        bt.run_batch([np.zeros(nb)] * batch)
        wb, cb, mb = time.perf_counter() - t0, time.process_time() - c0, time.thread_time() - m0
        rows.append({"load_average": load, "one_wall_s": w1, "one_cpu_s": c1, "batch_wall_s": wb,
                     "batch_cpu_s": cb, "batch_main_thread_cpu_s": mb,
                     "wall_ratio": (w1 / n_total) / (wb / (nb * batch)),
                     "cpu_estimate": (c1 / n_total) / (max(mb, cb / threads) / (nb * batch)),
                     "batch_parallel_speedup_cpu": cb / max(mb, cb / threads)})
    rate_one = max(n_total / r["one_wall_s"] for r in rows)
    rate_batch = max(nb * batch / r["batch_wall_s"] for r in rows)
    return {"one_run_one_core_samples_per_s": rate_one, "batch_samples_per_s": rate_batch,
            "speedup": rate_batch / rate_one, "cpu_estimate": float(np.median([r["cpu_estimate"] for r in rows])),
            "parallel_cpu": float(np.median([r["batch_parallel_speedup_cpu"] for r in rows])),
            "threads": threads, "cores": os.cpu_count(), "repeats": rows}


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
    load0 = _loadavg()
    bs = _batch_speedup(n1)
    rate_b = bs["batch_samples_per_s"]
    rate_phys, cpu_phys = _xy_physical_rate(2.0)
    rate_phys_blk, cpu_phys_blk = _xy_physical_rate(2.0, 0.1)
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
           "xy_physical_samples_per_s": rate_phys, "xy_physical_blocks_samples_per_s": rate_phys_blk,
           "xy_physical_cpu_samples_per_s": cpu_phys, "xy_physical_blocks_cpu_samples_per_s": cpu_phys_blk,
           "batch_speedup_vs_one_core": bs["speedup"], "batch_speedup_cpu_estimate": bs["cpu_estimate"],
           "batch_parallel_speedup_cpu_estimate": bs["parallel_cpu"],
           "one_run_one_core_samples_per_s": bs["one_run_one_core_samples_per_s"],
           "batch_threads": bs["threads"], "cores": bs["cores"], "batch_repeats": bs["repeats"],
           "load_average": [load0, _loadavg()],
           "targets": {"single_axis_samples_per_s": 5e6, "xy_samples_per_s": 1e6, "speedup_vs_python_control": 1000,
                       "xy_physical_samples_per_s": 1e6, "batch_speedup_vs_one_core": 1.8}}
    print(f"single-axis full loop : {rate1:12.4g} samples/s ({rate1 / 1e4:.0f}x real time), end to end")
    print(f"XY full loop          : {rate2:12.4g} samples/s ({rate2 / 1e4:.0f}x real time), end to end")
    print(f"batch of 8 (parallel) : {rate_b:12.4g} samples/s (single-axis, {bs['threads']} threads) = "
          f"{bs['speedup']:.2f}x one run on one thread ({bs['one_run_one_core_samples_per_s']:.4g}); "
          f"CPU-time estimate {bs['cpu_estimate']:.2f}x (batch CPU / its critical path {bs['parallel_cpu']:.2f}x)")
    for row in bs["repeats"]:
        print(f"    load {row['load_average']}: wall ratio {row['wall_ratio']:.2f}, "
              f"CPU estimate {row['cpu_estimate']:.2f} (one run {row['one_wall_s']:.3f} s wall / "
              f"{row['one_cpu_s']:.3f} s CPU; batch {row['batch_wall_s']:.3f} s wall / {row['batch_cpu_s']:.3f} s CPU, "
              f"main thread {row['batch_main_thread_cpu_s']:.3f} s)")
    print(f"XY physics (one core) : {rate_phys:12.4g} samples/s (2 mm 1 Hz circle, 2 s in one call; "
          f"{cpu_phys:.4g} per CPU second); {rate_phys_blk:.4g} in 0.1 s calls ({cpu_phys_blk:.4g} per CPU second)")
    print(f"kernel alone (warm)   : {k1:12.4g} / {k2:.4g} samples/s (single-axis / XY; excludes allocation,")
    print("                        noise generation and post-processing)")
    print(f"python-control loop   : {rate_pc:12.4g} samples/s  -> speed-up {rate1 / rate_pc:.0f}x")
    print(f"same-trajectory check : max |y_twin - y_python_control| = {agree:.3g} m")
    print(json.dumps(out))
    return out


if __name__ == "__main__":
    main("--quick" in sys.argv)
