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


import pytest


def _trial(tmp_path, n=100):
    cfg = tmp_path / "ilc.toml"
    cfg.write_text("fs_hz = 10000.0\nn_samples = 100\n")
    e = np.sin(np.arange(n) / 5.0) * 1e-6
    log = tmp_path / "trial.csv"
    np.savetxt(log, np.column_stack([np.arange(n) / 1e4, e, 0 * e]), delimiter=",", header="t,e,u", comments="")
    return cfg, log


@pytest.mark.parametrize("config, needle", [
    ('fs_hz = "x"\nn_samples = 100\n', "fs_hz must be a number"),
    ("fs_hz = 1e4\nn_samples = 100\nlearning = 3\n", "[learning] must be a table"),
    ('fs_hz = 1e4\nn_samples = 100\n[learning]\ngain = "x"\n', "gain must be a finite number"),
    ("fs_hz = 1e4\nn_samples = 100\n[learning]\nlead_samples = 1.5\n", "lead_samples must be an integer"),
    ("fs_hz = 1e4\nn_samples = 100\n[learning]\nlead = 6\n", "unknown key(s) in [learning]"),
    ('fs_hz = 1e4\nn_samples = 100\n[robustness]\norder = "x"\n', "order must be an integer"),
    ("fs_hz = 1e4\nn_samples = 100\n[signals]\nerror = 5\n", "[signals] error"),
    ("fs_hz = 1e4\nn_samples = 1000000000000\n", "n_samples must be an integer in"),
])
def test_update_bad_config_one_line(tmp_path, capsys, config, needle):
    cfg, log = _trial(tmp_path)
    cfg.write_text(config)
    assert main(["ilc", "update", "--log", str(log), "--config", str(cfg), "--out", str(tmp_path / "u.csv")]) == 1
    err = capsys.readouterr().err
    assert err.startswith("nanopos: error:") and needle in err and err.count("\n") == 1
    assert not (tmp_path / "u.csv").exists()


def test_update_bad_recordings_one_line(tmp_path, capsys):
    import h5py
    import scipy.io

    cfg, _ = _trial(tmp_path)
    n = 100
    bad = {"bin.csv": None, "cplx.mat": {"e": np.ones(n) + 1j, "u": np.zeros(n)},
           "str.mat": {"e": "abc", "u": np.zeros(n)}, "wide.mat": {"e": np.ones((n, 3))}}
    needles = {"bin.csv": "not a text CSV", "cplx.mat": "real numbers", "str.mat": "real numbers",
               "wide.mat": "one signal"}
    for name, data in bad.items():
        p = tmp_path / name
        if data is None:
            p.write_bytes(bytes(range(256)) * 4)
        else:
            scipy.io.savemat(p, data)
    damaged = tmp_path / "damaged.h5"
    from nanopos.control.ilc.runner import LOG_FORMAT
    with h5py.File(damaged, "w") as f:
        f.attrs["format"] = LOG_FORMAT
    bad["damaged.h5"], needles["damaged.h5"] = None, "damaged ILC log"
    for name in bad:
        assert main(["ilc", "update", "--log", str(tmp_path / name), "--config", str(cfg),
                     "--out", str(tmp_path / "u.csv")]) == 1, name
        err = capsys.readouterr().err
        assert err.startswith("nanopos: error:") and needles[name] in err and err.count("\n") == 1, (name, err)


@pytest.mark.parametrize("args, needle", [
    (["run", "--frequency-hz", "1e-9", "--iterations", "1"], "at most"),
    (["run", "--amplitude-mm", "inf", "--iterations", "1"], "positive finite"),
    (["run", "--input-limit-mm", "nan", "--iterations", "1"], "--input-limit-mm"),
    (["run", "--seed", "-1", "--iterations", "1"], "--seed"),
    (["analyze", "--q-cutoff-hz", "-5"], "--q-cutoff-hz"),
    (["analyze", "--plot", "q.foo"], "unknown image format"),
])
def test_run_analyze_bad_options_one_line(args, needle, capsys):
    assert main(["ilc", *args]) == 1
    err = capsys.readouterr().err
    assert err.startswith("nanopos: error:") and needle in err and err.count("\n") == 1


def test_plot_not_overwritten_without_force(tmp_path, capsys):
    png = tmp_path / "nyq.png"
    assert main(["ilc", "analyze", "--plot", str(png)]) == 0
    first = png.read_bytes()
    assert len(first) > 1000
    assert main(["ilc", "analyze", "--gain", "0.3", "--plot", str(png)]) == 1
    assert "exists" in capsys.readouterr().err and png.read_bytes() == first
    assert main(["ilc", "analyze", "--gain", "0.3", "--plot", str(png), "--force"]) == 0
    assert png.read_bytes() != first
