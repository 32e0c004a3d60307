"""MMA design summary, curve cache and the digital twin's force-profile API."""

import json
import math

import numpy as np
import pytest

from nanopos.actuator import MMAGeometry, mma_design, mma_force_profile
from nanopos.actuator.profile import cache_dir, fe_curves
from nanopos.errors import NanoposError


@pytest.fixture(scope="module")
def design():
    return mma_design()


def test_design_quantities_consistent(design):
    d = design
    assert d.actuator_constant == pytest.approx(d.force_constant / math.sqrt(d.resistance))
    assert d.beta == pytest.approx(d.actuator_constant / math.sqrt(d.moving_mass))
    assert d.max_current == pytest.approx(min(math.sqrt(20 / d.resistance), 25 / d.resistance))
    assert d.electrical_time_constant == pytest.approx(d.inductance / d.resistance)
    assert d.moving_mass == pytest.approx(7500 * math.pi * 12.7e-3 ** 2 * 25.4e-3)
    # FE beta is well below the lumped (no-leakage) bound
    assert d.beta < d.beta_lumped
    assert d.warnings == ()


def test_refusals():
    with pytest.raises(NanoposError, match=r"above the driver rating of 20 W \(by 5 W\)"):
        mma_design(power_limit=25.0)
    with pytest.raises(NanoposError, match="longer than the magnet allows"):
        mma_design(stroke=9e-3)
    with pytest.raises(NanoposError, match="does not fit"):
        mma_design(wire_diameter=20e-3)
    with pytest.raises(NanoposError, match="do not fit"):
        mma_design(MMAGeometry(coil_length=40e-3, back_iron_length=70e-3))


def test_short_coil_warns():
    d = mma_design(MMAGeometry(coil_length=18e-3))
    assert any("Eq. (2.11)" in w for w in d.warnings)
    assert d.nonuniformity > mma_design().nonuniformity


def test_cache_roundtrip_is_json(design, tmp_path, monkeypatch):
    monkeypatch.setenv("NANOPOS_CACHE_DIR", str(tmp_path))
    from nanopos.actuator import profile

    profile._MEMORY.clear()
    g = MMAGeometry()
    a = fe_curves(g, design.turns_per_coil)
    files = list(cache_dir().glob("*.json"))
    assert len(files) == 1
    json.loads(files[0].read_text())  # plain JSON, never pickle
    profile._MEMORY.clear()
    b = fe_curves(g, design.turns_per_coil)  # from disk
    np.testing.assert_allclose(a["kt"], b["kt"])
    files[0].write_text("{corrupt")
    profile._MEMORY.clear()
    c = fe_curves(g, design.turns_per_coil)  # corrupt entry recomputed
    np.testing.assert_allclose(a["kt"], c["kt"])


def test_force_profile_sources(design):
    fe = mma_force_profile("fe")
    th = mma_force_profile("thesis")
    assert fe.source == "fe" and th.source == "thesis"
    assert float(fe.kt(0.0)) == pytest.approx(design.force_constant, rel=1e-6)
    assert float(th.kt(0.0)) == pytest.approx(4.5 * math.sqrt(44.3))
    assert float(th.kt(5e-3)) == pytest.approx(0.91 * 4.5 * math.sqrt(44.3))
    assert th.resistance == 44.3 and th.inductance == 0.133 and th.moving_mass == 0.106
    x = np.linspace(-5e-3, 5e-3, 11)
    np.testing.assert_allclose(fe.force(x, 0.5), fe.f0(x) + 0.5 * fe.kt(x))
    assert float(fe.f0(5e-3)) < 0 < float(fe.f0(-5e-3))
    assert set(fe.provenance) >= {"kt", "f0", "resistance", "inductance"}
    # default source comes from the parameter set
    assert mma_force_profile().source == "thesis"
    with pytest.raises(NanoposError, match="outside the modelled range"):
        fe.kt(0.02)
    with pytest.raises(NanoposError, match="choose from"):
        mma_force_profile("maxwell")


def test_fe_beta_map_matches_design_point(design):
    from nanopos.actuator.profile import beta_map_fe

    B = beta_map_fe([12.7e-3], [10e-3, 15e-3])
    assert B.shape == (2, 1)
    assert B[1, 0] == pytest.approx(design.beta, rel=1e-6)
    assert B[0, 0] != pytest.approx(B[1, 0], rel=1e-3)


def test_fe_optimiser_respects_constraints_and_improves(design):
    from nanopos.actuator.profile import optimise_proportions_fe

    o = optimise_proportions_fe()
    g = MMAGeometry()
    assert o.magnet_radius <= g.coil_length - 2 * 5e-3 + 1e-9                      # Eq. (2.11)
    assert o.magnet_radius + o.coil_thickness + 0.5e-3 + 1e-3 + 7.6e-3 <= 36.8e-3 + 1e-9
    assert o.beta_design == pytest.approx(design.beta, rel=1e-6)
    assert o.beta >= o.beta_design
    with pytest.raises(NanoposError, match="Eq. \\(2.11\\)"):
        optimise_proportions_fe(MMAGeometry(coil_length=12e-3, back_iron_length=40e-3), radius_bounds=(4e-3, 25e-3))
