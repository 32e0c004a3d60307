"""`nanopos identify`: excite -> record -> identify -> model TOML -> show, errors as one line."""

import json

import numpy as np
import pytest

from nanopos.cli.main import main
from nanopos.identify.experiment import LinearRig
from nanopos.identify.io import read_model_toml, read_recording, write_signal_csv
from nanopos.plant.linear import single_axis_plant


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    d = tmp_path_factory.mktemp("rec")
    ex = d / "ex.csv"
    assert main(["identify", "excite", str(ex), "--bound-um", "10", "--prior", "single-axis",
                 "--u-max", "4", "--period-s", "2", "--periods", "4"]) == 0
    r = read_recording(ex, output="u")
    y = LinearRig(single_axis_plant(), r.fs, 4e-9, 5e-9, seed=3)(r.u)
    return write_signal_csv(d / "rec.csv", {"u": r.u, "y_um": y * 1e6}, r.fs)


def test_identify_recorded_data_end_to_end(recording, tmp_path, capsys):
    model, plot = tmp_path / "p.toml", tmp_path / "p.png"
    argv = ["identify", "--data", str(recording), "--output", "y_um", "--output-scale", "1e-6",
            "--orders", "2/5", "--period-samples", "20000", "--out", str(model), "--plot", str(plot), "--json"]
    assert main(argv) == 0
    res = json.loads(capsys.readouterr().out)
    poles = {round(p["f_hz"]) for p in res["poles"]}
    assert any(abs(f - 29) <= 1 for f in poles) and any(abs(f - 53) <= 2 for f in poles)
    assert plot.stat().st_size > 10_000
    tf, delay, info = read_model_toml(model)
    assert float(np.real(tf(0j))) == pytest.approx(1.0019e-3, rel=0.01)  # Eq. (3.1) DC gain ~1 mm/V
    assert delay == pytest.approx(50e-6, rel=0.25)
    # refuses to overwrite, then show reads the file back
    assert main(argv) == 1
    assert "exists; pass --force" in capsys.readouterr().err
    assert main(["identify", "show", str(model), "--json"]) == 0
    shown = json.loads(capsys.readouterr().out)
    assert shown["orders"] == [2, 5]


