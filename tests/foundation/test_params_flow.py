"""Parameters flow explicitly (issue 10, item 2): no hidden parameter-file reads, one key per quantity.

Physics and model functions take their parameter set as an argument (``ps=None`` resolves to
the bundled thesis set through :func:`nanopos.params.resolve`); only the edges (CLI,
reproduce producers, the bundled defaults in ``nanopos.params``) name a bundled set.  A
what-if is a :meth:`~nanopos.params.ParameterSet.with_values` copy passed in.
"""

import ast
import math
import re
from pathlib import Path

import numpy as np
import pytest

import nanopos
from nanopos import params
from nanopos.errors import NanoposError

ROOT = Path(nanopos.__file__).parent
# the edges, and the files being converted separately (plant, sim, identify.io)
EXCLUDED = ("params/", "cli/", "reproduce/", "plant/", "sim/", "identify/io.py")
_LOAD_CALL = re.compile(r"(?<!\w)_?params\.load\(")


def _excluded(path: Path) -> bool:
    rel = path.relative_to(ROOT).as_posix()
    return any(rel == e or rel.startswith(e) for e in EXCLUDED)


def _load_imports(tree: ast.AST):
    """Names under which ``nanopos.params.load`` is imported (``from nanopos.params import load``)."""
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module in ("nanopos.params", "nanopos.params.core"):
            for alias in node.names:
                if alias.name == "load":
                    yield node.lineno, alias.asname or alias.name


def test_no_hidden_parameter_file_reads():
    bad = []
    for path in sorted(ROOT.rglob("*.py")):
        if _excluded(path):
            continue
        text = path.read_text(encoding="utf-8")
        for k, line in enumerate(text.splitlines(), 1):
            if _LOAD_CALL.search(line):
                bad.append(f"{path.relative_to(ROOT)}:{k}: {line.strip()}")
        for k, name in _load_imports(ast.parse(text)):
            bad.append(f"{path.relative_to(ROOT)}:{k}: imports nanopos.params.load as {name}")
    assert not bad, ("physics/model code reads a parameter file itself; take `ps` as an argument and use "
                     "params.resolve(ps, NAME):\n" + "\n".join(bad))


def test_no_module_level_driver_rating_literal():
    for rel in ("actuator/tradeoff.py", "actuator/profile.py"):
        assert "DRIVER_RATING" not in (ROOT / rel).read_text(encoding="utf-8"), rel


@pytest.mark.parametrize("set_name,key,home", [
    ("mma", "power_limit", ("driver", "power_rating")),
    ("thermal", "power", ("driver", "power_rating")),
    ("mma", "voltage_limit", ("driver", "supply_voltage_limit")),
    ("bearing", "actuator_moving_mass", ("mma", "thesis_moving_mass")),
    ("bearing", "stroke", ("mma", "stroke")),
    ("bearing", "stage_mass", ("mma", "stage_mass")),
])
def test_one_canonical_key_per_quantity(set_name, key, home):
    assert key not in params.bundled(set_name).params
    assert home[1] in params.bundled(home[0]).params


def test_resolve_defaults_to_the_bundled_set():
    ps = params.bundled("bearing")
    assert params.resolve(None, "bearing") is ps
    what_if = ps.with_values(beam_thickness=1e-3)
    assert params.resolve(what_if, "bearing") is what_if
    assert params.bundled("bearing").value("beam_thickness") == 0.75e-3   # the bundled set is untouched


# ---------------------------------------------------------------- what-ifs change the physics
def test_bearing_follows_a_modified_set():
    from nanopos.flexure import bearing as B

    base = B.thesis_bearing()
    bp = params.bundled("bearing")
    T = bp.value("beam_thickness")
    thick = B.thesis_bearing(ps=bp.with_values(beam_thickness=1.2 * T))
    # k = 24 E I / L^3 with I = W T^3 / 12: stiffness ~ T^3, natural frequency ~ T^1.5
    assert thick.motion_stiffness == pytest.approx(base.motion_stiffness * 1.2 ** 3, rel=1e-12)
    assert thick.natural_frequency == pytest.approx(base.natural_frequency * 1.2 ** 1.5, rel=1e-12)
    # the actuator moving mass comes from the MMA set (its one home)
    heavy = B.thesis_bearing(mma_ps=params.bundled("mma").with_values(thesis_moving_mass=0.2))
    m = params.bundled("mma").value("stage_mass") + 0.2
    assert heavy.natural_frequency == pytest.approx(math.sqrt(base.motion_stiffness / m) / (2 * math.pi),
                                                    rel=1e-12)
    assert heavy.motion_stiffness == base.motion_stiffness
    soft = B.thesis_bearing(ps=bp.with_values(youngs_modulus=bp.value("youngs_modulus") / 2))
    assert soft.motion_stiffness == pytest.approx(base.motion_stiffness / 2, rel=1e-12)


