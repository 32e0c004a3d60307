"""``nanopos control shape`` / ``analyze`` (issue 12, item 5)."""

import json

import control
import numpy as np
import pytest

from nanopos.cli.main import main
from nanopos.control import analysis as an
from nanopos.control import frf_loop as fl
from nanopos.control import shaping as sh
from nanopos.identify.frf import FRF
from nanopos.plant import linear

FS = 10_000.0


@pytest.fixture(scope="module")
def frf_csv(tmp_path_factory):
    """Eq. (3.1) as a sampled rig measures it (ZOH at 10 kHz), 1-4000 Hz, with a coherence column."""
    P = linear.single_axis_plant()
    Pd = control.sample_system(an.conditioned_ss(P), 1 / FS, "zoh")
    f = np.geomspace(1, 4000, 3000)
    frf = FRF(f, an.freqresp(Pd, f), np.full(f.size, 0.99))
    return fl.write_frf_csv(tmp_path_factory.mktemp("frf") / "plant.csv", frf, FS, averages=4)


def _run(capsys, *argv):
    rc = main(list(argv))
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


def test_shape_on_frf_writes_a_controller_that_analyze_reads(capsys, tmp_path, frf_csv):
    out, png = tmp_path / "c.toml", tmp_path / "loop.png"
    rc, o, e = _run(capsys, "control", "shape", "--frf", str(frf_csv), "--crossover", "240", "--phase-margin", "43",
                    "--gain-margin", "9", "--out", str(out), "--plot", str(png), "--json")
    assert rc == 0, e
    res = json.loads(o)
    assert res["met"] is True and res["violations"] == []
    assert res["loop"]["phase_margin_deg"] == pytest.approx(43.0, abs=0.5)
    assert res["loop"]["gain_crossover_hz"] == pytest.approx(240.0, rel=0.01)
    assert res["loop"]["gain_margin_db"] >= 9.0
    assert png.stat().st_size > 10_000 and sorted(res["written"]) == sorted([str(out), str(png)])
    spec = sh.read_controller_file(out)
    assert (spec.kind, spec.domain, spec.unit) == ("tf", "s", "V/m")
    rc, o, e = _run(capsys, "control", "analyze", "--frf", str(frf_csv), "--controller", str(out), "--json")
    assert rc == 0, e
    loop = json.loads(o)["loop"]
    assert loop["phase_margin_deg"] == pytest.approx(res["loop"]["phase_margin_deg"], abs=1e-6)
    assert loop["closed_loop_stable"] is True and loop["confidence"]["level"] == 0.95
    # the model loop agrees: the FRF was exact
    m = an.loop_margins(an.sampled_loop(linear.single_axis_plant(), sh.controller_lti(spec, FS), FS))
    assert m.phase_margin_deg == pytest.approx(loop["phase_margin_deg"], abs=0.05)
    assert m.gain_margin_db == pytest.approx(loop["gain_margin_db"], abs=0.05)


def test_text_output_names_margins_and_bandwidths(capsys, tmp_path, frf_csv):
    rc, o, e = _run(capsys, "control", "shape", "--frf", str(frf_csv), "--crossover", "240", "--phase-margin", "43",
                    "--notch", "1500,30,0.4")
    assert rc == 0, e
    for key in ("phase margin", "gain margin", "|S| peak", "closed-loop bandwidth", "sensitivity bandwidth",
                "closed loop stable    yes", "notch(depth_db=-30, f_hz=1500, width=0.4)", "targets met"):
        assert key in o


def test_analyze_system_with_its_own_controller(capsys):
    rc, o, e = _run(capsys, "control", "analyze", "--system", "xy", "--json")
    assert rc == 0, e
    loop = json.loads(o)["loop"]
    m = an.loop_margins(an.sampled_loop(linear.xy_plant(), linear.xy_controller(), FS))
    assert loop["phase_margin_deg"] == pytest.approx(m.phase_margin_deg, abs=1e-6)
    assert loop["gain_margin_db"] == pytest.approx(m.gain_margin_db, abs=1e-6)
    assert loop["stability_from"] == "closed-loop poles" and loop["closed_loop_stable"] is True


def test_shape_system_z_domain_controller_analyzes_the_same(capsys, tmp_path):
    cs, cz = tmp_path / "s.toml", tmp_path / "z.toml"
    base = ["control", "shape", "--system", "single-axis", "--crossover", "240", "--phase-margin", "43",
            "--delay-samples", "1"]
    assert _run(capsys, *base, "--out", str(cs))[0] == 0
    assert _run(capsys, *base, "--out", str(cz), "--domain", "z")[0] == 0
    assert sh.read_controller_file(cz).domain == "z"
    pms = []
    for c in (cs, cz):
        rc, o, e = _run(capsys, "control", "analyze", "--system", "single-axis", "--controller", str(c),
                        "--delay-samples", "1", "--json")
        assert rc == 0, e
        pms.append(json.loads(o)["loop"]["phase_margin_deg"])
    assert pms[0] == pytest.approx(43.0, abs=0.5) and pms[1] == pytest.approx(pms[0], abs=1e-3)


