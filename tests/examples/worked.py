"""Run the worked examples of examples/ once per test session (short settings), in parallel.

Used by tests/examples/test_worked_examples.py and tests/docs/test_site.py (which builds the site
from these outputs, NANOPOS_DOCS_EXAMPLES_FROM, instead of running the scripts again).  The
outputs go to ``<pytest basetemp>/worked-examples/<name>/``: the figures, the other files an
example writes, ``stdout.txt``, ``stderr.txt`` and ``rc.txt``.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
# the same names and scripts as docs/hooks.py's EXAMPLES (tests/docs/test_site.py checks it)
EXAMPLES = {
    "thesis_single_axis": "examples/thesis_single_axis.py",
    "xy_nmp_zeros": "examples/xy_nmp_zeros.py",
    "voice_coil_stage": "examples/voice_coil_stage/run_all.py",
    "identify_from_log": "examples/identify_from_log.py",
    "ilc_offline": "examples/ilc_offline.py",
}
_DONE: dict[str, Path] = {}


def run_one(script: str, out: Path, cwd: Path, extra_env: dict | None = None, quick: bool = True):
    env = dict(os.environ, MPLBACKEND="Agg")
    env.setdefault("NUMBA_CACHE_DIR", str(ROOT / ".numba_cache"))
    env.pop("NANOPOS_EXAMPLES_OUT", None)
    env.update(extra_env or {})
    args = [sys.executable, str(ROOT / script)] + (["--out", str(out)] if out is not None else [])
    return subprocess.run(args + (["--quick"] if quick else []), cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=400)


def outputs(tmp_path_factory) -> Path:
    """The folder with every example's outputs (run now if this session has not run them)."""
    base = tmp_path_factory.getbasetemp() / "worked-examples"
    if "base" in _DONE:
        return _DONE["base"]
    base.mkdir(exist_ok=True)

    def job(name: str) -> None:
        out = base / name
        out.mkdir(exist_ok=True)
        t0 = time.perf_counter()
        p = run_one(EXAMPLES[name], out, out)
        (out / "stdout.txt").write_text(p.stdout, encoding="utf-8")
        (out / "stderr.txt").write_text(p.stderr, encoding="utf-8")
        (out / "rc.txt").write_text(f"{p.returncode}\n{time.perf_counter() - t0:.2f}\n")

    # the longest first, so that two workers finish together
    order = ["voice_coil_stage", "ilc_offline", "thesis_single_axis", "identify_from_log", "xy_nmp_zeros"]
    with ThreadPoolExecutor(max(1, min(2, os.cpu_count() or 1))) as pool:
        list(pool.map(job, order))
    _DONE["base"] = base
    return base
