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
    import numpy as np

    from nanopos.flexure import analysis as A

    f = tmp_path / "b.svg"
    rc, out, _ = run(capsys, "bode", "mech1", "--y-op", "0", "--y-op", "5e-3", "--fmin", "0.01", "--points", "50",
                     "--json", "--plot", str(f))
    d = json.loads(out)
    assert rc == 0 and len(d["curves"]) == 2 and len(d["frequency_hz"]) == 50 and f.stat().st_size > 1000
    assert [c["y_op_m"] for c in d["curves"]] == [0.0, 5e-3]
    for cv in d["curves"]:
        # far below the first mode |G| is the static compliance c K^-1 b, in phase with the force
        fm = A.model("mech1", y_op=cv["y_op_m"])
        b, c = fm.siso()
        static = float(c[0] @ np.linalg.solve(fm.lin.K[0], b[0]))
        assert cv["magnitude_m_per_n"][0] == pytest.approx(abs(static), rel=1e-3)
        assert abs(cv["phase_deg"][0]) < 1.0
    # an existing plot is not replaced without --force
    rc, _, err = run(capsys, "bode", "mech1", "--points", "50", "--plot", str(f))
    assert rc == 1 and "--force" in err and err.count("\n") == 1
    rc, _, _ = run(capsys, "bode", "mech1", "--points", "50", "--plot", str(f), "--force")
    assert rc == 0


def test_modes_plot_not_overwritten_without_force(capsys, tmp_path):
    f = tmp_path / "m.png"
    f.write_bytes(b"user figure")
    rc, _, err = run(capsys, "modes", "mech1", "--plot", str(f))
    assert rc == 1 and "--force" in err and f.read_bytes() == b"user figure"
    rc, _, err = run(capsys, "modes", "mech1", "--plot", str(f), "--force")
    assert rc == 0 and f.read_bytes()[:4] == b"\x89PNG"


_OK_TOML = ('name="x"\n[beam]\nlength=0.05\nthickness=0.6e-3\nheight=0.02\nyoungs_modulus=7e10\n'
            '[[stage]]\nname="s"\nmass=0.2\n[[stage]]\nname="m"\nmass=0.02\n'
            '[[dpfm]]\nname="D"\nends=["s","ground"]\nsecondary="m"\nbeam_axis_deg=0\n'
            '[[input]]\nname="F"\nstage="s"\naxis_deg=90\n[[output]]\nname="Y"\nstage="s"\naxis_deg=90\n')


@pytest.mark.parametrize("args, text, msg", [
    (("modes", "mech1", "--y-op", "1"), None, "beyond the beam constraint model's 0.1 L"),
    (("nmp-check", "mech2", "--y-max", "0.02"), None, "beyond the beam constraint model's 0.1 L"),
    (("modes", "mech1", "--thickness", "0.5"), None, "must be well below length/10"),
    (("modes", "{f}"), b"\xff\xfe\x00", "not UTF-8"),
    (("modes", "{f}"), 'name="x"\nbeam=3\n', "[beam] must be a table"),
    (("modes", "{f}"), _OK_TOML + '[bcm]\na="x"\n', "'a' must be a number"),
    (("modes", "{f}"), _OK_TOML + '[operating_point]\ninput="F"\noutput="Y"\nvalue="a"\n', "'value' must be a number"),
    (("modes", "{f}"), _OK_TOML + '[operating_point]\ninput="Q"\noutput="Y"\n', "operating_point input 'Q'"),
    (("montecarlo", "{f}", "--out", "{d}/r.h5", "--samples", "2", "--grid", "2", "--workers", "0"), _OK_TOML,
     "needs an [operating_point]"),
    (("montecarlo", "mech1", "--out", "{d}/r.h5", "--samples", "100000000", "--workers", "0"), None, "exceeds"),
    (("montecarlo", "mech1", "--out", "{d}", "--force", "--samples", "2", "--workers", "0"), None, "is a folder"),
    (("montecarlo", "xy", "--out", "{d}/r.h5", "--range", "0.01", "--samples", "2", "--grid", "3", "--workers", "0"),
     None, "beyond the beam constraint model's 0.1 L"),
])
def test_bad_input_one_line(capsys, tmp_path, args, text, msg):
    f = tmp_path / "m.toml"
    if isinstance(text, bytes):
        f.write_bytes(text)
    elif text is not None:
        f.write_text(text)
    rc, _, err = run(capsys, *(a.format(f=f, d=tmp_path) for a in args))
    assert rc == 1 and err.startswith("nanopos: error:") and msg in err and err.count("\n") == 1, err