@pytest.mark.parametrize("args, match", [
    (["shape", "--crossover", "240", "--phase-margin", "43"], "either --frf FILE.csv or --system"),
    (["shape", "--system", "xy", "--frf", "{frf}", "--crossover", "70", "--phase-margin", "37"], "either --frf"),
    (["shape", "--frf", "{frf}", "--crossover", "240", "--phase-margin", "100"], "--phase-margin must be"),
    (["shape", "--frf", "{frf}", "--crossover", "-5", "--phase-margin", "40"], "--crossover must be"),
    (["shape", "--frf", "{frf}", "--crossover", "240", "--phase-margin", "40", "--notch", "abc"], "--notch must be"),
    (["shape", "--frf", "{frf}", "--crossover", "240", "--phase-margin", "40", "--integrator", "x"],
     "--integrator must be a frequency"),
    (["shape", "--frf", "{frf}", "--crossover", "240", "--phase-margin", "40", "--delay-samples", "500"],
     "Invalid value for '--delay-samples': Input should be less than or equal to 100"),
    (["analyze", "--system", "xy", "--delay-samples", "-1"],
     "Invalid value for '--delay-samples': Input should be greater than or equal to 0"),
    (["shape", "--frf", "{frf}", "--crossover", "240", "--phase-margin", "40", "--out", "c.json"],
     "--out must end in .toml"),
    (["shape", "--frf", "{frf}", "--crossover", "240", "--phase-margin", "40", "--plot", "l.gif"],
     "unsupported extension"),
    (["shape", "--frf", "{frf}", "--crossover", "4600", "--phase-margin", "40"], "--crossover must be below 0.45 x"),
    (["shape", "--frf", "{frf}", "--crossover", "0.5", "--phase-margin", "40"], "--crossover must lie inside the FRF"),
    (["shape", "--frf", "{frf}", "--crossover", "240", "--phase-margin", "40", "--lowpass", "1e308"],
     "--lowpass must be a frequency in"),
    (["shape", "--frf", "{frf}", "--crossover", "240", "--phase-margin", "40", "--notch", "240,1e308"],
     "--notch depth must be"),
    (["analyze", "--frf", "{frf}", "--fs", "1000", "--controller", "c.toml"], "sample rate (fs) 1000 Hz"),
    (["analyze", "--frf", "{frf}"], "--controller FILE is required with --frf"),
    (["analyze", "--frf", "{frf}", "--controller", "missing.toml"], "no such file"),
    (["analyze", "--system", "xy", "--axis", "z"], "has no axis 'z'"),
    (["analyze", "--system", "xy", "--waterbed", "1,2"], "--waterbed must be"),
    (["analyze", "--frf", "{frf}", "--set", "a=1", "--controller", "c.toml"], "--set and --axis apply to --system"),
])
def test_bad_input_gives_one_line_error(capsys, frf_csv, args, match):
    rc, o, e = _run(capsys, "control", *[a.replace("{frf}", str(frf_csv)) for a in args])
    assert rc != 0
    assert match in e and e.count("\n") == 1 and e.startswith("nanopos: error:")


def test_existing_outputs_need_force(capsys, tmp_path, frf_csv):
    out = tmp_path / "c.toml"
    out.write_text("x")
    base = ["control", "shape", "--frf", str(frf_csv), "--crossover", "240", "--phase-margin", "43", "--out", str(out)]
    rc, o, e = _run(capsys, *base)
    assert rc == 1 and "exists; pass --force" in e and out.read_text() == "x"
    assert _run(capsys, *base, "--force")[0] == 0
    assert sh.read_controller_file(out).kind == "tf"


def test_control_group_is_listed(capsys):
    rc, o, e = _run(capsys, "--help")
    assert rc == 0 and "control" in o and "Controller design and loop analysis on measured FRFs." in o


def test_analyze_figure_of_a_model_loop_draws_p_and_c_and_delay_wording():
    """The docs said the Bode shows L with P and C; for a model loop only L was drawn."""
    from nanopos.cli.control import _figure, _samples
    from nanopos.plant import compose

    P, C = compose.identified_plant("single-axis"), compose.controller("single-axis")
    fig = _figure(None, {}, "t", (P, C, 10_000.0, 1))
    labels = {ln.get_label() for ax in fig.axes for ln in ax.get_lines()}
    assert {"L = P C", "P [dB m/V]", "C [dB V/m]"} <= labels
    assert (_samples(0), _samples(1), _samples(2)) == ("0 samples", "1 sample", "2 samples")
