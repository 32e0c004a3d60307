"""Constrained ILC from the command line (issue 13 item 5) and the self-describing ILC log (issue 15 item 5).

The ILC config's ``[constraints]`` table (defaults from the system, one-line refusals), one
constrained ``nanopos ilc update`` step from a recorded iteration whose result stays within every
limit on the model's path responses, ``nanopos ilc run --law constrained``, and the HDF5 log's
limits, per-iteration active flags and unit/axes attributes read with h5py alone.
"""

import json
import warnings

import h5py
import numpy as np
import pytest

from nanopos.cli.main import main
from nanopos.control.ilc import constrained as K
from nanopos.control.ilc import io as IO
from nanopos.control.ilc import waveforms as W
from nanopos.errors import NanoposError

FS = 10_000.0
N = 500                      # a 20 Hz trial: one constrained step takes well under a second
TOL = 1e-3                   # the constrained step's stated feasibility tolerance (relative)


def _paths():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return K.system_paths("single-axis", 1.0)


@pytest.fixture(scope="module")
def trial():
    """A recorded iteration of the single-axis loop (model, periodic): reference, error, u = 0, and the
    command peak of the unconstrained update (to set a command limit that binds)."""
    paths = _paths()
    ref = W.band_limited_triangle(20.0, 1e-3, None, 2e-3, FS).x
    assert ref.size == N
    e = ref - paths.apply("output", ref, True)
    free = K.constrained_step(np.zeros(N), e, paths, K.IlcConstraints(), reference=ref).u_next
    v_free = paths.offsets(ref, True)["command_v"] + paths.apply("command", free, True)
    return paths, ref, e, float(np.max(np.abs(v_free)))


def _config(tmp_path, body: str, law: str = "constrained", n: int = N) -> object:
    p = tmp_path / "ilc.toml"
    p.write_text(f'fs_hz = 10000.0\nn_samples = {n}\nlaw = "{law}"\n[learning]\nloop = "single-axis"\n{body}')
    return p


def _one_line(capsys, code, needle):
    err = capsys.readouterr().err
    assert code == 1 and err.startswith("nanopos: error:") and err.count("\n") == 1, err
    assert needle in err, err
    return err


# ============================================================================ config
def test_constraints_table_overrides_the_system_limits(tmp_path):
    cfg = IO.load_config(_config(tmp_path, "[constraints]\ncommand_max_v = 3.0\nstroke_m = false\nmargin = 0.8\n"
                                           "rate_weight = 1.0\nslew_max_m_per_s = 0.5\n"))
    lim = cfg.build_constraints()
    sysl = K.constraints_from_system("single-axis")
    assert lim.command_max_v == 3.0 and lim.stroke_m is None and lim.margin == 0.8 and lim.slew_max_m_per_s == 0.5
    assert lim.power_max_w == sysl.power_max_w == 20.0                      # absent: the system's
    assert lim.coil_resistance_ohm == sysl.coil_resistance_ohm
    assert cfg.weights() == {"error_weight": 1.0, "input_weight": 0.0, "rate_weight": 1.0}
    # no [constraints] at all: the system's limits x the default margin
    lim0 = IO.load_config(_config(tmp_path, "")).build_constraints()
    assert lim0.command_max_v == sysl.command_max_v == 5.0 and lim0.margin == IO.DEFAULT_MARGIN
    assert IO.load_config(_config(tmp_path, "")).weights() == IO.DEFAULT_WEIGHTS


@pytest.mark.parametrize("body, law, needle", [
    ("[constraints]\nvoltage_max_v = 3.0\n", "constrained", "allowed: input_max_m, command_max_v"),
    ("[constraints]\ncommand_max_v = -3.0\n", "constrained", "command_max_v must be a positive finite number [V]"),
    ("[constraints]\npower_max_w = nan\n", "constrained", "power_max_w must be a positive finite number [W]"),
    ("[constraints]\nstroke_m = inf\n", "constrained", "stroke_m must be a positive finite number [m]"),
    ("[constraints]\nstroke_m = true\n", "constrained", "(or false for no limit)"),
    ('[constraints]\nslew_max_m_per_s = "fast"\n', "constrained", "slew_max_m_per_s must be a positive"),
    ("[constraints]\nmargin = 1.5\n", "constrained", "margin must be a number in (0, 1]"),
    ("[constraints]\nerror_weight = 0\n", "constrained", "error_weight must be a finite number > 0"),
    ("[constraints]\ninput_weight = 0\nrate_weight = 0\n", "constrained", "cannot both be 0"),
    ("[constraints]\ncommand_max_v = 3.0\n", "classical", 'applies to law = "constrained"'),
    ("rate_weight = 1.0\n", "constrained", "weights go in [constraints]"),
    ("[constraints]\npower_max_w = 10.0\ncoil_resistance_ohm = -1\n", "constrained", "coil_resistance_ohm"),
])
def test_bad_constraints_are_refused_in_one_line(tmp_path, capsys, body, law, needle):
    p = _config(tmp_path, body, law)
    with pytest.raises(NanoposError, match="ilc.toml"):
        IO.load_config(p)
    rec = tmp_path / "trial.csv"
    np.savetxt(rec, np.column_stack([np.arange(N) / FS, np.zeros(N), np.zeros(N)]), delimiter=",",
               header="t,e,u", comments="")
    code = main(["ilc", "update", "--log", str(rec), "--config", str(p), "--out", str(tmp_path / "u.csv")])
    _one_line(capsys, code, needle)
    assert not (tmp_path / "u.csv").exists()


