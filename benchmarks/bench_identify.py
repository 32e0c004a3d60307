"""Benchmark of the identification pipeline (issue 4).

Times, in one process: the SK (invfreqs-equivalent) fit and the AAA fit of Eq. (3.1) on
4000 FRF lines, the 9/11 SK fit of Eq. (5.2), the delay search, and ``LinearRig``
(exact ZOH, one vectorised filter per pole) against python-control's
``forced_response`` of the ZOH-sampled system on the same 100 000-sample input.  Ratios
are against the SK 2/5 fit and against ``forced_response``.  The last line is one JSON
object.

    .venv/bin/python benchmarks/bench_identify.py
"""

from __future__ import annotations

import json
import time

import control
import numpy as np

from nanopos.identify.experiment import LinearRig
from nanopos.identify.fit import fit_aaa, fit_sk, fit_with_delay_search, nmp_pair
from nanopos.identify.frf import FRF
from nanopos.plant.linear import single_axis_plant, xy_plant


def _best(fn, repeat: int = 3) -> float:
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def main() -> None:
    P, G = single_axis_plant(), xy_plant()
    f = np.arange(1.0, 1000.25, 0.25)
    d31 = FRF(f, P(2j * np.pi * f) * np.exp(-2j * np.pi * f * 50e-6))
    d52 = FRF(f, G(2j * np.pi * f))
    t_sk = _best(lambda: fit_sk(d31, 2, 5, delay_s=50e-6))
    t_aaa = _best(lambda: fit_aaa(d31, 2, 5, delay_s=50e-6))
    t_sk11 = _best(lambda: fit_sk(d52, 9, 11, known=nmp_pair(7500.0)))
    t_delay = _best(lambda: fit_with_delay_search(d31, 2, 5, 1e-3), repeat=1)
    u = np.random.default_rng(0).standard_normal(100_000)
    rig = LinearRig(P, 10_000.0)
    Pd = control.sample_system(P, 1e-4, method="zoh")
    t_rig = _best(lambda: rig(u))
    t_ctrl = _best(lambda: control.forced_response(Pd, U=u), repeat=1)
    y_rig = rig(u)
    y_ctrl = np.asarray(control.forced_response(Pd, U=u).outputs)
    agree = float(np.max(np.abs(y_rig - y_ctrl)) / np.max(np.abs(y_ctrl)))
    res = {
        "fit_sk_2_5_s": t_sk, "fit_aaa_2_5_s": t_aaa, "aaa_over_sk": t_aaa / t_sk,
        "fit_sk_9_11_s": t_sk11, "sk_9_11_over_2_5": t_sk11 / t_sk,
        "delay_search_2_5_s": t_delay,
        "linear_rig_100k_s": t_rig, "forced_response_100k_s": t_ctrl, "rig_speedup_vs_control": t_ctrl / t_rig,
        "rig_vs_control_max_rel_diff": agree,
    }
    for k, v in res.items():
        print(f"{k:32s} {v:.4g}")
    print(json.dumps(res))


if __name__ == "__main__":
    main()