def _steady_rise(net):
    """Steady rises [K] of the connected nodes (without the TMS the ice node is a detached dummy)."""
    free = [k for k, n in enumerate(net.names) if n != "ice"]
    K = net.laplacian()[np.ix_(free, free)]
    return np.linalg.solve(K, net.heat[free])


def test_thermal_network_follows_modified_sets():
    from nanopos.thermal import mma_network

    rise = _steady_rise(mma_network(False))
    # the heat input is the driver rating (driver.toml power_rating): half the rating, half the rise
    dp = params.bundled("driver")
    half = dp.with_values(power_rating=dp.value("power_rating") / 2)
    net = mma_network(False, driver_ps=half)
    assert net.heat[net.index("coil")] == half.value("power_rating")
    np.testing.assert_allclose(_steady_rise(net), rise / 2, rtol=1e-12)
    # better convection cools the housing
    th = params.bundled("thermal")
    cool = mma_network(False, ps=th.with_values(h_ambient=2 * th.value("h_ambient")))
    k = cool.index("housing")
    assert _steady_rise(cool)[k] < rise[k]
    # with the TMS the heat pipes are sized at the rated power of the driver set
    assert mma_network(True, driver_ps=half).conductance[net.index("housing"), net.index("ice")] < \
        mma_network(True).conductance[net.index("housing"), net.index("ice")]


def test_mma_design_follows_modified_sets():
    from nanopos.actuator import mma_design, mma_force_profile

    base = mma_design()
    mp = params.bundled("mma")
    rho = mp.value("copper_resistivity")
    hot = mma_design(ps=mp.with_values(copper_resistivity=2 * rho))       # same turns, same FE curves
    assert hot.turns_per_coil == base.turns_per_coil
    assert hot.resistance == pytest.approx(2 * base.resistance, rel=1e-12)
    assert hot.force_constant == pytest.approx(base.force_constant, rel=1e-12)
    assert hot.actuator_constant == pytest.approx(base.actuator_constant / math.sqrt(2), rel=1e-12)
    # the drive limits come from the driver set: the 25 V supply limits the current (V/R)
    dp = params.bundled("driver")
    low_v = mma_design(driver_ps=dp.with_values(supply_voltage_limit=dp.value("supply_voltage_limit") / 2))
    assert low_v.voltage_limit == dp.value("supply_voltage_limit") / 2
    assert low_v.max_current == pytest.approx(base.max_current / 2, rel=1e-12)
    with pytest.raises(NanoposError, match="above the driver rating of 15 W"):
        mma_design(driver_ps=dp.with_values(power_rating=15.0), power_limit=20.0)
    prof = mma_force_profile("thesis", ps=mp.with_values(thesis_moving_mass=0.2))
    assert prof.moving_mass == 0.2


def test_tradeoff_and_amplifier_take_the_driver_rating_from_the_driver_set():
    from nanopos.actuator import tradeoff as tr
    from nanopos.electronics import ServoAmplifier

    dp = params.bundled("driver").with_values(power_rating=15.0)
    with pytest.raises(NanoposError, match="above the driver rating of 15 W"):
        tr.max_natural_frequency(14, 0.106, 0.042, 20.0, 5e-3, 10, driver_ps=dp)
    assert tr.max_natural_frequency(14, 0.106, 0.042, 15.0, 5e-3, 10, driver_ps=dp) > 0
    assert ServoAmplifier.from_params("voltage", ps=dp).power_rating == 15.0
    assert ServoAmplifier("voltage", 5.0, 1e4, 0.0, 0.0, 0.0).power_rating == params.bundled(
        "driver").value("power_rating")


def test_mechanism_library_follows_a_modified_set():
    from nanopos.flexure import library as L

    xp = params.bundled("xy_mechanism")
    d = L.mech1(ps=xp.with_values(mass_motion_stage=2 * xp.value("mass_motion_stage")))
    assert d["stage"][0]["mass"] == 2 * xp.value("mass_motion_stage")
    assert L.description("mech1", ps=xp.with_values(beam_length=0.05))["beam"]["length"] == 0.05
