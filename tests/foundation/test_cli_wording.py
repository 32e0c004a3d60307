"""CLI wordings a new user met on a voice-coil stage of their own (0.3 kg, 4 kN/m, zeta 0.01,
8 N/A, 3 ohm, 1.5 mH, 1 A/V current drive, 10 kHz loop, one sample of delay, +-2 mm stroke)."""

import json

import pytest

from nanopos.cli.common import cli_limit_message, command_words
from nanopos.cli.export import pole_move_text
from nanopos.cli.main import main
from nanopos.errors import ActuatorLimitError

STAGE = """
[meta]
name = "my-vc-stage"
description = "user voice-coil stage"
amplifier_mode = "current"

[loop]
rate = { value = 10000.0, unit = "Hz", source = "user" }
delay_samples = { value = 1, unit = "samples", source = "user" }

[electronics]
amplifier_gain = { value = 1.0, unit = "A/V", source = "user" }
amplifier_bandwidth = { value = 5000.0, unit = "Hz", source = "user" }
amplifier_snr = { value = 100.0, unit = "dB", source = "user" }
amplifier_thd = { value = -80.0, unit = "dB", source = "user" }
dac_bits = { value = 16, unit = "bit", source = "user" }
dac_range = { value = 10.0, unit = "V", source = "user" }
sensor_quantization = { value = 1.0e-9, unit = "m", source = "user" }
sensor_noise_rms = { value = 2.0e-9, unit = "m", source = "user" }

[limits]
power = { value = 50.0, unit = "W", source = "user" }
voltage = { value = 24.0, unit = "V", source = "user" }
stroke = { value = 2.0e-3, unit = "m", source = "user" }

[disturbances]
floor_vibration_rms = { value = 0.0, unit = "m", source = "user" }

[axis.x.actuator]
kind = "voice_coil"
force_constant = { value = 8.0, unit = "N/A", source = "user" }
resistance = { value = 3.0, unit = "ohm", source = "user" }
inductance = { value = 1.5e-3, unit = "H", source = "user" }
moving_mass = { value = 0.0, unit = "kg", source = "user" }

[axis.x.flexure]
kind = "lumped"
mass = { value = 0.3, unit = "kg", source = "user" }
stiffness = { value = 4000.0, unit = "N/m", source = "user" }
damping_ratio = { value = 0.01, unit = "-", source = "user" }

[axis.x.controller]
# nanopos control shape --crossover 200 --phase-margin 40 (PM 40 deg, GM 10.5 dB)
kind = "tf"
domain = "s"
gain = 131069.43653096001
num = [[1.0, 251.32741228718345], [1.0, 586.6642400066823], [1.0, 586.6642400066823], [1.0, 586.6642400066823]]
den = [[1.0, 0.0], [1.0, 1322.422600184574], [1.0, 1322.422600184574], [1.0, 1322.422600184574]]
unit = "V/m"
source = "nanopos control shape"
"""


@pytest.fixture
def stage(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "mysys.toml").write_text(STAGE, encoding="utf-8")
    return "mysys.toml"


