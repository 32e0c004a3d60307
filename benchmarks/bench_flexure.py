"""Benchmark: XY-mechanism linearisations + zero computations per second (one core), and
Monte Carlo throughput on a 2-worker vs a 1-worker local dask cluster.

Baseline in the same process: the same pipeline called one model at a time (B = 1).
Issue 3 target: >= 2000 XY models per second per core.  Last line: one JSON object.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import json  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402


def pipeline(cm, y, mf, kf):
    from nanopos.flexure import analysis as A

    fm = A.linear_models(cm, y, mf, kf, op_inputs=["Fx", "Fy"], op_outputs=["X1", "Y1"], check=False)
    b, c = fm.siso()
    A.modes(fm.lin)
    return A.nmp_summary(A.zeros_mu(fm.lin, b, c)).nmp_pairs


def main() -> None:
    from nanopos.flexure import analysis as A
    from nanopos.flexure import montecarlo as mc

    cm = A.compile_description("xy")
    rng = np.random.default_rng(0)
    B = 4000
    y = rng.uniform(-5e-3, 5e-3, (B, 2))
    mf = 1 + rng.uniform(-0.05, 0.05, (B, 13))
    kf = 1 + rng.uniform(-0.02, 0.02, (B, 16))
    pipeline(cm, y[:10], mf[:10], kf[:10])          # warm-up
    t0, c0 = time.perf_counter(), time.process_time()
    n_batched = pipeline(cm, y, mf, kf)
    t_b, c_b = time.perf_counter() - t0, time.process_time() - c0
    nb = 200
    t0, c0 = time.perf_counter(), time.process_time()
    n_loop = np.concatenate([pipeline(cm, y[j:j + 1], mf[j:j + 1], kf[j:j + 1]) for j in range(nb)])
    t_l, c_l = time.perf_counter() - t0, time.process_time() - c0
    assert np.array_equal(n_loop, n_batched[:nb])
    rate_b = B / t_b
    rate_l = nb / t_l
    print(f"XY models (equilibrium + linearisation + modes + zeros + NMP summary), one thread:")
    cpu_b = B / c_b
    print(f"  batched  : {rate_b:8.0f} models/s wall, {cpu_b:8.0f} models per CPU-second ({B} models in {t_b:.2f} s)")
    print(f"  per model: {rate_l:8.0f} models/s wall, {nb / c_l:8.0f} models per CPU-second (baseline, {nb} models)")
    print(f"  ratio    : {rate_b / rate_l:8.1f} x   target >= 2000 models/s/core (CPU time, robust to other load "
          f"on the machine): {'met' if cpu_b >= 2000 else 'NOT met'}")

    from dask.distributed import Client, LocalCluster

    spec = mc.MonteCarloSpec(mechanism="xy", samples=800, grid=5, chunk=1000, seed=2)
    rates = {}
    for w in (1, 2):
        with LocalCluster(n_workers=w, threads_per_worker=1, processes=True, dashboard_address=None) as cl, \
                Client(cl) as client:
            client.run(lambda: __import__("nanopos.flexure.montecarlo"))
            mc.run(mc.MonteCarloSpec(mechanism="xy", samples=20, grid=2, chunk=40), client=client)  # warm-up
            t0 = time.perf_counter()
            res = mc.run(spec, client=client)
            rates[w] = len(res.op_index) / (time.perf_counter() - t0)
    print(f"Monte Carlo ({spec.samples * spec.grid ** 2} models, chunks of {spec.chunk}): "
          f"1 worker {rates[1]:.0f} models/s, 2 workers {rates[2]:.0f} models/s, speed-up {rates[2] / rates[1]:.2f} x")
    print(json.dumps({"xy_models_per_s_batched_1core": round(rate_b, 1), "xy_models_per_s_loop_1core": round(rate_l, 1),
                      "xy_models_per_cpu_s_batched": round(cpu_b, 1), "xy_models_per_cpu_s_loop": round(nb / c_l, 1),
                      "batched_over_loop": round(rate_b / rate_l, 2), "target_models_per_s": 2000,
                      "target_met": bool(cpu_b >= 2000), "load_average_1min": round(os.getloadavg()[0], 2), "mc_models_per_s_1worker": round(rates[1], 1),
                      "mc_models_per_s_2workers": round(rates[2], 1),
                      "mc_speedup_2_vs_1": round(rates[2] / rates[1], 2), "cpu_count": os.cpu_count()}))


if __name__ == "__main__":
    main()
