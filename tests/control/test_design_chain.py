"""The rig chain of issue 12: identify's FRF -> control shape -> the controller on the twin and in ILC."""

import json
import subprocess
import sys


def _cli(*args, cwd):
    return subprocess.run([sys.executable, "-m", "nanopos.cli.main", *args], capture_output=True, text=True,
                          cwd=cwd, timeout=600)


def test_frf_from_identify_to_a_shaped_controller_on_the_twin(tmp_path):
    r = _cli("identify", "--on-twin", "single-axis", "--frf-out", "frf.csv", "--json", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "frf.csv" in json.loads(r.stdout)["written"]
    r = _cli("control", "shape", "--frf", "frf.csv", "--crossover", "240", "--phase-margin", "43",
             "--out", "c.toml", "--json", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    r = _cli("control", "analyze", "--frf", "frf.csv", "--controller", "c.toml", "--json", cwd=tmp_path)
    loop = json.loads(r.stdout)["loop"]
    assert abs(loop["gain_crossover_hz"] - 240) < 2 and abs(loop["phase_margin_deg"] - 43) < 1
    r = _cli("simulate", "--controller", "c.toml", "single-axis", "hold", "--no-log", "--json",
             cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    hold = json.loads(r.stdout)["metrics"]
    assert 0 < hold["noise_rms_m"] < 50e-9
    r = _cli("ilc", "analyze", "--controller", "c.toml", "--json", cwd=tmp_path)
    base = _cli("ilc", "analyze", "--json", cwd=tmp_path)
    assert json.loads(r.stdout)["max_criterion"] != json.loads(base.stdout)["max_criterion"]
    r = _cli("identify", "--on-twin", "single-axis", "--frf-out", "frf.txt", cwd=tmp_path)
    assert r.returncode != 0 and "--frf-out must end in .csv" in r.stderr
