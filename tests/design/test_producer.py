"""The Chapter II design producer sets every ch2.mma/system/thermal claim with a reason."""

from pathlib import Path

import pytest

from nanopos.reproduce.registry import Claim, ProducerContext, load_catalog


@pytest.mark.slow
def test_design_producer(tmp_path: Path):
    from nanopos.reproduce.producers import design

    cat = load_catalog()
    claims = {cid: Claim.from_spec(s) for cid, s in cat.items() if s.chapter == "ch2"}
    ctx = ProducerContext(claims, tmp_path, "design", design.CHAPTERS)
    design.produce(ctx)
    mine = [c for cid, c in claims.items() if cid.split(".")[1] in ("mma", "system", "thermal")]
    assert len(mine) == 15
    for c in mine:
        assert c.computed is not None, c.id
        if c.status == "deviates":
            assert c.note.strip() and "MISSING" not in c.note, c.id
    assert claims["ch2.mma.beta_scaling_spread"].status == "reproduced"
    assert claims["ch2.mma.resistance_ohm"].status == "reproduced"
    names = {f.name for f in ctx.figures}
    assert {"fig2_5_beta_scaling", "fig2_6_beta_map", "fig2_7_coil_length", "fig2_8_force_stroke",
            "fig2_9_wire_tradeoff", "fig2_18_thermal"} <= names
    for f in ctx.figures:
        assert (tmp_path / f.path).stat().st_size > 1000
