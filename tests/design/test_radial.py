"""Negative radial stiffness: m = 1 Fourier-mode FE and the 3-D magpylib-material-response engine."""

import pytest

from nanopos.actuator import MMAGeometry
from nanopos.actuator import magnetics as fe
from nanopos.actuator.radial import mmr_force, radial_stiffness
from nanopos.errors import NanoposError

G = MMAGeometry()


def test_energy_formulation_gives_the_reluctance_force():
    """U = 1/2 b A^-1 b (scalar potential): -dU/dx equals F0 from the flux-function solve."""
    x, h = 2.5e-3, 0.25e-3
    f_energy = -(fe.magnet_energy(G, x + h) - fe.magnet_energy(G, x - h)) / (2 * h)
    assert f_energy == pytest.approx(float(fe.reluctance_force(G, [x])[0]), rel=0.05)


def test_fe_radial_stiffness_negative_and_mesh_converged():
    k_c = fe.radial_stiffness_fe(G, "coarse")
    k_m = fe.radial_stiffness_fe(G, "medium")
    assert k_c < 0
    assert k_c == pytest.approx(k_m, rel=2e-3)
    assert 1.0e3 < -k_c < 2.5e3  # N/m; thesis 1.3 N/mm


def test_fe_radial_stiffness_scaling_law():
    """Same B everywhere under geometric scaling: forces ~ alpha^2, stiffness ~ alpha."""
    k1 = fe.radial_stiffness_fe(G, "coarse")
    k2 = fe.radial_stiffness_fe(G.scaled(2.0), "coarse")
    assert k2 == pytest.approx(2 * k1, rel=2e-3)


def test_no_iron_no_stiffness():
    from dataclasses import replace

    assert abs(fe.radial_stiffness_fe(replace(G, iron_relative_permeability=1.0))) < 1e-6


@pytest.mark.slow
def test_mmr_axial_force_agrees_with_axisymmetric_fe():
    f_fe = float(fe.reluctance_force(G, [5e-3])[0])
    f_mmr = mmr_force(G, (0.0, 0.0, 5e-3), (16, 1, 8), magnet_cells=60, use_cache=False).force
    assert abs(f_mmr[0]) < 1e-3 and abs(f_mmr[1]) < 1e-3
    assert f_mmr[2] == pytest.approx(f_fe, rel=0.10)


@pytest.mark.slow
def test_mmr_radial_stiffness_agrees_with_fe():
    """The 3-D moment method (24 x 2 x 10 iron cells) and the m = 1 FE give the same k_r."""
    k_mmr = radial_stiffness(G, 0.5e-3, (24, 2, 10), magnet_cells=60, use_cache=False, engine="mmr")
    assert k_mmr == pytest.approx(fe.radial_stiffness_fe(G), rel=0.04)


def test_radial_input_validation():
    with pytest.raises(NanoposError):
        radial_stiffness(G, offset=0.0, engine="mmr")
    with pytest.raises(NanoposError):
        radial_stiffness(G, engine="maxwell")
    with pytest.raises(NanoposError):
        mmr_force(G, (20e-3, 0.0, 0.0))
    with pytest.raises(NanoposError):
        mmr_force(G, cells=(0, 1, 1))


def test_radial_stiffness_default_engine_is_the_fast_fe():
    """The library defaulted to the minutes-long MMR engine while its module and the CLI said FE."""
    assert radial_stiffness(G) == fe.radial_stiffness_fe(G)
    for kw in ({"offset": 0.0}, {"cells": (48, 4, 20)}, {"magnet_cells": 400}, {"use_cache": False}):
        with pytest.raises(NanoposError, match="apply to engine='mmr'"):     # not silently ignored
            radial_stiffness(G, **kw)