def test_constrained_config_needs_a_system_at_its_rate(tmp_path):
    model = tmp_path / "loop.toml"
    model.write_text('[tf.fit]\ngain = 1.0\nnum = []\nden = [[-100.0]]\n')
    p = tmp_path / "ilc.toml"
    p.write_text(f'fs_hz = 10000.0\nn_samples = {N}\nlaw = "constrained"\n[learning]\nloop = "loop.toml"\n')
    with pytest.raises(NanoposError, match="not the closed-loop model file"):
        IO.load_config(p)
    p.write_text(f'fs_hz = 5000.0\nn_samples = {N}\nlaw = "constrained"\n')
    with pytest.raises(NanoposError, match="runs its loop at 10000 Hz"):
        IO.load_config(p).build_law()


def test_config_template_for_the_constrained_law(tmp_path, capsys):
    out = tmp_path / "c.toml"
    assert main(["ilc", "config", "--template", "--law", "constrained", "--frequency-hz", "20", "--out", str(out)]) == 0
    cfg = IO.load_config(out)
    assert cfg.law == "constrained" and cfg.n_samples == N
    sysl = K.constraints_from_system("single-axis")
    lim = cfg.build_constraints()
    for key in K.LIMIT_KEYS:
        assert getattr(lim, key) == getattr(sysl, key), key
    plain = tmp_path / "p.toml"             # the default template keeps [constraints] commented out
    assert main(["ilc", "config", "--template", "--out", str(plain)]) == 0
    assert IO.load_config(plain).law == "classical" and "# [constraints]" in plain.read_text()