def _error(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    return err[0]


def test_ilc_run_limit_hint_names_its_own_options(stage, capsys):
    """`ilc run` said "pass on_limit='warn'": a Python argument, no option of the command."""
    assert main(["ilc", "run", "--system", stage, "--iterations", "3"]) == 1
    line = _error(capsys)
    assert line.startswith("nanopos: error: experiment exceeds actuator limits: stage position reached ")
    assert "beyond the +-2 mm stroke" in line
    assert line.endswith("(give a smaller --amplitude-mm, or --diameter-mm for a circle)")
    assert "on_limit" not in line


def test_identify_on_twin_limit_hint_names_its_own_options(stage, capsys):
    assert main(["identify", "--on-twin", stage]) == 1
    line = _error(capsys)
    assert "drive voltage peaked at 34.5 V > 24 V limit" in line
    assert line.endswith("(lower --u-max [V] or --bound-um [um] of the chirp)")
    assert "on_limit" not in line


def test_limit_message_per_command():
    exc = ActuatorLimitError("experiment exceeds actuator limits: DAC saturated on 3 samples (range +-10 V) "
                             f"({ActuatorLimitError.PYTHON_HINT})")
    assert exc.problem == "experiment exceeds actuator limits: DAC saturated on 3 samples (range +-10 V)"
    assert command_words(["simulate", "--system", "f.toml", "sine"]) == ("simulate",)
    assert command_words(["ilc", "run", "--iterations", "3"]) == ("ilc", "run")
    assert cli_limit_message(exc, ("simulate",)) == (
        f"{exc.problem} (reduce --amplitude, --size or --diameter, or pass --on-limit warn to simulate anyway)")
    assert cli_limit_message(exc, ("ilc", "run")).endswith("(give a smaller --amplitude-mm, or --diameter-mm "
                                                           "for a circle)")
    assert cli_limit_message(exc, ("reproduce",)) == f"{exc.problem} (reduce the amplitude of the experiment)"
    # the library message (for Python callers) keeps its hint
    assert str(exc).endswith("(reduce the amplitude, or pass on_limit='warn' to simulate anyway)")


def test_simulate_step_on_a_one_axis_system(stage, capsys):
    """The "not checked" hint named a TWIN argument `simulate --system` does not take; the step's
    inputs showed "axis": 1 on a one-axis system (the stepped axis of an XY twin)."""
    assert main(["simulate", "--system", stage, "step", "--no-log"]) == 0
    out = capsys.readouterr().out
    line = next(ln for ln in out.splitlines() if "not checked" in ln)
    assert line.strip() == ("not checked (no rating in the system): limits.peak_power, limits.current; add one in "
                            "the system file or with `nanopos simulate --system mysys.toml --set "
                            "limits.peak_power=VALUE step` (SI units)")
    assert "inputs: size_m=0.0001, n_steps=2, dwell_s=0.5, start_m=0, rise_time_s=0.05" in out
    assert main(["simulate", "--system", stage, "step", "--no-log", "--json"]) == 0
    inputs = json.loads(capsys.readouterr().out)["inputs"]
    assert "axis" not in inputs and inputs["size_m"] == 1e-4


def test_simulate_xy_step_names_the_stepped_axis(capsys):
    assert main(["simulate", "xy", "step", "--fidelity", "linear", "--no-log", "--json",
                 "--size", "1e-4", "--dwell", "0.2"]) == 0
    inputs = json.loads(capsys.readouterr().out)["inputs"]
    assert inputs["axis"] == 1 and inputs["axis_name"] == "y"


def test_export_prints_the_measured_pole_move(stage, capsys):
    """It printed "poles after rounding move by <= 0 (relative)"."""
    assert pole_move_text(0.0) == "poles unchanged by rounding (exact)"
    assert pole_move_text(1.234e-16) == "poles after rounding move by at most 1.2e-16 (relative)"
    assert main(["export", "c", "--controller", "single-axis", "--out", "rig"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert "poles unchanged by rounding (exact)" in out[1]            # F(s): a real pole, exact
    assert "<= 0" not in "".join(out) and "move by at most" in out[0]


def test_python_warnings_of_a_command_are_one_nanopos_line(tmp_path, capsys):
    """A library warning used to print as 'path/compose.py:506: UserWarning: ...' plus a source line."""
    import warnings

    import control

    from nanopos.cli.main import main
    from nanopos.identify.fit import FitResult
    from nanopos.identify.io import write_model_toml
    from nanopos.system import bundled_text

    write_model_toml(tmp_path / "plant.toml", FitResult(control.tf([26.49e3], [1.0, 2.007, 1.349e4]),
                                                        delay_s=181.7e-6, method="sk", orders=(0, 2)))
    (tmp_path / "s.toml").write_text(bundled_text("single-axis").replace(
        'from = "single_axis:P"', 'kind = "model"\nfile = "plant.toml"'))
    with warnings.catch_warnings():
        warnings.simplefilter("always")
        main(["control", "analyze", "--system", str(tmp_path / "s.toml")])
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if "warning" in ln.lower()]
    assert lines and all(ln.startswith("nanopos: warning: ") for ln in lines), err
    assert "131.7 us stay unmodelled" in lines[0] and "UserWarning" not in err and ".py:" not in err
