"""Benchmark of the generated C controllers (issue 14).

Compiles the exported single-axis controller C(s) of Eq. (3.2) (SOS and the twin's state space,
double and single) with ``cc -std=c99 -O2``, times ``NAME_step_block`` over 10^6 samples through
ctypes, and prints ns/sample, the fraction of the 100 us budget of a 10 kHz loop, and the
baselines in the same process: the twin's own controller arithmetic in numba (float64, the
loop kernel's strict ``nanopos.sim.engine.controller_update``, called once per sample) and
scipy's sosfilt.  The last line is one JSON object.

    .venv/bin/python benchmarks/bench_export.py [--quick]
"""

from __future__ import annotations

import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "export"))
from cbuild import Compiled, compiler  # noqa: E402

from nanopos.export import export_c, load_sources, realise  # noqa: E402
from nanopos.export.reference import sos_run, ss_run  # noqa: E402

BUDGET_NS = 1e9 / 10_000.0


def _best(fn, n: int, reps: int = 5) -> float:
    fn()
    best = np.inf
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best * 1e9 / n


def main(quick: bool = False) -> dict:
    n = 100_000 if quick else 1_000_000
    e = 1e-7 * np.random.default_rng(0).standard_normal(n)
    src = load_sources("single-axis", 0)[0]
    res = {"samples": n, "budget_ns": BUDGET_NS, "c": {}}
    if compiler() is None:
        res["c"] = "no C compiler"
    with tempfile.TemporaryDirectory() as d:
        for form in ("sos", "ss"):
            real = realise(src, form)
            for prec in ("double", "single") if compiler() else ():
                name = f"b_{form}_{prec}"
                ex = export_c(real, d, name, precision=prec, form=form)
                c = Compiled(ex.source, name, prec, real.n_states, Path(d))
                ee = e.astype(c.dtype)
                ns = _best(lambda: c.block(ee), n)
                res["c"][f"{form}_{prec}"] = {"ns_per_sample": round(ns, 2), "budget_fraction": ns / BUDGET_NS}
                print(f"C {form:3s} {prec:6s}: {ns:7.2f} ns/sample  ({ns / BUDGET_NS:.2e} of the 100 us budget)")
    ss = realise(src, "ss")
    sos = realise(src, "sos")
    res["baseline_numba_ss_ns"] = round(_best(lambda: ss_run(ss.A, ss.B, ss.C, ss.D, e), n), 2)
    res["baseline_sosfilt_ns"] = round(_best(lambda: sos_run(sos.sos, sos.gain, e), n), 2)
    print(f"twin's controller arithmetic (numba, float64): {res['baseline_numba_ss_ns']:.2f} ns/sample; "
          f"scipy sosfilt: {res['baseline_sosfilt_ns']:.2f} ns/sample")
    return res


if __name__ == "__main__":
    print(json.dumps(main("--quick" in sys.argv)))
