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
        assert h["metrics/peak_error_m"][()] == out["metrics"]["peak_error_m"]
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


def test_json_carries_the_warnings_printed_on_stderr(capsys):
    """The physics twin's off-centre stability warning reaches --json users too (key "warnings")."""
    rc = main(["simulate", "xy", "step", "--no-log", "--json", "--dwell", "0.2"])
    assert rc == 0
    cap = capsys.readouterr()
    out = json.loads(cap.out)
    assert len(out["warnings"]) == 1 and "unstable" in out["warnings"][0]
    assert cap.err.count("nanopos: warning:") == 1 and out["warnings"][0] in cap.err
    rc = main(["simulate", "xy", "hold", "--duration", "1", "--no-log", "--json"])
    assert rc == 0 and json.loads(capsys.readouterr().out)["warnings"] == []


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


# ---------------------------------------------------------------- frictions of issue 15
def test_sine_json_names_each_power_once_and_echoes_its_inputs(tmp_path, capsys):
    """Two different values were both called mean_power_w (window vs whole run), and the
    JSON did not say which amplitude/frequency it ran."""
    rc = main(["simulate", "single-axis", "sine", "--amplitude", "1e-3", "--frequency", "2", "--periods", "2",
               "--no-log", "--json", "--fidelity", "linear"])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    assert "mean_power_w" not in out["metrics"] and "mean_power_w" not in out["limits"]
    assert out["metrics"]["window_mean_power_w"] > 0 and out["limits"]["run_mean_power_w"] > 0
    inp = out["inputs"]
    assert inp["amplitude_m"] == 1e-3 and inp["frequency_hz"] == 2.0 and inp["periods"] == 2
    assert out["settings"]["fidelity"] == "linear" and out["settings"]["seed"] == 0
    # every numeric key of the inputs, metrics and limits names its unit (or is a count)
    for k, v in {**inp, **out["metrics"]}.items():
        if isinstance(v, float):
            assert k.rsplit("_", 1)[-1] in ("m", "s", "hz", "v", "w", "db"), k


def test_small_step_settling_is_not_the_whole_dwell(capsys):
    """A 20 nm step reported a settling time equal to the dwell: the 10 nm band was inside the noise."""
    rc = main(["simulate", "single-axis", "step", "--size", "20e-9", "--no-log", "--json"])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    m = out["metrics"]
    assert m["settling_time_s"] is None or m["settling_time_s"] < 0.9 * out["inputs"]["dwell_s"]
    assert m["settling_band_m"] >= 4 * m["measurement_noise_rms_m"]
    if m["settling_time_s"] is None:
        assert out["notes"] and "noise" in out["notes"][0]


def test_plot_shows_the_reference():
    from nanopos.cli.simulate import _figure
    from nanopos.sim import SingleAxisTwin
    from nanopos.sim import experiments as ex

    res = ex.Sine(amplitude=1e-3, frequency=2.0, periods=2).run(SingleAxisTwin(seed=0, fidelity="linear"))
    labels = [ln.get_label() for ln in _figure(res).axes[0].get_lines()]
    assert "reference" in labels and "measured" in labels


def test_log_is_self_describing_with_h5py_alone(tmp_path, capsys):
    """The log lacked the inputs, the axis names of 2-column datasets and numeric metrics."""
    log = tmp_path / "c.h5"
    rc = main(["simulate", "xy", "circle", "--diameter", "2e-3", "--frequency", "1", "--periods", "2",
               "--fidelity", "linear", "--log", str(log), "--json"])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    with h5py.File(log, "r") as h:
        assert h.attrs["format"] == "nanopos-sim-log" and h.attrs["fs_hz"] == 10_000.0
        assert h["inputs"].attrs["diameter_m"] == 2e-3 and h["inputs"].attrs["frequency_hz"] == 1.0
        assert h["inputs"].attrs["periods"] == 2
        for name in ("t", "r", "r_loop", "u", "y", "y_true", "current", "voltage", "power"):
            d = h[name]
            assert d.attrs["unit"] and d.attrs["description"]
            axes = [a.decode() if isinstance(a, bytes) else a for a in d.attrs["axes"]]
            assert axes == (["time", "axis"] if d.ndim == 2 else ["time"])
            if d.ndim == 2:
                assert [c.decode() if isinstance(c, bytes) else c for c in d.attrs["columns"]] == ["X", "Y"]
        for k, v in out["metrics"].items():
            d = h["metrics"][k]
            assert d.dtype == "float64" and d.shape == () and d[()] == v and d.attrs["unit"].lower() == k.rsplit("_", 1)[-1]
        assert h["limits/run_mean_power_w"].attrs["unit"] == "W"
        assert "metrics" not in h.attrs and "limits" not in h.attrs      # no JSON strings


def test_default_periods_measure_after_the_fade_in(tmp_path, capsys):
    """4 periods at 10 Hz ended inside the 0.5 s fade-in: a warning and a metric 21 % low (11.1 vs 14.1 um)."""
    from nanopos.sim.experiments import steady_periods

    assert [steady_periods(f) for f in (1.0, 2.0, 5.0, 10.0, 11.0)] == [4, 4, 4, 6, 7]
    assert main(["simulate", "single-axis", "sine", "--amplitude", "0.5e-3", "--frequency", "10", "--json",
                 "--log", str(tmp_path / "s.h5"), "--fidelity", "linear"]) == 0
    cap = capsys.readouterr()
    out = json.loads(cap.out)
    assert out["inputs"]["periods"] == 6 and out["warnings"] == [] and "fade-in" not in cap.err
    assert main(["simulate", "single-axis", "sine", "--frequency", "10", "--periods", "4", "--json",
                 "--log", str(tmp_path / "s4.h5"), "--fidelity", "linear", "--amplitude", "0.5e-3"]) == 0
    assert "fade-in reaches into the measured period" in capsys.readouterr().err
