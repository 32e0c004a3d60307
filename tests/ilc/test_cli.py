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


def test_analyze_says_which_loop_it_reads(capsys):
    assert main(["ilc", "analyze"]) == 0
    first = capsys.readouterr().out.splitlines()[0]
    assert "as printed" in first and "--loop-gain-factor 0.631" in first
    assert main(["ilc", "analyze", "--loop-gain-factor", "0.631"]) == 0
    first = capsys.readouterr().out.splitlines()[0]
    assert "scaled by --loop-gain-factor 0.631" in first and "as printed" not in first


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
    (["analyze", "--q-cutoff-hz", "-5"], "--q-cutoff-hz"),
    (["analyze", "--plot", "q.foo"], "unknown image format"),
])
def test_run_analyze_bad_options_one_line(args, needle, capsys):
    assert main(["ilc", *args]) == 1
    err = capsys.readouterr().err
    assert err.startswith("nanopos: error:") and needle in err and err.count("\n") == 1


@pytest.mark.parametrize("args, needle", [
    (["run", "--seed", "-1", "--iterations", "1"],
     "Invalid value for '--seed': Input should be greater than or equal to 0"),
    (["run", "--diverge-after", "-1", "--iterations", "1"],
     "Invalid value for '--diverge-after': Input should be greater than or equal to 0"),
    (["run", "--settle-periods", "-1", "--iterations", "1"],
     "Invalid value for '--settle-periods': Input should be greater than or equal to 0"),
    (["analyze", "--settle-periods", "-1"],
     "Invalid value for '--settle-periods': Input should be greater than or equal to 0"),
])
def test_integer_bounds_are_option_ranges(args, needle, capsys):
    """Integer bounds are typer's min/max: a usage error (exit 2) naming the option, in one line."""
    assert main(["ilc", *args]) == 2
    err = capsys.readouterr().err
    assert err.startswith("nanopos: error:") and needle in err and err.count("\n") == 1, err


def _analyze(capsys, *args):
    assert main(["ilc", "analyze", *args]) == 0
    return capsys.readouterr().out


# criterion met, trial mode not covered (xy: the loop settles in ~1.1 s, the 2 Hz trial lasts 0.5 s)
XY_MET = ("--system", "xy", "--learning", "zpetc", "--q-cutoff-hz", "200")


def test_analyze_never_says_guaranteed_for_a_trial_mode_the_criterion_does_not_cover(capsys):
    """The verdict said "monotonic convergence guaranteed" next to "NOT covered by the criterion"."""
    out = _analyze(capsys, *XY_MET)
    lines = out.splitlines()
    assert "< 1: criterion met" in lines[1] and lines[0].startswith("loop: ")
    assert "(NOT covered by the criterion)" in out
    verdict = [ln for ln in lines if ln.startswith("verdict: ")]
    assert len(verdict) == 1 and verdict[0].startswith("verdict: Not guaranteed: monotonic convergence")
    assert "in trial mode settle with 0 settle periods" in verdict[0]
    assert "--settle-periods 3 or more" in verdict[0] and "--trial-mode reset or periodic" in verdict[0]
    # "guaranteed" appears only negated when the mode is not covered
    assert all("not guaranteed" in ln.lower() or "guarantees it only" in ln
               for ln in lines if "guarantee" in ln.lower())
    js = json.loads(_analyze(capsys, *XY_MET, "--json"))
    assert js["monotonic"] and not js["trial_mode_covered"] and not js["monotonic_convergence_guaranteed"]


@pytest.mark.parametrize("extra", [("--trial-mode", "reset"), ("--trial-mode", "periodic"), ("--settle-periods", "3")])
def test_analyze_guaranteed_in_a_covered_trial_mode(capsys, extra):
    out = _analyze(capsys, *XY_MET, *extra)
    assert "(covered by the criterion)" in out and "NOT covered" not in out
    (verdict,) = [ln for ln in out.splitlines() if ln.startswith("verdict: ")]
    assert verdict.startswith("verdict: Guaranteed: monotonic convergence of the trial error")
    assert "in the 2-norm" in verdict and "Not guaranteed" not in out
    assert json.loads(_analyze(capsys, *XY_MET, *extra, "--json"))["monotonic_convergence_guaranteed"]


def test_analyze_criterion_not_met_is_not_guaranteed_in_any_mode(capsys):
    for extra in ((), ("--trial-mode", "reset")):
        out = _analyze(capsys, *extra)           # the printed single-axis loop: max 1.44
        assert ">= 1: criterion not met" in out
        (verdict,) = [ln for ln in out.splitlines() if ln.startswith("verdict: ")]
        assert verdict.startswith("verdict: Not guaranteed:") and "Guaranteed:" not in out


def test_analyze_plot_draws_the_criterion_figure(tmp_path, capsys, monkeypatch):
    import nanopos.plot as nplot

    real, figs = nplot.ilc_criterion, []
    monkeypatch.setattr(nplot, "ilc_criterion", lambda *a, **k: figs.append(real(*a, **k)) or figs[-1])
    png = tmp_path / "crit.png"
    out = json.loads(_analyze(capsys, *XY_MET, "--plot", str(png), "--json"))
    assert out["plot"] == str(png) and png.stat().st_size > 10_000
    (fig,) = figs
    crit = [ln for ln in fig.axes[0].get_lines() if ln.get_gid() == "criterion"]
    (peak,) = [ln for ln in fig.axes[0].get_lines() if ln.get_gid() == "max"]
    assert len(crit) == 1 and peak.get_ydata()[0] == pytest.approx(out["max_criterion"])


def test_plot_not_overwritten_without_force(tmp_path, capsys):
    png = tmp_path / "nyq.png"
    assert main(["ilc", "analyze", "--plot", str(png)]) == 0
    first = png.read_bytes()
    assert len(first) > 1000
    assert main(["ilc", "analyze", "--gain", "0.3", "--plot", str(png)]) == 1
    assert "exists" in capsys.readouterr().err and png.read_bytes() == first
    assert main(["ilc", "analyze", "--gain", "0.3", "--plot", str(png), "--force"]) == 0
    assert png.read_bytes() != first


def _help(capsys, monkeypatch, verb):
    monkeypatch.setenv("COLUMNS", "250")          # one line per option: no wrapping inside the checked text
    monkeypatch.setenv("TERMINAL_WIDTH", "250")
    assert main(["ilc", verb, "--help"]) == 0
    return capsys.readouterr().out


def test_help_shows_one_default_and_keeps_bracketed_text(capsys, monkeypatch):
    run = _help(capsys, monkeypatch, "run")
    (q,) = [ln for ln in run.splitlines() if "--q-cutoff-hz" in ln and "Q cutoff" in ln]
    assert "(default: 400 single_axis, 200 xy)" in q and "[default:" not in q
    assert "the [constraints] table" in run and "[mm] (xy sine" in run and "γ [samples]" in run
    assert "[x>=0]" in [ln for ln in run.splitlines() if "--seed" in ln][0]
    analyze = _help(capsys, monkeypatch, "analyze")
    (q,) = [ln for ln in analyze.splitlines() if "--q-cutoff-hz" in ln and "Q cutoff" in ln]
    assert q.count("default") == 1 and "[default: 400.0]" in q and "[Hz]" in q
    assert "γ [samples at the loop rate]" in analyze
    assert "the config's [constraints] limits" in _help(capsys, monkeypatch, "update")
    assert "the [constraints] table" in _help(capsys, monkeypatch, "config")
