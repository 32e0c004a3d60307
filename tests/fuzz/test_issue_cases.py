"""Every bad input listed in issue 16, run through the harness: each must end as the issue asks
(a one-line refusal, or success where the value is legitimate), never as a DEFECT."""

from __future__ import annotations

import pytest

from .cases import ANY, ISSUE_CASES
from .harness import DEFECT


@pytest.mark.parametrize("spec", ISSUE_CASES, ids=[s.id for s in ISSUE_CASES])
def test_issue_case(runner, seeds, spec):
    o = runner.execute(spec.case(seeds), test="issue cases")
    assert o.kind != DEFECT, o.summary()
    if spec.expect != ANY:
        assert o.kind == spec.expect, f"expected {spec.expect}:\n{o.summary()}\nstdout: {o.out[-500:]}"
