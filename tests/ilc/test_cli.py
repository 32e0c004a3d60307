"""The `nanopos ilc` verbs: JSON output, one-line errors, refusal of bad logs."""

import json

import numpy as np

from nanopos.cli.main import main


def test_analyze_json(capsys):
    assert main(["ilc", "analyze", "--system", "xy", "--learning", "zpetc", "--q-cutoff-hz", "200", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert abs(out["max_criterion"] - 0.5) < 0.01 and out["monotonic"]


def test_analyze_printed_loop_not_monotonic(capsys):
    assert main(["ilc", "analyze", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["max_criterion"] > 1 and out["exceeds_one_from_hz"] > 300


def test_update_refuses_nan_and_writes(tmp_path, capsys):
    cfg = tmp_path / "ilc.toml"
    cfg.write_text("fs_hz = 10000.0\nn_samples = 100\n[learning]\nkind = 'phase-lead'\ngain = 0.5\nlead_samples = 2\n")
    e = np.sin(np.arange(100) / 5.0) * 1e-6
    log = tmp_path / "trial.csv"
    np.savetxt(log, np.column_stack([np.arange(100) / 1e4, e, 0 * e]), delimiter=",", header="t,e,u", comments="")
    out = tmp_path / "u.csv"
    assert main(["ilc", "update", "--log", str(log), "--config", str(cfg), "--out", str(out)]) == 0
    assert out.exists()
    assert main(["ilc", "update", "--log", str(log), "--config", str(cfg), "--out", str(out)]) == 1
    assert "--force" in capsys.readouterr().err
    e[3] = np.nan
    np.savetxt(log, np.column_stack([np.arange(100) / 1e4, e, 0 * e]), delimiter=",", header="t,e,u", comments="")
    assert main(["ilc", "update", "--log", str(log), "--config", str(cfg), "--out", str(out), "--force"]) == 1
    err = capsys.readouterr().err
    assert err.startswith("nanopos: error:") and "NaN" in err and "Traceback" not in err


def test_run_linear_backend(tmp_path, capsys):
    log = tmp_path / "run.h5"
    rc = main(["ilc", "run", "--backend", "linear", "--iterations", "6", "--loop-gain-factor", "0.631",
               "--log", str(log), "--json"])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    assert out["final_rms_nm"] < 0.2 * out["initial_rms_nm"]
    rc = main(["ilc", "run", "--backend", "linear", "--iterations", "8", "--loop-gain-factor", "0.631",
               "--log", str(log), "--resume", "--json"])
    assert rc == 0 and json.loads(capsys.readouterr().out)["iterations"] == 8
