"""The example stage of examples/voice_coil_stage runs end to end (short settings) and its numbers hold."""

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "examples" / "voice_coil_stage"


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("vc") / "out"
    p = subprocess.run([sys.executable, str(EXAMPLE / "run_all.py"), "--quick", "--out", str(out)],
                       cwd=tmp_path_factory.getbasetemp(), capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-3000:]
    key = json.loads(p.stdout.strip().splitlines()[-1])
    summary = json.loads((out / "summary.json").read_text())
    return out, key, summary, p.stdout


def test_files_are_written_under_out_only(run):
    out, key, summary, _ = run
    for name in ("summary.json", "ilc_log.h5", "trial.csv", "ilc.toml", "u_next.csv", "identified_plant.toml",
                 "plant_bode.png", "twin_step_sine.png", "ilc_convergence.png"):
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    assert key["out"] == str(out.resolve())
    assert not list(EXAMPLE.glob("*.h5")) and not list(EXAMPLE.glob("*.csv"))


def test_design_numbers(run):
    _, key, s, _ = run
    d = s["design"]
    # 24 E I / L^3 for 40 x 0.5 x 10 mm Al beams, by the bearing formulas and by the builder
    EI_L3 = 68.9e9 * 10e-3 * 0.5e-3 ** 3 / 12 / 0.040 ** 3
    assert d["k_dp_formula_n_per_m"] == pytest.approx(24 * EI_L3, rel=1e-9)
    assert d["k_builder_n_per_m"] == pytest.approx(d["k_dp_formula_n_per_m"], rel=1e-3)
    assert 20 < d["natural_frequency_hz"] < 30
    assert d["yield_safety_at_stroke"] > 4 and d["power_at_stroke_w"] < 5.0   # within the coil's rating
    assert key["minimum_phase"] is True


def test_loop_margins_positive_and_as_designed(run):
    _, key, s, _ = run
    assert 100 <= key["crossover_hz"] <= 150
    assert key["phase_margin_deg"] >= 35
    assert key["gain_margin_db"] > 6
    csm = s["loop"]["control_stability_margins"]
    assert csm["phase_margin_deg"] == pytest.approx(key["phase_margin_deg"], abs=0.5)
    assert csm["gain_margin_db"] == pytest.approx(key["gain_margin_db"], abs=0.5)
    assert s["loop"]["stable"]


def test_identified_plant_matches_physics(run):
    _, key, s, _ = run
    assert abs(key["dc_gain_error_pct"]) < 2.0
    assert key["mode_fit_hz"] == pytest.approx(key["mode_physics_hz"], rel=0.02)
    idf = s["identification"]
    assert idf["median_mag_error_vs_physics_db"] < 1.0
    assert idf["delay_fit_s"] == pytest.approx(idf["delay_expected_s"], rel=0.25)


def test_ilc_converges_and_offline_update_improves(run):
    out, key, s, _ = run
    il = s["ilc"]
    assert il["stop_reason"] == "completed" and il["criterion_max"] < 1
    assert key["ilc_rms_first_m"] / key["ilc_rms_last_m"] > 100       # 35 um -> tens of nm
    assert key["ilc_rms_last_m"] < 100e-9
    rms = np.array(il["rms_history_m"])
    assert rms[-1] < rms[0] and rms[3] < 0.1 * rms[0]
    off = s["offline_update"]
    assert off["roundtrip_rel_diff"] < 1e-6
    assert off["rms_error_after_u_next_m"] < 2 * off["rms_error_recorded_m"]
    rows = [ln for ln in (out / "u_next.csv").read_text().splitlines() if ln and not ln.startswith("#")]
    assert rows[0].replace(" ", "") == "t_s,u_m"
    u = np.array([[float(v) for v in ln.split(",")] for ln in rows[1:]])
    assert u.shape == (il["samples_per_iteration"], 2) and np.all(np.isfinite(u))
    assert math.isfinite(key["offline_rms_after_u_next_m"])
