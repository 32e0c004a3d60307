"""The worked examples of examples/ (jupytext percent scripts) run with short settings and say what they should.

All five run once per session (tests/examples/worked.py, in parallel); the site test reuses the outputs.
"""

import re
import tempfile
from pathlib import Path

import pytest

from tests.examples import worked

ROOT = worked.ROOT
FIGURES = {
    "thesis_single_axis": {"loop_bode.png", "sensitivity.png", "twin_step_sine.png", "ilc_convergence.png"},
    "xy_nmp_zeros": {"xy_modes.png", "xy_zero_loci.png", "xy_bode.png"},
    "voice_coil_stage": {"plant_bode.png", "twin_step_sine.png", "ilc_convergence.png"},
    "identify_from_log": {"identified_bode.png"},
    "ilc_offline": {"ilc_offline.png"},
}


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    base = worked.outputs(tmp_path_factory)
    return {name: (base / name, (base / name / "stdout.txt").read_text()) for name in worked.EXAMPLES}


def _ok(runs, name):
    out, stdout = runs[name]
    rc = (out / "rc.txt").read_text().split()[0]
    assert rc == "0", f"{name} failed:\n{stdout[-2000:]}\n{(out / 'stderr.txt').read_text()[-3000:]}"
    return out, stdout


def _num(pattern, text):
    m = re.search(pattern, text)
    assert m, f"{pattern!r} not in the output:\n{text[-2000:]}"
    return [float(g) for g in m.groups()]


@pytest.mark.parametrize("name", sorted(worked.EXAMPLES))
def test_example_runs_and_writes_its_figures_under_out(runs, name):
    out, _ = _ok(runs, name)
    pngs = {p.name for p in out.glob("*.png")}
    assert FIGURES[name] <= pngs, f"{name}: missing {FIGURES[name] - pngs}"
    for p in out.glob("*.png"):
        assert p.stat().st_size > 5000, p


@pytest.mark.parametrize("name", sorted(set(worked.EXAMPLES) - {"voice_coil_stage"}))
def test_scripts_are_jupytext_percent_notebooks(name):
    text = (ROOT / worked.EXAMPLES[name]).read_text(encoding="utf-8")
    assert "formats: py:percent" in text
    cells = re.findall(r"^# %%( \[markdown\])?$", text, flags=re.M)
    assert len(cells) >= 6 and any(cells) and not all(cells), "needs markdown and code cells"
    assert "parse_known_args" in text, "must also run as a notebook (kernel arguments)"


def test_thesis_single_axis_numbers(runs):
    _, s = _ok(runs, "thesis_single_axis")
    pm, = _num(r"continuous loop: crossover \d+ Hz, PM ([\d.]+) deg", s)
    assert 15 < pm < 30                                   # the printed models (docs/thesis-notes.md)
    printed, = _num(r"printed loop: max\|Q\(1-LT\)\| = ([\d.]+)", s)
    reconciled, = _num(r"reconciled loop \(k = [\d.]+\): max\|Q\(1-LT\)\| = ([\d.]+)", s)
    assert printed > 1 > reconciled
    first, last = _num(r"RMS error ([\d.]+) um -> ([\d.]+) nm", s)
    assert last * 1e-9 < 0.05 * first * 1e-6


def test_xy_nmp_zeros_numbers(runs):
    _, s = _ok(runs, "xy_nmp_zeros")
    assert "y = 0.00 mm: NMP pairs 0" in s                # symmetric at the centre
    y_nmp, = _num(r"first NMP pair of X1/Fx at y = ([\d.]+) mm", s)
    assert 0 < y_nmp < 1.0


def test_identify_from_log_numbers(runs):
    out, s = _ok(runs, "identify_from_log")
    dc_err, = _num(r"\(([+-][\d.]+) %\)", s)
    assert abs(dc_err) < 1.0
    med, mx = _num(r"median ([\d.]+) dB, max ([\d.]+) dB", s)
    assert med < 0.5 and mx < 1.5
    assert (out / "log.csv").read_text().startswith("# fs = 10000")
    from nanopos.identify.io import read_model_toml

    assert read_model_toml(out / "plant.toml") is not None


def test_ilc_offline_numbers(runs):
    out, s = _ok(runs, "ilc_offline")
    first, last = _num(r"offline ILC: ([\d.]+) um -> ([\d.]+) nm", s)
    assert last * 1e-9 < 0.05 * first * 1e-6
    assert "chosen: zpetc" in s
    for f in ("ilc.toml", "trial.csv", "u_next.csv"):
        assert (out / f).is_file()


def _repo_outputs() -> set:
    dirs = [ROOT / d for d in ("examples", "docs", "src", "tests")]
    return {p for d in dirs for pat in ("*.png", "*.csv", "*.toml", "*.h5") for p in d.rglob(pat)} | \
        set(ROOT.glob("*.png")) | set(ROOT.glob("*.csv"))


def test_default_output_folder_is_a_temporary_one_not_the_repository(tmp_path):
    before = _repo_outputs()
    p = worked.run_one(worked.EXAMPLES["xy_nmp_zeros"], None, ROOT)
    assert p.returncode == 0, p.stderr[-2000:]
    where = Path(re.search(r"figures in (\S+):", p.stdout).group(1))
    assert str(where).startswith(tempfile.gettempdir()) and (where / "xy_bode.png").is_file()
    assert _repo_outputs() == before
    env_out = tmp_path / "env-out"
    p = worked.run_one(worked.EXAMPLES["xy_nmp_zeros"], None, tmp_path, {"NANOPOS_EXAMPLES_OUT": str(env_out)})
    assert p.returncode == 0 and (env_out / "xy_modes.png").is_file()
