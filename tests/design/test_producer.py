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
    # one shared explanation, referenced: no long sentence in two notes (issue 15: the FE / K_t
    # explanation was repeated in three Chapter II notes)
    import re

    seen: dict[str, str] = {}
    for c in mine:
        for sentence in re.split(r"(?<=[.)])\s+", c.note or ""):
            if len(sentence) > 80 and "in the note of ch2." not in sentence:     # a reference may repeat
                assert sentence not in seen, (c.id, seen.get(sentence), sentence[:60])
                seen[sentence] = c.id
    assert "ch2.mma.actuator_constant_n_per_sqrt_w" in claims["ch2.mma.beta_sqrt_hz"].note
    # every status pinned (a change of value across the tolerance must show up here), and the
    # values that follow from the geometry alone recomputed independently
    reproduced = {"ch2.mma.beta_scaling_spread", "ch2.mma.force_nonuniformity_pct", "ch2.mma.resistance_ohm",
                  "ch2.mma.max_current_a", "ch2.mma.electrical_time_constant_ms"}
    for c in mine:
        assert c.status == ("reproduced" if c.id in reproduced else "deviates"), c.id
    from nanopos.actuator.geometry import MMAGeometry

    g = MMAGeometry.from_params()
    assert claims["ch2.mma.moving_mass_g"].computed == pytest.approx(g.magnet_mass * 1e3, rel=1e-12)
    assert claims["ch2.mma.moving_mass_g"].computed == pytest.approx(96.53, abs=0.01)   # magnet only, vs 106 g
    assert claims["ch2.mma.resistance_ohm"].computed == pytest.approx(43.59, abs=0.01)
    names = {f.name for f in ctx.figures}
    assert {"fig2_5_beta_scaling", "fig2_6_beta_map", "fig2_7_coil_length", "fig2_8_force_stroke",
            "fig2_9_wire_tradeoff", "fig2_18_thermal"} <= names
    for f in ctx.figures:
        assert (tmp_path / f.path).stat().st_size > 1000
