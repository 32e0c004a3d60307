"""The physics-composed single-axis plant beside Eq. (3.1) (issue 10, item 3): producer, numbers, what-ifs."""

import json
import math

import numpy as np
import pytest

from nanopos.plant import compose
from nanopos.reproduce import registry
from nanopos.reproduce.producers import system_plant as sp
from nanopos.reproduce.registry import Claim, ProducerContext, load_catalog
from nanopos.system import load_system

R, L, KT, G, K, M = 44.3, 0.133, 29.95, 5.0, 3430.0, 0.042 + 0.106


def _slow_roots(k=K, m=M, ell=L, r=R, kt=KT):
    """Roots [rad/s] of (L s + R)(M s^2 + k) + K_t^2 s: coil and suspension coupled by the back-EMF."""
    return np.sort_complex(np.roots([ell * m, r * m, ell * k + kt ** 2, r * k]))


def _plant_slow_poles(P, wa=2 * math.pi * 1e4):
    return np.sort_complex(np.array([p for p in P.poles() if abs(p) < 0.5 * wa]))


def test_producer_writes_the_figure_and_its_numbers_but_no_claim(tmp_path):
    res = registry.run_reproduction(tmp_path, "ch3", producer_names=["system_plant"])
    assert not res.errors
    figs = [f for f in res.figures if f.name == sp.FIGURE]
    assert len(figs) == 1 and figs[0].chapter == "ch3"
    assert (tmp_path / figs[0].path).stat().st_size > 10_000
    cap = figs[0].caption
    for text in ("Eq. (3.1)", "not a thesis claim", "0.9855 mm/V", "1.0019 mm/V", "333.1 rad/s",
                 "91.98 Hz", "99.01 Hz", "PM 41.4°", "PM 21.9°"):
        assert text in cap, text
    html = (tmp_path / "report.html").read_text(encoding="utf-8")
    assert f"figures/{sp.FIGURE}.png" in html and "not a thesis claim" in html
    # the comparison registers no claim: every ch3 claim stays as the catalogue has it
    data = json.loads((tmp_path / "results.json").read_text())
    assert all(c["status"] == "not-implemented" for c in data["claims"])
    assert not any("system_plant" in cid or "physics" in cid for cid in load_catalog())


def test_producer_skips_chapters_not_wanted(tmp_path):
    claims = {cid: Claim.from_spec(s) for cid, s in load_catalog().items() if s.chapter == "ch5"}
    ctx = ProducerContext(claims, tmp_path, "system_plant", sp.CHAPTERS, selected={"ch5"})
    sp.produce(ctx)
    assert not ctx.figures and "system_plant" not in ctx.extra
    assert not (tmp_path / "figures").exists()


def test_physics_numbers_follow_the_closed_forms():
    c = sp.comparison()
    p, i = c["physics"], c["identified"]
    assert p["dc_gain_m_per_v"] == pytest.approx(G * KT / (R * K), rel=1e-9)
    assert p["dc_gain_formula_m_per_v"] == pytest.approx(p["dc_gain_m_per_v"], rel=1e-9)
    assert p["coil_pole_hz"] == pytest.approx(R / L / (2 * math.pi), rel=1e-12)
    assert p["mechanical_hz"] == pytest.approx(math.sqrt(K / M) / (2 * math.pi), rel=1e-12)
    assert p["back_emf_damping_n_s_per_m"] == pytest.approx(KT ** 2 / R, rel=1e-12)
    assert p["quasi_static_zeta"] == pytest.approx(KT ** 2 / R / (2 * math.sqrt(K * M)), rel=1e-12)
    assert p["hf_constant_m_per_v_s3"] == pytest.approx(G * KT / (L * M), rel=1e-12)
    # the composed plant's slow poles are those of the coupled third-order model
    roots = _slow_roots()
    np.testing.assert_allclose(_plant_slow_poles(compose.physics_plant()), roots, rtol=1e-6)
    pair = roots[np.argmax(roots.imag)]
    assert p["suspension_mode"]["f_hz"] == pytest.approx(abs(pair) / (2 * math.pi), rel=1e-6)
    assert p["electrical_poles_hz"][0] == pytest.approx(abs(roots[np.abs(roots.imag) < 1e-9][0]) / (2 * math.pi),
                                                        rel=1e-6)
    b1, b2, b3 = p["lowfreq_coefficients"]      # amplifier pole 1/w_a included: 0.2-0.6 % effects
    assert b2 == pytest.approx(M / K, rel=1e-2) and b3 == pytest.approx(L * M / (R * K), rel=1e-2)
    assert b1 == pytest.approx(L / R + KT ** 2 / (R * K), rel=1e-2)
    # Eq. (3.1) as printed
    assert i["real_poles_hz"][0] * 2 * math.pi == pytest.approx(333.1, rel=1e-9)
    assert i["first_mode"]["f_hz"] == pytest.approx(math.sqrt(3.31e4) / (2 * math.pi), rel=1e-9)
    assert i["zero_modes"][0]["f_hz"] == pytest.approx(91.98, abs=0.01)
    assert i["pole_modes"][1]["f_hz"] == pytest.approx(99.01, abs=0.01)
    assert i["hf_constant_m_per_v_s3"] == pytest.approx(1.28e4, rel=1e-9)
    # the printed C(s) on Eq. (3.1): the loops producer's numbers
    assert c["identified_margins"]["phase_margin_deg"] == pytest.approx(21.9, abs=0.05)
    assert c["identified_margins"]["crossover_hz"] == pytest.approx(343.1, abs=0.1)
    assert len(c["physics_margins"]["crossovers_hz"]) == 1      # no secondary-pair notch


def test_physics_numbers_follow_a_system_what_if():
    base = load_system("single-axis")
    stiff = base.with_values({"axis.x.flexure.stiffness": 6.86e3})
    b, s = sp.comparison(base), sp.comparison(stiff)
    pb, ps = b["physics"], s["physics"]
    # the suspension (mass on its bearing) moves up by sqrt(2), its back-EMF damping ratio down by sqrt(2)
    assert ps["mechanical_hz"] / pb["mechanical_hz"] == pytest.approx(math.sqrt(2), rel=1e-2)
    assert ps["quasi_static_zeta"] / pb["quasi_static_zeta"] == pytest.approx(1 / math.sqrt(2), rel=1e-2)
    assert ps["dc_gain_m_per_v"] == pytest.approx(pb["dc_gain_m_per_v"] / 2, rel=1e-9)
    # the composed plant (coil coupled by the back-EMF) follows the modified system: its slow poles are the
    # coupled model's with k doubled; the coupled pair moves up by less than sqrt(2) (about 1.28)
    np.testing.assert_allclose(_plant_slow_poles(compose.physics_plant(stiff)), _slow_roots(k=6.86e3), rtol=1e-6)
    up = ps["suspension_mode"]["f_hz"] / pb["suspension_mode"]["f_hz"]
    assert 1.2 < up < math.sqrt(2)
    # the identified plant is the system's Eq. (3.1), untouched by a physics what-if
    assert s["identified"] == b["identified"] and s["identified_margins"] == b["identified_margins"]
    # a lower inductance moves the coupled poles the way the closed form says
    low_l = base.with_values({"axis.x.actuator.inductance": 0.09})
    np.testing.assert_allclose(_plant_slow_poles(compose.physics_plant(low_l)), _slow_roots(ell=0.09), rtol=1e-6)
    assert sp.physics_numbers(low_l)["coil_pole_hz"] == pytest.approx(R / 0.09 / (2 * math.pi), rel=1e-12)
