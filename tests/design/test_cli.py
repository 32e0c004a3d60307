"""`nanopos design ...` commands."""

import json

import pytest

from nanopos.cli.main import main


def run(capsys, *args):
    code = main(list(args))
    out = capsys.readouterr()
    return code, out.out, out.err


def test_mma_json(capsys):
    code, out, _ = run(capsys, "design", "mma", "--json")
    assert code == 0
    d = json.loads(out)
    assert 40 < d["resistance_ohm"] < 48 and 0.05 < d["nonuniformity"] < 0.1
    assert d["electrical_time_constant_s"] == pytest.approx(d["inductance_h"] / d["resistance_ohm"])
    assert d["ironfree_force_constant_fe_n_per_a"] == pytest.approx(d["ironfree_force_constant_magpylib_n_per_a"], rel=3e-3)


def test_mma_plot_and_no_overwrite(capsys, tmp_path):
    f = tmp_path / "kt.png"
    code, _, _ = run(capsys, "design", "mma", "--plot", str(f))
    assert code == 0 and f.stat().st_size > 1000
    code, _, err = run(capsys, "design", "mma", "--plot", str(f))
    assert code == 1 and "--force" in err
    code, _, _ = run(capsys, "design", "mma", "--plot", str(f), "--force")
    assert code == 0


@pytest.mark.parametrize("args, msg", [
    (("design", "mma", "--power", "25"), "above the driver rating of 20 W (by 5 W)"),
    (("design", "mma", "--stroke", "8e-3"), "longer than the magnet allows"),
    (("design", "mma", "--coil-length", "30e-3"), "do not fit inside the back iron"),
    (("design", "mma", "--magnet-radius", "-1e-3"), "must be positive"),
    (("design", "tradeoff", "--power", "21"), "above the driver rating"),
    (("design", "thermal", "--power", "30"), "above the driver rating"),
    (("design", "wire", "--gauge-min", "30", "--gauge-max", "20"), "gauges must satisfy"),
    (("design", "wire", "--voltage-limit", "inf"), "must be positive"),
    (("design", "proportions", "--stroke", "-1e-3"), "stroke must be a non-negative length"),
    (("design", "proportions", "--stroke", "nan"), "stroke must be a non-negative length"),
    (("design", "proportions", "--stroke", "1"), "outside the search range"),
    (("design", "proportions", "--coil-separation", "-1e-3"), "coil separation must be"),
    (("design", "proportions", "--max-outer-radius", "-1"), "max outer radius must be"),
    (("design", "proportions", "--max-outer-radius", "5e-3"), "below the smallest design considered"),
    (("design", "tradeoff", "--natural-frequency", "-5"), "natural frequency must be a positive"),
    (("design", "tradeoff", "--driver-rating", "0"), "driver rating must be"),
    (("design", "tradeoff", "--stroke", "nan"), "stroke must be a positive length"),
    (("design", "mma", "--plot", "kt.txt"), "unsupported extension"),
])
def test_refusals_are_one_line(capsys, args, msg):
    code, out, err = run(capsys, *args)
    assert code == 1
    assert err.startswith("nanopos: error:") and msg in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("args, msg", [
    (("design", "wire", "--gauge-min", "-1"), "Invalid value for '--gauge-min': Input should be greater than or equal to 0"),
    (("design", "wire", "--gauge-max", "47"), "Invalid value for '--gauge-max': Input should be less than or equal to 46"),
])
def test_gauge_bounds_are_option_ranges(capsys, args, msg):
    """0 <= --gauge-min and --gauge-max <= 46 are typer's min/max: a usage error (exit 2) naming the option."""
    code, _, err = run(capsys, *args)
    assert code == 2 and err.startswith("nanopos: error:") and msg in err and len(err.strip().splitlines()) == 1


def test_tradeoff_json(capsys):
    code, out, _ = run(capsys, "design", "tradeoff", "--natural-frequency", "25", "--json")
    d = json.loads(out)
    assert code == 0 and d["max_natural_frequency_hz"] == pytest.approx(28.24, abs=0.01)
    assert 0 < d["power_needed_w"] < 20 and d["range_reachable_m"] > 5e-3


def test_wire_json(capsys):
    code, out, _ = run(capsys, "design", "wire", "--json")
    d = json.loads(out)
    row = next(r for r in d["rows"] if r["awg"] == 25)
    assert row["max_current_with_voltage_limit_a"] == pytest.approx(25 / row["resistance_ohm"])
    assert d["thinnest_gauge_within_voltage_limit"] == 24


