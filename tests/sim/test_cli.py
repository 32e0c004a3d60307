"""``nanopos simulate``: metrics, JSON, HDF5 log, overwrite protection, one-line errors."""

import json

import h5py

from nanopos.cli.main import main


def test_simulate_sine_json_and_log(tmp_path, capsys):
    log = tmp_path / "run.h5"
    rc = main(["simulate", "single-axis", "sine", "--amplitude", "1e-3", "--periods", "2", "--log", str(log),
               "--json", "--fidelity", "linear"])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    assert out["experiment"] == "sine" and out["metrics"]["peak_error_m"] > 0
    with h5py.File(log) as h:
        assert h["y"].attrs["unit"] == "m" and h["y"].shape == (10_000,)
        assert json.loads(h.attrs["metrics"])["peak_error_m"] == out["metrics"]["peak_error_m"]
    # refuses to overwrite without --force
    rc = main(["simulate", "single-axis", "sine", "--periods", "2", "--log", str(log)])
    assert rc == 1
    assert "exists" in capsys.readouterr().err
    assert main(["simulate", "single-axis", "sine", "--periods", "2", "--log", str(log), "--force",
                 "--fidelity", "linear"]) == 0


def test_simulate_xy_hold_text_and_plot(tmp_path, capsys):
    png = tmp_path / "hold.png"
    rc = main(["simulate", "xy", "hold", "--duration", "1", "--no-log", "--plot", str(png)])
    assert rc == 0 and png.stat().st_size > 1000
    assert "noise_rms_m" in capsys.readouterr().out


def test_simulate_errors_are_one_line(capsys):
    assert main(["simulate", "single-axis", "circle", "--no-log"]) == 1
    err = capsys.readouterr().err
    assert err.startswith("nanopos: error:") and err.count("\n") == 1
    assert main(["simulate", "single-axis", "sine", "--amplitude", "6e-3", "--frequency", "2", "--no-log"]) == 1
    assert "limits" in capsys.readouterr().err
    assert main(["simulate", "single-axis", "hold", "--fidelity", "nope", "--no-log"]) == 1