@pytest.mark.parametrize("args, msg", [
    (("bode", "xy", "--points", "100000000"), "Invalid value for '--points': Input should be less than or equal to 20000"),
    (("bode", "xy", "--points", "1"), "Invalid value for '--points': Input should be greater than or equal to 2"),
    (("nmp-check", "xy", "--points", "100000000"),
     "Invalid value for '--points': Input should be less than or equal to 10000"),
    (("nmp-check", "xy", "--points", "1"), "Invalid value for '--points': Input should be greater than or equal to 2"),
    (("montecarlo", "mech1", "--out", "{d}/r.h5", "--samples", "0"),
     "Invalid value for '--samples': Input should be greater than or equal to 1"),
    (("montecarlo", "mech1", "--out", "{d}/r.h5", "--grid", "1001"),
     "Invalid value for '--grid': Input should be less than or equal to 1000"),
    (("montecarlo", "mech1", "--out", "{d}/r.h5", "--workers", "-1"),
     "Invalid value for '--workers': Input should be greater than or equal to 0"),
    (("montecarlo", "mech1", "--out", "{d}/r.h5", "--chunk", "5000001"),
     "Invalid value for '--chunk': Input should be less than or equal to 5000000"),
    (("montecarlo", "mech1", "--out", "{d}/r.h5", "--seed", str(2**63)),
     "Invalid value for '--seed': Input should be less than or equal to 9223372036854775807"),
])
def test_integer_bounds_are_option_ranges(capsys, tmp_path, args, msg):
    """Integer bounds are typer's min/max: a usage error (exit 2) naming the option, before any model."""
    rc, _, err = run(capsys, *(a.format(d=tmp_path) for a in args))
    assert rc == 2 and err.startswith("nanopos: error:") and msg in err and err.count("\n") == 1, err
    assert not (tmp_path / "r.h5").exists()


def test_montecarlo_option_bounds_match_the_library():
    from nanopos.cli import flexure as cf
    from nanopos.flexure import montecarlo as mc

    assert (cf.MC_MAX_GRID, cf.MC_MAX_SEED, cf.MC_MAX_WORKERS, cf.MC_MAX_MODELS) == (
        mc.MAX_GRID, mc.MAX_SEED, mc.MAX_WORKERS, mc.MAX_MODELS)


def test_user_toml_runs(capsys, tmp_path):
    f = tmp_path / "m.toml"
    f.write_text(_OK_TOML)
    rc, out, _ = run(capsys, "modes", str(f), "--json")
    d = json.loads(out)
    assert rc == 0 and d["dof"] == 2 and d["modes_hz"][0] < d["modes_hz"][1]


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


# ---------------------------------------------------------------- frictions of issue 15
def test_montecarlo_map_has_axis_labels(capsys, tmp_path):
    from nanopos.cli.flexure import probability_map_lines

    rc, out, _ = run(capsys, "montecarlo", "mech2", "--out", str(tmp_path / "r.h5"), "--samples", "2",
                     "--grid", "3", "--workers", "0")
    assert rc == 0
    assert "rows: operating point y_op [mm]" in out and "y_op [mm]" in out
    two = probability_map_lines({"grid_x_m": [-1e-3, 1e-3], "grid_y_m": [0.0, 2e-3], "map": [[0.1, 0.2], [0.3, 0.4]]})
    assert "rows: Y [mm], columns: X [mm]" in two[0]
    assert two[1].split()[-2:] == ["-1", "1"] and two[3].split() == ["2", "0.30", "0.40"]


def test_mode_shape_plot_shows_every_stage_arrow(tmp_path):
    """The tip of an arrow outside the autoscaled limits made matplotlib drop it (a user mechanism)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    from nanopos.cli import flexure as cf
    from nanopos.flexure import plots

    toml = tmp_path / "my.toml"
    toml.write_text('name = "my_stage"\nmodel = "simplified"\n[beam]\nlength = 0.05\nthickness = 0.6e-3\n'
                    'height = 0.02\nyoungs_modulus = 7.0e10\n[[stage]]\nname = "s"\nmass = 0.2\n'
                    '[[stage]]\nname = "m"\nmass = 0.02\n[[dpfm]]\nname = "D"\nends = ["s", "ground"]\n'
                    'secondary = "m"\nbeam_axis_deg = 0\n[[input]]\nname = "F"\nstage = "s"\naxis_deg = 90\n'
                    '[[output]]\nname = "Y"\nstage = "s"\naxis_deg = 90\n[operating_point]\ninput = "F"\n'
                    'output = "Y"\nvalue = 2e-3\n')
    for mech in (str(toml), "mech1"):
        fm = cf._model(mech, None, None, None, None, True, None)
        fig = plots.mode_shapes_figure(fm)
        FigureCanvasAgg(fig).draw()
        for ax in fig.axes:
            arrows = [c for c in ax.get_children() if type(c).__name__ == "Annotation"]
            assert len(arrows) == len(fm.mech.stage_names)
            (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
            for a in arrows:
                assert x0 <= a.xy[0] <= x1 and y0 <= a.xy[1] <= y1, (mech, ax.get_title(), a.xy)


def test_a_system_file_is_analysed_through_its_mechanism(capsys, tmp_path):
    """A system file was read as a mechanism and refused with a list of mechanism sections."""
    from nanopos.system import bundled_text

    xy = tmp_path / "xy.toml"
    xy.write_text(bundled_text("xy"))
    rc, out, _ = run(capsys, "modes", str(xy), "--json")
    rc0, out0, _ = run(capsys, "modes", "xy", "--json")
    assert rc == rc0 == 0 and json.loads(out)["modes_hz"] == json.loads(out0)["modes_hz"]
    single = tmp_path / "single.toml"
    single.write_text(bundled_text("single-axis"))
    rc, _, err = run(capsys, "modes", str(single))
    assert rc == 1 and err.count("\n") == 1
    assert "is a system file whose flexure is lumped" in err and "control analyze --system" in err