def test_thermal_json(capsys):
    code, out, _ = run(capsys, "design", "thermal", "--no-tms", "--hours", "1", "--json")
    d = json.loads(out)
    assert code == 0 and d["final_rise_k"]["bobbin"] > d["final_rise_k"]["stage"] > 0
    assert d["duration_s"] == 3600 and d["with_tms"] is False and "ice_melt_fraction_end" not in d
    # the network is linear in the heat input (Fig. 2.18 model): half the power, half every rise
    code, out, _ = run(capsys, "design", "thermal", "--no-tms", "--hours", "1", "--power", "10", "--json")
    h = json.loads(out)
    for node, rise in d["final_rise_k"].items():
        assert h["final_rise_k"][node] == pytest.approx(rise / 2, rel=1e-9, abs=1e-12)


def test_proportions_json(capsys):
    code, out, _ = run(capsys, "design", "proportions", "--json")
    d = json.loads(out)
    assert code == 0 and d["beta_lumped_sqrt_hz"] > 0 and d["magnet_length_m"] == pytest.approx(20e-3)


def test_bearing_wraps_flexure_model(capsys):
    from nanopos.flexure import bearing as fb

    code, out, err = run(capsys, "design", "bearing", "--json", "--thickness", "0.6e-3")
    assert code == 0, err
    d = json.loads(out)
    assert d == pytest.approx(fb.thesis_bearing(thickness=0.6e-3).as_unit_dict())
    # 2 DPFMs in parallel, each 12 E I / L^3 (§2.3.3, Eq. 4.7): the stiffness scales with T^3
    code, out, _ = run(capsys, "design", "bearing", "--json", "--thickness", "1.2e-3")
    assert json.loads(out)["motion_stiffness_n_per_m"] == pytest.approx(8 * d["motion_stiffness_n_per_m"], rel=1e-12)


def test_bearing_json_keys_carry_units_and_values_are_float64(capsys):
    """Issue 15: keys without units, and values that looked like float32."""
    from fractions import Fraction

    import numpy as np

    code, out, err = run(capsys, "design", "bearing", "--json", "--thickness", "0.6e-3")
    assert code == 0, err
    d = json.loads(out)
    unitless = {"safety_factor", "snap_in_margin", "snap_in_stable"}
    for k in d:
        assert k in unitless or k.rsplit("_", 1)[-1] in ("m", "pa", "hz", "kg") or k.endswith("_n_per_m"), k
    # 2 x 12 E I / L^3 with I = W T^3 / 12, exact in rationals, then rounded once to float64
    E, W, T, L = (Fraction(x) for x in ("68.9e9", "25.4e-3", "0.6e-3", "80e-3"))
    exact = float(2 * E * W * T ** 3 / L ** 3)
    k = d["motion_stiffness_n_per_m"]
    assert k == pytest.approx(exact, rel=4e-16)
    assert float(np.float32(exact)) != pytest.approx(exact, rel=4e-16)    # a float32 path would fail above


def test_help_texts(capsys):
    for cmd in ("mma", "tradeoff", "bearing", "wire", "thermal", "proportions"):
        code, out, _ = run(capsys, "design", cmd, "--help")
        assert code == 0 and "--json" in out


@pytest.mark.parametrize("args", [("mma",), ("tradeoff", "--natural-frequency", "25"), ("wire",),
                                  ("thermal", "--no-tms", "--hours", "1"), ("proportions",)])
def test_design_json_keys_carry_their_units(capsys, args):
    from nanopos.cli.design import JSON_UNITS

    code, out, _ = run(capsys, "design", *args, "--json")
    assert code == 0
    dimensionless = {"copper_fill", "turns_per_coil", "nonuniformity", "awg", "evaluations", "ice_melt_fraction_end",
                     "thinnest_gauge_within_voltage_limit", "with_tms"}

    def keys(d):
        for k, v in d.items():
            yield k, v
            if isinstance(v, dict):
                yield from keys(v)
            if isinstance(v, list):
                for item in v:
                    if isinstance(item, dict):
                        yield from keys(item)

    suffixes = {f"_{u}" for u in JSON_UNITS.values()}
    node_names = {"coil", "bobbin", "housing", "magnet", "frame", "stage"}     # thermal nodes (in *_k dicts)
    for k, v in keys(json.loads(out)):
        if isinstance(v, (int, float)) and not isinstance(v, bool) or isinstance(v, dict):
            assert k in dimensionless or k in node_names or any(k.endswith(s) for s in suffixes), k