# ============================================================================ ilc update
def test_update_runs_one_constrained_step_within_the_limits(tmp_path, capsys, trial):
    paths, ref, e, v_peak = trial
    limit = 0.95 * v_peak / IO.DEFAULT_MARGIN         # x margin 0.9: binds at 0.95 of the free command peak
    rec = tmp_path / "trial.csv"
    np.savetxt(rec, np.column_stack([np.arange(N) / FS, ref, e, np.zeros(N)]), delimiter=",",
               header="t,r,e,u", comments="# fs_hz = 10000\n", fmt="%.17g")
    cfg = _config(tmp_path, f"[constraints]\ncommand_max_v = {limit!r}\n")
    out = tmp_path / "u_next.csv"
    assert main(["ilc", "update", "--log", str(rec), "--config", str(cfg), "--out", str(out), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    con = summary["constrained"]
    assert summary["law"] == "constrained" and con["active_limits"] == ["command"] and con["active"]["command"]
    assert con["limits"]["command_max_v"] == pytest.approx(limit) and con["limits"]["margin"] == IO.DEFAULT_MARGIN
    assert con["peak_fraction_of_limit"]["command"] == pytest.approx(IO.DEFAULT_MARGIN, rel=TOL)
    text = out.read_text()
    u = np.loadtxt(out, delimiter=",", skiprows=text.splitlines().index("t_s,u_m") + 1)[:, 1]
    assert "# law = constrained" in text and "active limits: command" in text and "command_max_v = " in text
    # within every limit on the model's path responses (limit x margin, to the stated tolerance)
    lim = IO.load_config(cfg).build_constraints()
    off = paths.offsets(ref, True)
    v = off["command_v"] + paths.apply("command", u, True)
    i = off["current_a"] + paths.apply("current", u, True)
    y = ref - e + paths.apply("output", u, True)           # y+ = r - e+,  e+ = e - G u (u_k = 0)
    assert np.max(np.abs(v)) <= limit * lim.margin * (1 + TOL)
    assert np.max(np.abs(i)) <= lim.current_bound_a() * (1 + TOL)
    assert np.max(np.abs(y)) <= lim.stroke_m * lim.margin * (1 + TOL)
    assert np.max(np.abs(v)) > 0.99 * limit * lim.margin            # and the command limit is where it binds
    # the same step as the library's, and it learns
    want = K.ConstrainedIlc(paths, lim, ref, rate_weight=0.1).step(np.zeros(N), e)
    np.testing.assert_allclose(u, want.u_next, rtol=1e-10, atol=1e-10 * np.max(np.abs(want.u_next)))   # %.12g CSV
    assert con["predicted_error_rms_m"] < 0.5 * summary["error_rms_m"]
    # the existing rules hold: no overwrite without --force
    assert main(["ilc", "update", "--log", str(rec), "--config", str(cfg), "--out", str(out)]) == 1
    assert "--force" in capsys.readouterr().err


def test_update_reference_from_error_plus_output_or_refused(tmp_path, capsys, trial):
    paths, ref, e, _ = trial
    cfg = _config(tmp_path, "")
    rec = tmp_path / "trial.csv"
    np.savetxt(rec, np.column_stack([ref - e, e, np.zeros(N)]), delimiter=",", header="y,e,u", comments="",
               fmt="%.17g")
    assert main(["ilc", "update", "--log", str(rec), "--config", str(cfg), "--out", str(tmp_path / "a.csv")]) == 0
    assert "active limits: none" in capsys.readouterr().out            # the system's limits do not bind here
    np.savetxt(rec, np.column_stack([e, np.zeros(N)]), delimiter=",", header="e,u", comments="")
    code = main(["ilc", "update", "--log", str(rec), "--config", str(cfg), "--out", str(tmp_path / "b.csv")])
    _one_line(capsys, code, "needs the reference (r / reference / y_d")
    # without the limits that need it, no reference is needed
    cfg2 = _config(tmp_path, "[constraints]\ncommand_max_v = false\npower_max_w = false\nstroke_m = false\n"
                             "input_max_m = 1e-3\n")
    assert main(["ilc", "update", "--log", str(rec), "--config", str(cfg2), "--out", str(tmp_path / "b.csv")]) == 0


def test_step_active_keys_are_the_logged_columns(trial):
    """The log's flag columns are predicted from the limits: they must be the step's ``active`` keys."""
    from nanopos.control.ilc.runner import limit_families

    paths, ref, e, v_peak = trial
    lim = K.IlcConstraints(input_max_m=1e-3, slew_max_m_per_s=1.0, command_max_v=v_peak, power_max_w=20.0,
                           coil_resistance_ohm=44.3, error_band_m=1e-3, stroke_m=5e-3, margin=0.9)
    res = K.constrained_step(np.zeros(N), e, paths, lim, reference=ref)
    assert sorted(res.active) == sorted(limit_families(lim))
    assert limit_families(K.IlcConstraints()) == []


# ============================================================================ ilc run and the log
def _run_args(p, iterations: int, command_max_v: str = "2.5") -> list[str]:
    """`ilc run --law constrained` on the linear loop: a 20 Hz triangle whose command limit binds."""
    return ["ilc", "run", "--law", "constrained", "--backend", "linear", "--iterations", str(iterations),
            "--frequency-hz", "20", "--waveform", "triangle", "--amplitude-mm", "2",
            "--constraint", f"command_max_v={command_max_v}", "--constraint", "rate_weight=1",
            "--log", str(p), "--json"]


def test_run_constrained_logs_limits_and_active_flags(tmp_path, capsys):
    p = tmp_path / "run.h5"
    assert main(_run_args(p, 3)) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["stop_reason"] == "completed" and out["rms_error_nm"][-1] < 0.5 * out["rms_error_nm"][0]
    assert out["constraint_active"] == [[], ["command"], ["command"]]
    assert out["constraints"]["command_max_v"] == 2.5 and out["constraints"]["margin"] == IO.DEFAULT_MARGIN
    with h5py.File(p, "r") as f:                         # h5py alone
        a = f.attrs
        assert a["trial_mode"] == "settle" and "identity" not in a
        assert f["identity"].attrs["--law"] == "constrained"
        assert f["identity"].attrs["--constraint command_max_v"] == 2.5
        c = f["constraints"].attrs
        assert c["command_max_v"] == 2.5 and c["power_max_w"] == 20.0 and c["stroke_m"] == 5e-3
        assert c["margin"] == 0.9 and c["rate_weight"] == 1.0 and c["coil_resistance_ohm"] > 0
        assert "current_max_a" not in c and "current_max_a" in list(c["not_set"])
        act = f["constraint_active"]
        cols = [x.decode() if isinstance(x, bytes) else x for x in act.attrs["columns"]]
        assert cols == ["output", "command", "current"] and act.attrs["unit"] == "1"
        assert act[()].tolist() == [[0, 0, 0], [0, 1, 0], [0, 1, 0]]
        for name in ("reference", "u", "e", "y", "rms_error", "rig_state", "row_sha256", "constraint_active"):
            d = f[name]
            assert d.attrs["unit"] and d.attrs["description"], name
            axes = [x.decode() if isinstance(x, bytes) else x for x in d.attrs["axes"]]
            assert len(axes) == d.ndim, name
        assert f["u"].attrs["unit"] == "m" and list(f["u"].attrs["axes"]) == ["iteration", "time"]
    # resume: the flags continue; another limit is refused naming the option
    assert main(_run_args(p, 4) + ["--resume"]) == 0
    assert json.loads(capsys.readouterr().out)["constraint_active"] == [[], ["command"], ["command"], ["command"]]
    assert main(_run_args(p, 5, "3") + ["--resume"]) == 1
    assert "--constraint command_max_v is 2.5 in the log but 3.0" in capsys.readouterr().err
    # and `ilc update` takes one constrained step from the log's last iteration (its reference)
    cfg = p.parent / "ilc.toml"
    cfg.write_text(f'fs_hz = 10000.0\nn_samples = {N}\nlaw = "constrained"\n[constraints]\ncommand_max_v = 2.5\n'
                   'rate_weight = 1.0\n')
    assert main(["ilc", "update", "--log", str(p), "--config", str(cfg), "--out", str(p.parent / "u.csv"),
                 "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["constrained"]["active_limits"] == ["command"]


@pytest.mark.parametrize("extra, needle", [
    (["--system", "xy"], "one-axis systems"),
    (["--trial-mode", "periodic"], "periodic trial mode needs a law of the form"),
    (["--constraint", "command_max_v=-1"], "--constraint command_max_v must be a positive finite number"),
    (["--constraint", "volts=3"], "unknown key(s) in --constraint: volts"),
    (["--constraint", "margin"], "--constraint expects KEY=VALUE"),
])
def test_run_constrained_refusals_one_line(capsys, extra, needle):
    code = main(["ilc", "run", "--law", "constrained", "--backend", "linear", "--iterations", "1",
                 "--frequency-hz", "20", *extra])
    _one_line(capsys, code, needle)


def test_constraint_option_needs_the_constrained_law(capsys):
    code = main(["ilc", "run", "--backend", "linear", "--iterations", "1", "--frequency-hz", "20",
                 "--constraint", "margin=0.5"])
    _one_line(capsys, code, "--constraint applies to --law constrained")


# ============================================================================ logs written before
@pytest.mark.filterwarnings("ignore:ILC trial mode")
def test_log_with_the_identity_as_json_still_resumes(tmp_path):
    """Logs written before the identity group stored it as one JSON string attribute."""
    from nanopos.control.ilc import filters as F
    from nanopos.control.ilc import rig as R
    from nanopos.control.ilc import update as U
    from nanopos.control.ilc.runner import IlcRun, read_log

    def setup():
        law = U.ClassicalIlc(F.phase_lead(0.5, 2, FS), F.unity_q(FS))
        return R.LinearLoopRig.single_axis(noise_rms=0.0), law

    r = 1e-4 * np.sin(2 * np.pi * 20 * np.arange(N) / FS)
    p = tmp_path / "old.h5"
    rig, law = setup()
    IlcRun(rig, law, r, 2, log=p, identity={"--seed": 0, "--system": "single-axis"}, diverge_after=None).run()
    with h5py.File(p, "r+") as f:                       # the old layout
        ident = {k: (v.item() if hasattr(v, "item") else v) for k, v in f["identity"].attrs.items()}
        del f["identity"]
        f.attrs["identity"] = json.dumps(ident)
    rig, law = setup()
    res = IlcRun.resume(rig, law, p, 3, identity={"--seed": 0, "--system": "single-axis"}, diverge_after=None).run()
    assert res.completed and res.iterations == 3
    assert read_log(p)["attrs"]["identity"] == json.dumps(ident)
    rig, law = setup()
    with pytest.raises(NanoposError, match="--seed is 0 in the log but 1"):
        IlcRun.resume(rig, law, p, 4, identity={"--seed": 1, "--system": "single-axis"}).run()


@pytest.mark.filterwarnings("ignore:ILC trial mode")
def test_xy_log_names_its_columns(tmp_path):
    from nanopos.control.ilc import experiments as X
    from nanopos.control.ilc.runner import IlcRun
    from nanopos.sim.ilc_experiments import make_rig

    p = tmp_path / "xy.h5"
    ref = X.xy_sine_reference(0.2e-3, 20.0, FS)
    IlcRun(make_rig("xy", "linear", 0, 1.0), X.xy_law(q_cutoff_hz=200.0), ref, 1, log=p).run()
    with h5py.File(p, "r") as f:
        for name in ("reference", "u", "e", "y"):
            d = f[name]
            assert [str(x) for x in d.attrs["columns"]] == ["X", "Y"], name
            assert list(d.attrs["axes"])[-1] == "axis" and d.shape[-1] == 2
        assert [str(x) for x in f.attrs["axis_names"]] == ["X", "Y"]
