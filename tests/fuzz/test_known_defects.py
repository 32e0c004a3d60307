"""DEFECT cases found by the fuzz runs and not fixed yet: each is skipped with the defect named.

``NANOPOS_FUZZ_KNOWN=1`` runs them instead (to see which are fixed).  When one passes, move its
Spec from ``cases.KNOWN_DEFECTS`` to ``cases.ISSUE_CASES`` (with the outcome it now has).
"""

from __future__ import annotations

import os

import pytest

from .cases import ANY, KNOWN_DEFECTS
from .harness import DEFECT

_RUN = os.environ.get("NANOPOS_FUZZ_KNOWN") == "1"


@pytest.mark.parametrize(
    "spec", [pytest.param(s, id=s.id, marks=() if _RUN else pytest.mark.skip(reason=f"known defect: {why}"))
             for s, why in KNOWN_DEFECTS])
def test_known_defect(runner, seeds, spec):
    o = runner.execute(spec.case(seeds), test="known defects")
    assert o.kind != DEFECT, o.summary()
    if spec.expect != ANY:
        assert o.kind == spec.expect, o.summary()
