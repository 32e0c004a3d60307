"""What-if benchmark: one changed design parameter -> converged ILC error on the twin, and a sweep.

The stage is the example of examples/voice_coil_stage (voice coil on a DP flexure, 5 kHz loop).
One what-if: beam thickness 0.5 -> 0.6 mm; :func:`nanopos.sim.sweep.what_if` rebuilds the
mechanism, the physics plant, the sampled loop and its margins, designs the ZPETC learning
filter for the changed loop and runs 15 ILC iterations on the twin (triangle reference, whose
converged error depends on the design).  Timed cold (the first what-if of a fresh Python
process, imports and numba cache loads included) and warm (median of further ones).

Sweep: 32 beam thicknesses x 2 force constants (a stronger magnet) on a local dask cluster with
1 and with 2 worker processes (one thread each; the workers are warmed up before timing; the
runs alternate 1, 2, 1, 2 workers and the faster run of each counts).
Issue 10 targets: what-if <= 10 s on the 2-core machine; the 2-vs-1-worker speed-up is stated
with the load average it ran at (os.getloadavg).  Last line: one JSON object.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import json  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
STAGE = ROOT / "examples" / "voice_coil_stage" / "stage.toml"
KW = {"waveform": "triangle", "iterations": 15}
ONE = {"axis.x.flexure.thickness": 0.6e-3}
REPEATS = 2
GRID = {"axis.x.flexure.thickness": [float(x) for x in np.linspace(0.35e-3, 0.80e-3, 32)],
        "axis.x.actuator.force_constant": [5.0, 7.5]}

COLD = f"""
import time, warnings, json
t0 = time.perf_counter()
warnings.simplefilter("ignore")
from nanopos.sim.sweep import what_if
r = what_if({str(STAGE)!r}, {ONE!r}, **{KW!r})
print(json.dumps({{"seconds": time.perf_counter() - t0, "final_rms_m": r["final_rms_m"], "status": r["status"]}}))
"""


def main() -> dict:
    from dask.distributed import Client, LocalCluster

    from nanopos.sim import sweep as SW
    from nanopos.system import load_system

    load0 = os.getloadavg()
    # cold: a fresh process, from `import` to the converged error
    p = subprocess.run([sys.executable, "-c", COLD], capture_output=True, text=True, timeout=600)
    if p.returncode != 0:
        raise SystemExit(p.stderr)
    cold = json.loads(p.stdout.strip().splitlines()[-1])
    # in this process: first what-if, then warm ones
    s = load_system(STAGE)
    t0 = time.perf_counter()
    r = SW.what_if(s, ONE, **KW)
    first = time.perf_counter() - t0
    warm = []
    for th in (0.45e-3, 0.55e-3, 0.65e-3):
        t0 = time.perf_counter()
        SW.what_if(s, {"axis.x.flexure.thickness": th}, **KW)
        warm.append(time.perf_counter() - t0)
    base = SW.what_if(s, {}, **KW)
    print(f"what-if: beam thickness 0.5 -> 0.6 mm -> converged ILC error {r['final_rms_m'] * 1e9:.1f} nm "
          f"(nominal {base['final_rms_m'] * 1e9:.1f} nm; model prediction {r['predicted_rms_m'] * 1e9:.1f} nm; "
          f"first mode {base['first_mode_hz']:.1f} -> {r['first_mode_hz']:.1f} Hz, PM {r['phase_margin_deg']:.1f} deg)")
    print(f"  cold (fresh process, imports included): {cold['seconds']:.2f} s; first in this process "
          f"{first:.2f} s; warm median {np.median(warm):.2f} s; target <= 10 s: "
          f"{'met' if cold['seconds'] <= 10 else 'NOT met'}")

    n = len(GRID["axis.x.flexure.thickness"]) * len(GRID["axis.x.actuator.force_constant"])
    # both clusters stay up and the runs alternate 1, 2, 1, 2 workers; the faster of the two runs
    # of each counts (this machine is shared: other load comes and goes)
    times, cpu, loads = {1: [], 2: []}, {1: [], 2: []}, {1: [], 2: []}
    with tempfile.TemporaryDirectory() as tmp, \
            LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None) as c1, \
            LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as c2, \
            Client(c1) as k1, Client(c2) as k2:
        clients = {1: k1, 2: k2}
        for k in clients.values():
            k.run(SW.what_if, s, ONE, **KW)                   # warm every worker (imports, numba cache)
        for rep in range(REPEATS):
            for w in (1, 2):
                loads[w].append(os.getloadavg()[0])
                t0 = time.perf_counter()
                res = SW.sweep(s, GRID, client=clients[w], out_h5=Path(tmp) / f"sweep_{w}.h5", overwrite=True, **KW)
                times[w].append(time.perf_counter() - t0)
                cpu[w].append(float(np.sum(res.array("cpu_seconds"))))
                ok = sum(st == "ok" for st in res.status)
                print(f"sweep of {n} what-ifs (32 thicknesses x 2 force constants), {w} worker(s), run {rep + 1}: "
                      f"{times[w][-1]:.2f} s ({n / times[w][-1]:.2f} what-ifs/s, {ok}/{n} ok; worker CPU "
                      f"{cpu[w][-1]:.1f} s), load average at start {loads[w][-1]:.2f}")
        fig = SW.plot_sweep(SW.load_sweep(Path(tmp) / "sweep_2.h5"))
        fig.savefig(Path(tmp) / "sweep.png")
    t1, t2 = min(times[1]), min(times[2])
    best = res.best()
    a = res.array("final_rms_m")
    print(f"  converged error over the sweep {np.nanmin(a) * 1e9:.0f}..{np.nanmax(a) * 1e9:.0f} nm; best at "
          + ", ".join(f"{k.split('.')[-2]}.{k.split('.')[-1]} = {v:g}" for k, v in best["overrides"].items()))
    speedup = t1 / t2
    cpu_per = min(cpu[1]) / n
    print(f"  speed-up 2 vs 1 workers: {speedup:.2f} x on {os.cpu_count()} CPUs, {cpu_per:.3f} CPU-s per what-if "
          f"(load average {load0[0]:.2f} before the benchmark, {os.getloadavg()[0]:.2f} after)")
    return {"what_if_seconds": round(cold["seconds"], 3), "what_if_first_in_process_s": round(first, 3),
            "what_if_warm_s": round(float(np.median(warm)), 3), "what_if_target_s": 10.0,
            "target_met": bool(cold["seconds"] <= 10.0), "what_if_final_rms_m": r["final_rms_m"],
            "sweep_points": n, "sweep_1_worker_s": round(t1, 2), "sweep_2_workers_s": round(t2, 2),
            "sweep_speedup_2_workers": round(speedup, 2), "what_if_cpu_s_in_sweep": round(cpu_per, 3),
            "load_average_1min": round(load0[0], 2),
            "load_average_at_sweeps": {str(w): [round(x, 2) for x in loads[w]] for w in (1, 2)},
            "load_average_after": round(os.getloadavg()[0], 2), "cpu_count": os.cpu_count()}


if __name__ == "__main__":
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        out = main()
    print(json.dumps(out))
