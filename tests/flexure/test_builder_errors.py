"""A user's mechanism with a typo or impossible geometry gets a message naming the element."""

import copy

import pytest

from nanopos.errors import NanoposError
from nanopos.flexure import analysis as A
from nanopos.flexure import library as L
from nanopos.flexure import mechanism as Mm


def base():
    return copy.deepcopy(L.mech1())


def test_typo_in_key_names_the_element():
    d = base()
    d["dpfm"][0]["secondry"] = "2"
    with pytest.raises(NanoposError, match=r"dpfm 'D'.*unknown key\(s\) secondry"):
        Mm.build(d)


def test_typo_in_stage_reference():
    d = base()
    d["dpfm"][0]["ends"] = ["1", "33"]
    with pytest.raises(NanoposError, match=r"dpfm 'D': 'ends\[1\]' refers to unknown stage '33'"):
        Mm.build(d)


def test_unknown_section():
    d = base()
    d["stages"] = []
    with pytest.raises(NanoposError, match="unknown section"):
        Mm.build(d)


def test_negative_length_names_the_element():
    d = base()
    d["dpfm"][0]["length"] = -0.05
    with pytest.raises(NanoposError, match=r"dpfm 'D': 'length' must be > 0"):
        Mm.build(d)


def test_negative_mass():
    d = base()
    d["stage"][1]["mass"] = -1
    with pytest.raises(NanoposError, match=r"stage '2': 'mass' must be > 0"):
        Mm.build(d)


def test_stage_with_no_connection():
    d = base()
    d["stage"].append({"name": "lonely", "mass": 0.1})
    with pytest.raises(NanoposError, match="stage 'lonely' has no connection"):
        Mm.build(d)


def test_unconstrained_dof_names_stage_and_axis():
    d = base()
    d["spring"] = []            # frame 3 then floats along X on its roller
    with pytest.raises(NanoposError, match=r"unconstrained DoF along \d\.x"):
        A.model(d, 0.0)


def test_non_numeric_value():
    d = base()
    d["spring"][0]["stiffness"] = "stiff"
    with pytest.raises(NanoposError, match=r"spring 'kA': 'stiffness' must be a number"):
        Mm.build(d)


def test_bad_model_and_duplicate_names():
    d = base()
    d["model"] = "exact"
    with pytest.raises(NanoposError, match="model must be"):
        Mm.build(d)
    d = base()
    d["stage"].append({"name": "2", "mass": 0.1})
    with pytest.raises(NanoposError, match="stage '2': duplicate"):
        Mm.build(d)


def test_user_toml_file(tmp_path):
    p = tmp_path / "my.toml"
    p.write_text("""
name = "single_dpfm"
[beam]
length = 0.05
thickness = 0.6e-3
height = 0.02
youngs_modulus = 7e10
[[stage]]
name = "s"
mass = 0.2
[[stage]]
name = "m"
mass = 0.02
[[dpfm]]
name = "D"
ends = ["s", "ground"]
secondary = "m"
beam_axis_deg = 0
[[input]]
name = "F"
stage = "s"
axis_deg = 90
[[output]]
name = "Y"
stage = "s"
axis_deg = 90
""")
    fm = A.model(str(p), 0.0)
    assert fm.lin.M.shape[1] == 2
    p.write_text("name = [unclosed")
    with pytest.raises(NanoposError, match="not valid TOML"):
        A.model(str(p))
    with pytest.raises(NanoposError, match="does not exist"):
        A.model(str(tmp_path / "missing.toml"))
    with pytest.raises(NanoposError, match="unknown mechanism"):
        A.model("mech9")


def test_bad_mass_deviation():
    with pytest.raises(NanoposError, match="no stage '99'"):
        A.model("mech2", mass_dev={"99": 10})
    with pytest.raises(NanoposError, match="> -100"):
        A.model("mech2", mass_dev={"2": -150})


def test_redundant_constraints_are_named():
    d = base()
    d["roller"].append({"name": "r3bis", "stage": "3", "free_axis_deg": 0.0})
    with pytest.raises(NanoposError, match="redundant constraints"):
        A.model(d, 0.0)
