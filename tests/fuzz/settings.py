"""How many cases each fuzz test runs: a fixed, derandomized subset by default (CI), many more
with ``NANOPOS_FUZZ_EXAMPLES=N`` (``make fuzz``: N cases shared out over the tests by weight).

Environment:

``NANOPOS_FUZZ_EXAMPLES``  total generated cases of a long run (0 or unset: the CI subset)
``NANOPOS_FUZZ_SEED``      seed of a long run (default: random, printed in the summary)
``NANOPOS_FUZZ_TIMEOUT``   per-case time bound [s] (default 60; a case past it is a hang)
``NANOPOS_FUZZ_REPORT``    append one JSON line per DEFECT to this file
``NANOPOS_FUZZ_LOG``       append one JSON line per case (every outcome) to this file
"""

from __future__ import annotations

import os
import random
import zlib

from hypothesis import HealthCheck, Phase, given, seed, settings

from .harness import DEFECT

LONG = int(os.environ.get("NANOPOS_FUZZ_EXAMPLES", "0") or 0)
TIMEOUT = float(os.environ.get("NANOPOS_FUZZ_TIMEOUT", "60") or 60)
SEED = int(os.environ.get("NANOPOS_FUZZ_SEED") or random.SystemRandom().randrange(2**32)) if LONG else None
REPORT = os.environ.get("NANOPOS_FUZZ_REPORT") or None
LOG = os.environ.get("NANOPOS_FUZZ_LOG") or None

#: test name -> (examples in the CI subset, weight in a long run)
BUDGET = {
    "design mma": (12, 3), "design proportions": (12, 2), "design tradeoff": (14, 2), "design wire": (14, 2),
    "design bearing": (14, 2), "design thermal": (12, 2),
    "flexure modes": (12, 2), "flexure zeros": (12, 2), "flexure bode": (12, 2), "flexure nmp-check": (12, 2),
    "flexure montecarlo": (12, 3),
    "identify --data": (16, 4), "identify --on-twin": (12, 3), "identify excite": (14, 3), "identify show": (12, 3),
    "simulate single-axis": (16, 4), "simulate xy": (12, 3), "simulate --system": (12, 3),
    "ilc analyze": (14, 3), "ilc run": (16, 4), "ilc update": (14, 4), "ilc config": (10, 2), "init": (8, 1),
    # file readers
    "file system": (20, 5), "file mechanism": (16, 4), "file model": (16, 4), "file ilc-config": (14, 4),
    "file recording": (20, 5), "file iteration": (20, 5), "file outputs": (16, 3),
    "file ilc-log resume": (16, 5),
}
_WEIGHT = sum(w for _, w in BUDGET.values())


def examples(name: str) -> int:
    """Generated cases of test ``name`` in this run."""
    ci, w = BUDGET[name]
    return max(5, round(LONG * w / _WEIGHT)) if LONG else ci


def fuzz(runner, strategy, name: str) -> None:
    """Run ``examples(name)`` cases drawn from ``strategy`` (of :class:`~.harness.Case`); then fail
    listing every DEFECT found (cases are collected, not shrunk: a run reports all it found)."""
    start = len(runner.outcomes)

    @settings(max_examples=examples(name), derandomize=not LONG, database=None, deadline=None,
              phases=(Phase.explicit, Phase.generate), suppress_health_check=list(HealthCheck), print_blob=False)
    @given(strategy)
    def one(case):
        runner.execute(case, test=name)

    if LONG:
        one = seed(SEED ^ zlib.crc32(name.encode()))(one)
    one()
    found = [o for o in runner.outcomes[start:] if o.kind == DEFECT]
    assert not found, f"{len(found)} defect(s) in {name}:\n" + "\n".join(o.summary() for o in found)