def test_identify_welch_estimator_on_same_record(recording, capsys):
    assert main(["identify", "--data", str(recording), "--output", "y_um", "--output-scale", "1e-6",
                 "--orders", "2/5", "--estimator", "h1", "--nperseg", "20000", "--per-decade", "50",
                 "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    f = [p["f_hz"] for p in res["poles"] if p["kind"] == "complex"]
    assert f[0] == pytest.approx(28.96, rel=0.05)


@pytest.mark.parametrize("args, needle", [
    (["identify", "--data", "nope.csv", "--orders", "2/5"], "no such file"),
    (["identify", "--orders", "2/5", "--data", "{rec}", "--output", "zz"], "no output column 'zz'"),
    (["identify", "--data", "{rec}", "--output", "y_um"], "--orders NB/NA is required"),
    (["identify", "--data", "{rec}", "--output", "y_um", "--orders", "7/5"], "0 <= NB <= NA"),
    (["identify", "--data", "{rec}", "--output", "y_um", "--orders", "x"], "must look like NB/NA"),
    (["identify", "--data", "{rec}", "--on-twin", "xy"], "not both"),
    (["identify", "--data", "{rec}", "--output", "y_um", "--orders", "2/5", "--delay-us", "soon"], "delay-us"),
    (["identify", "--on-twin", "z"], "--on-twin must be single-axis, xy or a system .toml file"),
    (["identify", "excite", "x.txt"], "must end in .csv"),
])
def test_errors_are_one_line(recording, capsys, args, needle):
    argv = [a.replace("{rec}", str(recording)) for a in args]
    assert main(argv) != 0
    err = capsys.readouterr().err.strip()
    assert err.startswith("nanopos: error:") and needle in err
    assert "\n" not in err and "Traceback" not in err


def test_help_texts(capsys):
    assert main(["identify", "--help"]) == 0
    out = capsys.readouterr().out
    assert "--on-twin" in out and "--data" in out and "excite" in out
    assert main(["identify"]) == 0  # no arguments: help, not an error
    assert "--on-twin" in capsys.readouterr().out


def test_identify_on_twin_cli(tmp_path, capsys):
    model = tmp_path / "sa.toml"
    assert main(["identify", "--on-twin", "single-axis", "--periods", "2", "--per-decade", "50", "--out", str(model),
                 "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    f = [p["f_hz"] for p in res["poles"] if p["kind"] == "complex"]
    assert f[0] == pytest.approx(29.5, rel=0.05)  # the twin's plant: 29.52 Hz
    tf, _, info = read_model_toml(model)
    assert info["twin"] == "single-axis" and info["peak_displacement_m"] <= 10e-6


@pytest.mark.parametrize("args, needle", [
    (["--orders", "0/200"], "above"),                                   # was a LinAlgError
    (["--orders", "2/5", "--delay-us", "1e300"], "not shorter than the record"),
])
def test_data_bad_options_are_one_line(recording, capsys, args, needle):
    assert main(["identify", "--data", str(recording), "--output", "y_um", *args]) == 1
    err = capsys.readouterr().err
    assert err.startswith("nanopos: error:") and needle in err and err.count("\n") == 1


@pytest.mark.parametrize("args, needle", [
    (["--orders", "2/5", "--period-samples", "100", "--skip-periods", "-1"],
     "Invalid value for '--skip-periods': Input should be greater than or equal to 0"),
    (["--orders", "2/5", "--period-samples", "1"],
     "Invalid value for '--period-samples': Input should be greater than or equal to 2"),
    (["--orders", "2/5", "--nperseg", "7"], "Invalid value for '--nperseg': Input should be greater than or equal to 8"),
    (["--orders", "2/5", "--per-decade", "1001"],
     "Invalid value for '--per-decade': Input should be less than or equal to 1000"),
    (["--orders", "2/5", "--seed", "-1"], "Invalid value for '--seed': Input should be greater than or equal to 0"),
])
def test_data_integer_bounds_are_option_ranges(recording, capsys, args, needle):
    """Integer bounds are typer's min/max: a usage error (exit 2) naming the option."""
    assert main(["identify", "--data", str(recording), "--output", "y_um", *args]) == 2
    err = capsys.readouterr().err
    assert err.startswith("nanopos: error:") and needle in err and err.count("\n") == 1, err


@pytest.mark.parametrize("args", [["--on-twin", "single-axis", "--periods", "0"], ["excite", "x.csv", "--periods", "0"]])
def test_periods_at_least_one(args, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["identify", *args]) == 2
    err = capsys.readouterr().err
    assert "Invalid value for '--periods': Input should be greater than or equal to 1" in err and err.count("\n") == 1
    assert not (tmp_path / "x.csv").exists()


@pytest.mark.parametrize("args", [["--on-twin", "single-axis", "--period-s", "1e9"],
                                  ["--on-twin", "xy", "--closed-loop", "--periods", "1000000"],
                                  ["excite", "x.csv", "--period-s", "1e9"], ["excite", "x.csv", "--fs", "nan"]])
def test_huge_or_nan_sizes_refused(args, capsys):
    assert main(["identify", *args]) == 1
    err = capsys.readouterr().err
    assert err.startswith("nanopos: error:") and err.count("\n") == 1


@pytest.mark.parametrize("edit, needle", [
    (("delay_s = 0.0", "delay_s = -5.0"), "delay_s"),
    (("delay_s = 0.0", 'delay_s = "x"'), "delay_s"),
    (("iterations = ", 'iterations = "x"\n_old_iterations = '), "iterations"),
])
def test_show_refuses_malformed_models(tmp_path, capsys, edit, needle):
    import control

    from nanopos.identify.fit import FitResult
    from nanopos.identify.io import write_model_toml

    good = tmp_path / "good.toml"
    write_model_toml(good, FitResult(control.tf([1.0], [1.0, 2.0]), 0.0, "sk", (0, 1), 3, True), "fit")
    text = good.read_text()
    assert edit[0] in text
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace(edit[0], edit[1], 1))
    assert main(["identify", "show", str(bad)]) == 1
    err = capsys.readouterr().err
    assert err.startswith("nanopos: error:") and needle in err and err.count("\n") == 1
