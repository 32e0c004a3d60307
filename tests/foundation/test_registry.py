"""Claims catalogue, status rules, producer context and the written results."""

import json

import pytest

from nanopos.errors import NanoposError
from nanopos.reproduce import registry
from nanopos.reproduce.registry import Claim, ClaimSpec, ProducerContext

ISSUE2_IDS = [
    "ch3.plant.open_loop_bandwidth_hz", "ch3.plant.coil_pole_hz", "ch3.loop.phase_margin_deg",
    "ch3.loop.gain_margin_db", "ch3.loop.crossover_hz", "ch3.loop.sensitivity_bandwidth_hz",
    "ch3.loop.sampling_phase_loss_deg", "ch3.loop.s_at_10hz_db", "ch3.loop.t_phase_at_2hz_deg",
    "ch3.track.fb_error_peak_um", "ch3.track.fbff_error_peak_um", "ch5.loop.phase_margin_deg",
    "ch5.loop.gain_margin_db", "ch5.loop.crossover_hz", "ch5.hold.area_ratio",
]
THESIS = {"ch3.loop.phase_margin_deg": 43, "ch3.loop.crossover_hz": 240, "ch5.loop.gain_margin_db": 12.9,
          "ch3.track.fbff_error_peak_um": 2.5, "ch5.hold.area_ratio": 4}


def test_catalog_complete_and_consistent():
    cat = registry.load_catalog()
    for cid in ISSUE2_IDS:
        assert cid in cat
    for cid, v in THESIS.items():
        assert cat[cid].thesis == v
    for spec in cat.values():
        assert spec.id.split(".")[0] == spec.chapter
        assert spec.chapter in registry.CHAPTER_ORDER
        if spec.thesis is None:
            assert spec.tolerance is None
        else:
            assert spec.tolerance is not None and spec.tolerance >= 0
    assert cat["ch4.mech2.nmp_threshold_y_mm"].thesis is None  # withheld


def _claim(thesis=10.0, tol=1.0):
    return Claim.from_spec(ClaimSpec("ch3.x", "ch3", "Eq. (0)", "q", "Hz", thesis, tol))


def test_status_rules():
    c = _claim()
    c.evaluate()
    assert c.status == "not-implemented"
    c.computed = 10.9
    c.evaluate()
    assert c.status == "reproduced"
    c.computed = 11.5
    c.evaluate()
    assert c.status == "deviates" and c.note.startswith("MISSING REASON")
    w = _claim(thesis=None, tol=None)
    w.computed = 3.0
    w.evaluate()
    assert w.status == "withheld"


def test_bound_claims():
    lo = Claim.from_spec(ClaimSpec("ch5.r", "ch5", "§5.2", "ratio", "-", 50.0, 0.0, "lower"))
    lo.computed = 95.0
    lo.evaluate()
    assert lo.status == "reproduced" and lo.to_json()["bound"] == "lower"
    lo.computed = 40.0
    lo.note = "too small"
    lo.evaluate()
    assert lo.status == "deviates"
    up = Claim.from_spec(ClaimSpec("ch2.t", "ch2", "§2", "rise", "degC", 0.5, 0.0, "upper"))
    for v, st in ((0.3, "reproduced"), (-0.4, "reproduced"), (-1.6, "deviates"), (0.6, "deviates")):
        up.computed, up.note = v, "x"
        up.evaluate()
        assert up.status == st, v
    assert "bound" not in _claim().to_json()


def test_context_validates(tmp_path):
    claims = {"ch3.x": _claim()}
    ctx = ProducerContext(claims, tmp_path, "t", ("ch3",))
    with pytest.raises(KeyError):
        ctx.set("ch3.unknown", 1.0)
    with pytest.raises(ValueError):
        ctx.set("ch3.x", float("nan"))
    with pytest.raises(ValueError):
        ctx.set("ch3.x", 1.0, reconciled={"val": 1})
    ctx.set("ch3.x", True)
    assert claims["ch3.x"].computed == 1.0
    other = ProducerContext(claims, tmp_path, "t", ("ch5",))
    with pytest.raises(KeyError):
        other.set("ch3.x", 1.0)


def test_parse_chapters():
    assert registry.parse_chapters("ch3, ch5") == {"ch3", "ch5"}
    assert registry.parse_chapters(None) is None
    with pytest.raises(NanoposError, match="ch9"):
        registry.parse_chapters("ch3,ch9")


