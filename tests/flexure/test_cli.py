"""`nanopos flexure ...` commands: JSON contents, exit codes, one-line errors."""

import json

import pytest

from nanopos.cli.main import main


def run(capsys, *args):
    rc = main(["flexure", *args])
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_zeros_json_has_nmp_fields(capsys):
    rc, out, _ = run(capsys, "zeros", "mech2", "--mass-dev", "2=10", "--y-op", "5e-3", "--json")
    assert rc == 0
    d = json.loads(out)
    assert d["nmp_pairs"] == 1
    assert 0 < d["nmp_margin"] < 0.1
    assert d["damping_to_min_phase"]["beta_s"] > 0
    assert d["band_hz"] == [100.0, 200.0]
    assert all({"re", "im", "hz"} <= set(z) for z in d["zeros"])


def test_zeros_band_option(capsys):
    rc, out, _ = run(capsys, "zeros", "mech2", "--mass-dev", "2=10", "--band", "150,200", "--json")
    assert rc == 0 and json.loads(out)["nmp_pairs"] == 0      # the pair sits at ~143 Hz


def test_modes_json_and_plot(capsys, tmp_path):
    f = tmp_path / "m.png"
    rc, out, _ = run(capsys, "modes", "xy", "--json", "--plot", str(f))
    assert rc == 0 and f.stat().st_size > 1000
    d = json.loads(out)
    assert d["dof"] == 10 and len(d["modes_hz"]) == 10
    assert d["modes_hz"][0] == pytest.approx(17.97, abs=0.05)


def test_bode_json(capsys, tmp_path):
    rc, out, _ = run(capsys, "bode", "mech1", "--y-op", "0", "--y-op", "5e-3", "--points", "50", "--json",
                     "--plot", str(tmp_path / "b.svg"))
    d = json.loads(out)
    assert rc == 0 and len(d["curves"]) == 2 and len(d["frequency_hz"]) == 50


def test_nmp_check_exit_codes(capsys):
    rc, out, _ = run(capsys, "nmp-check", "xy", "--mass-dev", "2=30", "--points", "11", "--json")
    assert rc == 0 and json.loads(out)["minimum_phase_everywhere"] is True
    rc, out, _ = run(capsys, "nmp-check", "mech2", "--mass-dev", "2=10", "--points", "11")
    assert rc == 3 and "NMP zeros" in out


def test_errors_are_one_line(capsys, tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('name="x"\n[[stage]]\nname="s"\nmass=1\n[[pfm]]\nname="p"\nbase="s"\nend="ground"\nbeam_axis_deg=0\nlength=-1\nthickness=1e-3\nheight=1e-2\nyoungs_modulus=7e10\n')
    rc, _, err = run(capsys, "modes", str(bad))
    assert rc == 1 and err.startswith("nanopos: error: pfm 'p': 'length' must be > 0") and err.count("\n") == 1
    rc, _, err = run(capsys, "zeros", "mech2", "--band", "200,100")
    assert rc == 1 and "--band" in err
    rc, _, err = run(capsys, "zeros", "mech2", "--mass-dev", "2")
    assert rc == 1 and "STAGE=PERCENT" in err


def test_montecarlo_cli_refuses_overwrite(capsys, tmp_path):
    f = tmp_path / "r.h5"
    f.write_text("user data")
    rc, _, err = run(capsys, "montecarlo", "mech2", "--out", str(f), "--samples", "2", "--grid", "2", "--workers", "1")
    assert rc == 1 and "exists" in err and f.read_text() == "user data"


def test_montecarlo_cli_writes_reopenable_file(capsys, tmp_path):
    from nanopos.flexure import montecarlo as mc

    f = tmp_path / "r.h5"
    rc, out, _ = run(capsys, "montecarlo", "mech2", "--out", str(f), "--samples", "5", "--grid", "3",
                     "--workers", "0", "--json")
    assert rc == 0
    d = json.loads(out)
    assert d["models"] == 15 and len(d["map"]) == 3
    assert mc.load(f).probability_map().tolist() == d["map"]
