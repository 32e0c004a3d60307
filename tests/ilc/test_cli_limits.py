"""`nanopos ilc run` on the twin stops at the actuator limits; `ilc update` says when it assumes u = 0."""

import numpy as np

from nanopos.cli.main import main


def test_run_beyond_actuator_limits_is_refused_in_one_line(capsys, tmp_path):
    log = tmp_path / "big.h5"
    assert main(["ilc", "run", "--amplitude-mm", "100", "--iterations", "2", "--log", str(log)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("nanopos: error:") and "25 V" in err[0]


def test_thesis_sine_starts_within_limits_thanks_to_fade_in(capsys):
    assert main(["ilc", "run", "--iterations", "2", "--json"]) == 0
    assert '"stop_reason"' in capsys.readouterr().out


def test_update_notes_missing_input_column(tmp_path, capsys):
    cfg = tmp_path / "ilc.toml"
    cfg.write_text("fs_hz = 10000.0\nn_samples = 100\n[learning]\nkind = 'phase-lead'\ngain = 0.5\nlead_samples = 2\n")
    e = np.sin(np.arange(100) / 5.0) * 1e-6
    log = tmp_path / "trial.csv"
    np.savetxt(log, np.column_stack([np.arange(100) / 1e4, e]), delimiter=",", header="t,e", comments="")
    assert main(["ilc", "update", "--log", str(log), "--config", str(cfg), "--out", str(tmp_path / "u.csv")]) == 0
    err = capsys.readouterr().err
    assert "assuming u = 0" in err
