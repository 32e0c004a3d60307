"""Every number of the verbs listed in issue 16 is validated: one line naming the option and what is allowed."""

from __future__ import annotations

import copy
import time

import numpy as np
import pytest

from nanopos.identify.io import write_signal_csv

from .conftest import one_line_error


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    d = tmp_path_factory.mktemp("rec")
    rng = np.random.default_rng(0)
    return write_signal_csv(d / "rec.csv", {"u": rng.normal(size=4096), "y": rng.normal(size=4096) * 1e-6}, 1000.0)


DESIGN = [
    (("design", "bearing", "--width", "1e308"), "--width must be a length in [1e-06, 1] m"),
    (("design", "bearing", "--length", "1e308"), "--length must be a length in [1e-06, 1] m"),
    (("design", "bearing", "--stage-mass", "1e300"), "--stage-mass must be a mass"),
    (("design", "mma", "--stroke", "0"), "--stroke must be a length in [1e-06, 1] m"),
    (("design", "mma", "--coil-thickness", "1"), "FE mesh would need about"),
    (("design", "mma", "--magnet-radius", "1e-300"), "FE mesh would need about inf elements"),
    (("design", "bearing", "--thickness", "1e-300"), "--thickness must be a length in [1e-06, 1] m"),
    (("design", "tradeoff", "--beta", "1e308"), "--beta must be a dynamic actuator constant"),
    (("design", "mma", "--wire-diameter", "1e-300"), "--wire-diameter must be a length"),
    (("design", "mma", "--voltage", "30"), "25 V supply limit"),
    (("design", "proportions", "--stroke", "0"), "--stroke must be a positive length [m]"),
    (("design", "tradeoff", "--scan-frequency", "0"), "--scan-frequency must be a frequency in [0.001, 100000] Hz"),
    (("design", "thermal", "--design-target", ""), "--design-target must be one of coil, bobbin"),
    (("design", "thermal", "--power", "0"), "--power must be positive"),
    (("design", "wire", "--power", "100"), "--power 100 W is above the driver rating of 20 W"),
    (("design", "wire", "--voltage-limit", "1000"), "--voltage-limit 1000 V is above the 25 V supply limit"),
    (("design", "wire", "--power", "nan"), "--power must be positive and finite"),
]

FLEXURE = [
    # integer options: bounded by typer's min/max (exit 2, "Invalid value for '--grid': ...")
    (("--grid", "99999999999999999999"), "Invalid value for '--grid': Input should be less than or equal to 1000"),
    (("--workers", "99999999999999999999"), "Invalid value for '--workers': Input should be less than or equal to 64"),
    (("--range", "0"), "--range must be a half range in (0, 0.01] m"),
    (("--seed", "-1"), "Invalid value for '--seed': Input should be greater than or equal to 0"),
    (("--chunk", "0"), "Invalid value for '--chunk': Input should be greater than or equal to 1"),
]

IDENTIFY = [
    (("--f-max", "inf"), "--f-max must be a frequency > 0 Hz (finite)"),
    (("--nperseg", "0"), "Invalid value for '--nperseg': Input should be greater than or equal to 8"),
    (("--per-decade", "99999"), "Invalid value for '--per-decade': Input should be less than or equal to 1000"),
    (("--output-scale", "1e308"), "--output-scale must be a non-zero factor"),
    (("--output-scale", "0"), "--output-scale must be a non-zero factor"),
    (("--fs", "-3"), "--fs must be a sample rate"),
]

EXCITE = [
    (("--u-max", "0"), "--u-max must be an amplitude"),
    (("--u-max", "50"), "--u-max 50 V is above the +-10 V DAC range of system 'single-axis' (electronics.dac_range"),
    (("--u-max", "11"), "--u-max 11 V is above the +-10 V DAC range"),
    (("--kind", "multisine", "--u-max", "50"), "--u-max 50 V is above the +-10 V DAC range"),
    (("--kind", "multisine", "--u-max", "7"), "the multisine peaks at"),
]


@pytest.mark.parametrize("args, needle", DESIGN)
def test_design_numbers(cli, args, needle):
    t0 = time.perf_counter()
    code, _, err = cli(*args)
    assert one_line_error(code, err) and needle in err, err
    assert time.perf_counter() - t0 < 30          # refused before any FE solve, never a hang


