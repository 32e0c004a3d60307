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


import pytest


@pytest.mark.parametrize("args, needle", [
    (["hold", "--duration", "1e9"], "at most"),            # would need TiB of memory
    (["sine", "--frequency", "1e-9"], "at most"),
    (["step", "--steps", "1000000000"], "at most"),
    (["sine", "--frequency", "6000"], "Nyquist"),
    (["hold", "--duration", "0"], "positive"),             # 0 is not "the default"
    (["chirp", "--duration", "0"], "positive"),
    (["step", "--size", "nan"], "finite"),
    (["hold", "--duration", "0.6", "--plot", "p.foo"], "unknown image format"),
])
def test_simulate_bad_numbers_are_one_line(args, needle, capsys):
    assert main(["simulate", "single-axis", *args, "--no-log"]) == 1
    err = capsys.readouterr().err
    assert err.startswith("nanopos: error:") and needle in err and err.count("\n") == 1


def test_simulate_refuses_unusable_outputs_before_running(tmp_path, capsys):
    folder = tmp_path / "d"
    folder.mkdir()
    assert main(["simulate", "single-axis", "hold", "--duration", "0.6", "--no-log", "--plot", str(folder)]) == 1
    assert "is a folder" in capsys.readouterr().err
    png = tmp_path / "p.png"
    png.write_bytes(b"old")
    assert main(["simulate", "single-axis", "hold", "--duration", "0.6", "--log", str(tmp_path / "l.h5"),
                 "--plot", str(png)]) == 1
    assert "exists" in capsys.readouterr().err
    assert png.read_bytes() == b"old" and not (tmp_path / "l.h5").exists()  # nothing written


def test_chirp_amplitude_is_not_silently_replaced(capsys):
    # 5 V through the 5 V/V driver is a 25 V drive: reported, not swapped for 5 mV
    assert main(["simulate", "single-axis", "chirp", "--amplitude", "5", "--duration", "0.5", "--no-log"]) == 1
    assert "limit" in capsys.readouterr().err