def test_loops_producer_writes_all_issue2_claims(tmp_path):
    res = registry.run_reproduction(tmp_path, "ch3,ch5", producer_names=["loops"])
    assert not res.errors
    data = json.loads((tmp_path / "results.json").read_text())
    fields = {"id", "chapter", "source", "quantity", "unit", "thesis", "computed", "tolerance", "status", "note"}
    by_id = {c["id"]: c for c in data["claims"]}
    for cid in ISSUE2_IDS:
        c = by_id[cid]
        assert fields <= set(c)
        assert c["computed"] is not None
        assert c["status"] in ("reproduced", "deviates")
        if c["status"] == "deviates":
            assert c["note"] and not c["note"].startswith("MISSING")
    # the loop claims equal what the analysis gives on the printed models, computed here independently,
    # and their status follows from that value and the catalogue's tolerance
    from nanopos.control import analysis as an
    from nanopos.plant import single_axis_controller, single_axis_plant, xy_controller, xy_plant

    cat = registry.load_catalog()
    m3 = an.loop_margins(single_axis_plant() * single_axis_controller())
    m5 = an.loop_margins(xy_plant(form="ss") * xy_controller(form="ss"))
    for cid, want in (("ch3.loop.phase_margin_deg", m3.phase_margin_deg),
                      ("ch3.loop.crossover_hz", m3.gain_crossover_hz),
                      ("ch3.loop.gain_margin_db", m3.gain_margin_db),
                      ("ch5.loop.phase_margin_deg", m5.phase_margin_deg),
                      ("ch5.loop.crossover_hz", m5.gain_crossover_hz)):
        assert by_id[cid]["computed"] == pytest.approx(want, rel=1e-6), cid
        within = abs(want - cat[cid].thesis) <= cat[cid].tolerance
        assert by_id[cid]["status"] == ("reproduced" if within else "deviates"), cid
    assert by_id["ch3.loop.phase_margin_deg"]["status"] == "deviates"      # 21.9 deg printed vs 43 deg stated
    assert by_id["ch5.loop.phase_margin_deg"]["status"] == "reproduced"    # 38.4 deg vs 37.2 deg
    # only the selected chapters appear
    assert {c["chapter"] for c in data["claims"]} == {"ch3", "ch5"}
    assert len(list((tmp_path / "figures").glob("*.png"))) >= 7
    # reconciled values are labelled with their hypothesis
    pm = by_id["ch3.loop.phase_margin_deg"]
    assert pm["reconciled"]["hypothesis"] and pm["reconciled"]["value"] > pm["computed"]


def test_atomic_write_leaves_no_temp_files(tmp_path):
    registry.write_atomic(tmp_path / "a.json", "{}")
    registry.write_atomic(tmp_path / "a.json", "{\"x\": 1}")
    assert [p.name for p in tmp_path.iterdir()] == ["a.json"]
    assert json.loads((tmp_path / "a.json").read_text()) == {"x": 1}


def test_role_claims_are_counted_apart():
    """calibration / by-construction claims take their role as status, never 'reproduced'."""
    spec = ClaimSpec("ch5.h", "ch5", "§5.2", "ratio", "-", 3.6, 0.5, role="calibration", role_reason="sets a level")
    c = Claim.from_spec(spec)
    c.computed = 3.59
    c.evaluate()
    assert c.status == "calibration" and c.agrees is True
    c.computed, c.note = 9.0, "off"
    c.evaluate()
    assert c.status == "calibration" and c.agrees is False
    d = c.to_json()
    assert d["role"] == "calibration" and d["role_reason"] == "sets a level" and d["agrees"] is False
    assert "role" not in _claim().to_json()
    res = registry.ReproductionResult([c, _claim()], [])
    counts = res.by_status()
    assert counts["calibration"] == 1 and counts["reproduced"] == 0 and counts["not-implemented"] == 1


def test_catalog_roles():
    """The claims used to set a parameter, or true by construction, are marked in the catalogue."""
    cat = registry.load_catalog()
    roles = {cid: s.role for cid, s in cat.items() if s.role}
    assert roles == {
        "appb.driver.snr_db": "by-construction", "appb.driver.thd_current_mode_db": "by-construction",
        "appb.driver.thd_voltage_mode_db": "by-construction", "ch3.ident.first_resonance_hz": "by-construction",
        "ch3.ident.coil_pole_hz": "by-construction", "ch3.hold.noise_rms_nm": "by-construction",
        "ch3.hold.noise_pp_nm": "by-construction", "ch5.ident.first_resonance_hz": "by-construction",
        "ch5.hold.open_to_closed_ratio": "calibration", "ch5.plant.cross_axis_ratio": "by-construction",
        "ch5.ilc.convergence_max": "by-construction"}
    assert all(cat[cid].role_reason.strip() for cid in roles)


def test_results_json_carries_producer_extras_json_safe(tmp_path):
    """ctx.extra of each producer lands in results.json under ``extra``; NaN/inf become null."""
    import json

    import numpy as np

    from nanopos.reproduce import registry as R

    res = R.ReproductionResult([], [], out_dir=tmp_path)
    res.extra["demo"] = {"pm_deg": np.float64(43.0), "gm_db": float("inf"), "f_hz": np.array([1.0, np.nan]),
                         "n": np.int64(3), "ok": np.bool_(True), "pair": (1, 2)}
    R.write_results(res)
    data = json.loads((tmp_path / "results.json").read_text())
    assert data["extra"] == {"demo": {"pm_deg": 43.0, "gm_db": None, "f_hz": [1.0, None], "n": 3, "ok": True,
                                      "pair": [1, 2]}}