@pytest.mark.parametrize("args, needle", FLEXURE)
def test_montecarlo_numbers(cli, tmp_path, args, needle):
    code, _, err = cli("flexure", "montecarlo", "mech1", "--out", tmp_path / "r.h5", *args)
    assert one_line_error(code, err) and needle in err, err
    assert not (tmp_path / "r.h5").exists()


@pytest.mark.parametrize("args, needle", IDENTIFY)
def test_identify_numbers(cli, recording, args, needle):
    code, _, err = cli("identify", "--data", recording, "--orders", "2/5", *args)
    assert one_line_error(code, err) and needle in err, err


def test_identify_seed_on_twin(cli):
    code, _, err = cli("identify", "--on-twin", "single-axis", "--seed", "-1")
    assert one_line_error(code, err) and "Invalid value for '--seed'" in err and "greater than or equal to 0" in err, err


@pytest.mark.parametrize("args, needle", EXCITE)
def test_excite_within_the_dac(cli, tmp_path, args, needle):
    out = tmp_path / "ex.csv"
    code, _, err = cli("identify", "excite", out, "--period-s", "0.5", "--periods", "2", *args)
    assert one_line_error(code, err) and needle in err, err
    assert not out.exists()                        # nothing above the DAC is ever written for a rig


def test_excite_at_the_dac_limit_is_allowed(cli, tmp_path):
    out = tmp_path / "ex.csv"
    code, out_text, err = cli("identify", "excite", out, "--period-s", "0.5", "--periods", "2", "--u-max", "10")
    assert code == 0, err
    assert "peak 10 V" in out_text


def _mech_file(tmp_path, mutate):
    import tomli_w

    from nanopos.flexure import library as L

    d = copy.deepcopy(L.description("mech1"))
    mutate(d)
    p = tmp_path / "m.toml"
    p.write_bytes(tomli_w.dumps(d).encode())
    return p


def test_mechanism_with_absurd_mass(cli, tmp_path):
    p = _mech_file(tmp_path, lambda d: d["stage"][0].__setitem__("mass", 1e300))
    code, _, err = cli("flexure", "modes", p)
    assert one_line_error(code, err) and "'mass' = 1e+300 kg is outside the physical range" in err, err


def test_mechanism_nested_5000_deep(cli, tmp_path):
    p = tmp_path / "deep.toml"
    p.write_text('name = "d"\nx = ' + "[" * 5000 + "]" * 5000 + "\n")
    code, _, err = cli("flexure", "zeros", p)
    assert one_line_error(code, err) and "nested too deeply" in err, err


def test_mechanism_dict_nested_deep_refused_by_build():
    from nanopos.errors import NanoposError
    from nanopos.flexure import library as L
    from nanopos.flexure import mechanism as M

    d = L.description("mech1")
    deep: list = []
    d["description"] = deep
    for _ in range(5000):
        deep.append([])
        deep = deep[0]
    with pytest.raises(NanoposError, match="nested more than"):
        M.build(d)


def test_no_runtime_warnings_on_refusals(cli, recording):
    for args in (("design", "bearing", "--width", "1e308"), ("identify", "--data", recording, "--orders", "2/5",
                                                               "--output-scale", "1e308")):
        code, _, err = cli(*args)
        assert "Warning" not in err and one_line_error(code, err), err


@pytest.mark.parametrize("args, needles", [
    (("flexure", "montecarlo", "--help"), ("1..1000", "0..64", "(0, 0.01]", "0..2^63-1")),
    (("identify", "--help"), ("at most 1000", "8..20000000", "1e-15 <= |K| <=")),
    (("design", "mma", "--help"), ("12000",)),
])
def test_bounds_are_shown_in_help(cli, args, needles):
    code, out, _ = cli(*args)
    flat = " ".join(out.replace("│", " ").split())
    assert code == 0 and all(n in flat for n in needles), flat


def test_help_bounds_match_the_library():
    from nanopos.cli import design, identify
    from nanopos.flexure import montecarlo as mc

    assert (mc.MAX_GRID, mc.MAX_WORKERS, mc.MAX_HALF_RANGE, mc.MAX_SEED) == (1000, 64, 0.01, 2**63 - 1)
    assert identify.MAX_PER_DECADE == 1000 and identify.MAX_SEGMENT == 20_000_000
    assert design.MAX_FE_CELLS == 12_000
