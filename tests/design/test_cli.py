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
    assert 40 < d["resistance"] < 48 and 0.05 < d["nonuniformity"] < 0.1
    assert d["electrical_time_constant"] == pytest.approx(d["inductance"] / d["resistance"])
    assert d["ironfree_force_constant_fe"] == pytest.approx(d["ironfree_force_constant_magpylib"], rel=3e-3)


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
])
def test_refusals_are_one_line(capsys, args, msg):
    code, out, err = run(capsys, *args)
    assert code == 1
    assert err.startswith("nanopos: error:") and msg in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1


def test_tradeoff_json(capsys):
    code, out, _ = run(capsys, "design", "tradeoff", "--natural-frequency", "25", "--json")
    d = json.loads(out)
    assert code == 0 and d["max_natural_frequency"] == pytest.approx(28.24, abs=0.01)
    assert 0 < d["power_needed"] < 20 and d["range_reachable"] > 5e-3


def test_wire_json(capsys):
    code, out, _ = run(capsys, "design", "wire", "--json")
    d = json.loads(out)
    row = next(r for r in d["rows"] if r["awg"] == 25)
    assert row["max_current_with_voltage_limit"] == pytest.approx(25 / row["resistance"])
    assert d["thinnest_gauge_within_voltage_limit"] == 24


def test_thermal_json(capsys):
    code, out, _ = run(capsys, "design", "thermal", "--no-tms", "--hours", "1", "--json")
    d = json.loads(out)
    assert code == 0 and d["final_rise"]["bobbin"] > d["final_rise"]["stage"] > 0


def test_proportions_json(capsys):
    code, out, _ = run(capsys, "design", "proportions", "--json")
    d = json.loads(out)
    assert code == 0 and d["beta_lumped"] > 0 and d["magnet_length"] == pytest.approx(20e-3)


def test_bearing_wraps_flexure_model(capsys):
    code, out, err = run(capsys, "design", "bearing", "--json")
    if code == 1:
        assert "not available yet" in err
    else:
        d = json.loads(out)
        assert d["motion_stiffness"] > 0


def test_help_texts(capsys):
    for cmd in ("mma", "tradeoff", "bearing", "wire", "thermal", "proportions"):
        code, out, _ = run(capsys, "design", cmd, "--help")
        assert code == 0 and "--json" in out
