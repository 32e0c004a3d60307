"""Lumped thermal network with latent heat, against analytic solutions."""


import numpy as np
import pytest

from nanopos.errors import NanoposError
from nanopos.thermal import PhaseChange, ThermalNetwork, encoder_expansion, mma_network, tms_run


def test_single_rc_node_matches_exponential():
    C, g, P = 500.0, 0.4, 20.0
    net = ThermalNetwork(["a"], [C], np.zeros((1, 1)), [g], [P], 20.0)
    res = net.simulate(10000.0, n_out=51)
    exact = 20.0 + P / g * (1 - np.exp(-res["t"] / (C / g)))
    np.testing.assert_allclose(res["T"][0], exact, atol=2e-3)


def test_two_node_steady_state():
    G = np.array([[0.0, 2.0], [2.0, 0.0]])
    net = ThermalNetwork(["a", "b"], [100.0, 100.0], G, [0.0, 1.0], [10.0, 0.0], 0.0)
    T = net.steady_state()
    # 10 W through 1/2 K/W then 1 K/W to ambient: T_b = 10, T_a = 15
    np.testing.assert_allclose(T, [15.0, 10.0], rtol=1e-12)
    res = net.simulate(5000.0, n_out=3)
    np.testing.assert_allclose(res["T"][:, -1], T, atol=1e-3)


def test_melting_plateau_duration_and_energy():
    pc = PhaseChange(mass=0.1, melt_temperature=0.0, latent_heat=334e3, solid_specific_heat=2100.0,
                     liquid_specific_heat=4186.0)
    P = 10.0
    net = ThermalNetwork(["ice"], [1.0], np.zeros((1, 1)), [0.0], [P], 0.0, {0: pc})
    t_melt = pc.mass * pc.latent_heat / P  # 3340 s
    res = net.simulate(t_melt * 1.5, n_out=301, melt_fraction={0: 0.0})
    T = res["T"][0]
    during = res["t"] < 0.98 * t_melt
    assert np.max(np.abs(T[during])) < 1e-6
    np.testing.assert_allclose(res["melt"]["ice"], np.clip(res["t"] / t_melt, 0, 1), atol=2e-3)
    # afterwards: sensible heating of liquid water
    after = res["t"] > 1.02 * t_melt
    np.testing.assert_allclose(T[after], P * (res["t"][after] - t_melt) / (pc.mass * 4186.0), atol=0.05)


def test_network_validation():
    with pytest.raises(NanoposError):
        ThermalNetwork(["a", "b"], [1.0, 1.0], np.array([[0, 1.0], [2.0, 0]]), [0, 0], [0, 0], 0.0)
    with pytest.raises(NanoposError):
        ThermalNetwork(["a"], [0.0], np.zeros((1, 1)), [1.0], [1.0], 0.0)
    with pytest.raises(NanoposError):
        mma_network(True, power=-1.0)


def test_energy_balance_of_thesis_network():
    r = tms_run(False, duration=4 * 3600.0)
    net = r["network"]
    T = r["rise"] + net.ambient_temperature
    stored = np.sum(net.capacity[:, None] * r["rise"], axis=0)
    loss_rate = np.sum(net.ambient_conductance[:, None] * (T - net.ambient_temperature), axis=0)
    lost = np.concatenate([[0.0], np.cumsum(0.5 * (loss_rate[1:] + loss_rate[:-1]) * np.diff(r["t"]))])
    np.testing.assert_allclose(stored + lost, 20.0 * r["t"], rtol=2e-3, atol=5.0)


def test_heat_pipes_sized_by_the_design_rule():
    for target in ("bobbin", "housing"):
        net = mma_network(True, design_target=target)
        T = net.steady_state()
        assert T[net.index(target)] == pytest.approx(net.ambient_temperature, abs=1e-6)
    with pytest.raises(NanoposError):
        mma_network(True, design_target="ice")


def test_tms_keeps_stage_cooler_and_ice_melts():
    a = tms_run(True, design_target="housing")
    b = tms_run(False)
    c = tms_run(True)  # thesis rule: bobbin at room temperature -> housing and stage below it
    k = a["names"].index("stage")
    kb = a["names"].index("bobbin")
    assert np.max(np.abs(a["rise"][k])) < 0.5 < b["rise"][k, -1]
    assert np.max(np.abs(c["rise"][k])) < b["rise"][k, -1] and c["rise"][k, -1] < 0
    assert b["rise"][kb, -1] > 3 * abs(a["rise"][kb, -1])
    assert 0 < a["melt"][-1] < 1  # sized for >= 4 h
    # the melt matches the energy drawn through the heat pipes
    net = a["network"]
    ih, ii = net.index("housing"), net.index("ice")
    g = net.conductance[ih, ii]
    q = g * (a["rise"][ih] - a["rise"][ii]) + net.ambient_conductance[ii] * (-a["rise"][ii])
    E = np.trapezoid(q, a["t"])
    assert a["melt"][-1] == pytest.approx(E / (2.0 * 334e3), rel=1e-2)


def test_encoder_expansion_hand_calc():
    assert encoder_expansion(10.0, 10e-3, 0.6e-6) == pytest.approx(60e-9)
    with pytest.raises(NanoposError):
        encoder_expansion(1.0, -1.0)
