"""System descriptions: loading, validation, what-ifs, and that every layer follows them."""

import math
import re
import subprocess
import sys
from pathlib import Path

import control
import numpy as np
import pytest

import nanopos
from nanopos.errors import NanoposError
from nanopos.plant import compose
from nanopos.system import load_system
from nanopos.system.writer import to_toml

SRC = Path(nanopos.__file__).parent


def _cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "nanopos.cli.main", *args], capture_output=True, text=True,
                          cwd=cwd, timeout=300)


def test_bundled_systems_carry_units_and_sources():
    sa, xy = load_system("single-axis"), load_system("xy")
    assert sa.rate_hz == 10_000.0 and sa.n_axes == 1 and xy.n_axes == 2
    q = sa.limits.quantity("power")
    assert (q.value, q.unit) == (20.0, "W") and "§2.3" in q.source and "driver.power_rating" in q.source
    assert load_system("single_axis") == sa          # the old spelling is accepted
    assert xy.axis("y").actuator["peak_force"] == pytest.approx(111.2)
    assert "limits.power" not in xy.checks_off() and "limits.power" not in sa.checks_off()  # XY: advisory rating
    assert "limits.voltage" not in xy.checks_off() and xy.limits["voltage"] == 25.0
    assert xy.limits["rated_power"] == 20.0 and not sa.limits.get("rated_power")


def test_thesis_models_come_from_the_system():
    from nanopos.plant import single_axis_controller, single_axis_plant, xy_plant

    f = np.array([1.0, 99.0, 400.0])
    P = single_axis_plant()
    Pp = nanopos.params.load("single_axis").tf("P").as_tf(True)
    np.testing.assert_allclose(P(2j * np.pi * f), Pp(2j * np.pi * f), rtol=1e-12)
    assert control.dcgain(xy_plant()) == pytest.approx(control.dcgain(compose.identified_plant("xy")), rel=1e-9)
    np.testing.assert_allclose(compose.controller("single-axis")(2j * np.pi * f),
                               single_axis_controller()(2j * np.pi * f), rtol=1e-12)


def test_roundtrip_through_annotated_toml(tmp_path):
    for name in ("single-axis", "xy"):
        s = load_system(name)
        p = tmp_path / f"{name}.toml"
        p.write_text(to_toml(s), encoding="utf-8")
        s2 = load_system(p)
        assert (s2.loop, s2.electronics, s2.limits, s2.disturbances) == (s.loop, s.electronics, s.limits,
                                                                          s.disturbances)
        assert [a.controller.num for a in s2.axes] == [a.controller.num for a in s.axes]
        assert [a.actuator.values for a in s2.axes] == [a.actuator.values for a in s.axes]


def test_what_if_changes_the_physics_plant_and_the_twin():
    from nanopos.sim.twin import StageTwin

    s = load_system("single-axis")
    stiff = s.with_values({"axis.x.flexure.stiffness": 4 * 3430.0})
    assert stiff.axis("x").flexure.values.quantity("stiffness").source == "user override"
    g0 = control.dcgain(compose.physics_plant(s))
    g1 = control.dcgain(compose.physics_plant(stiff))
    assert g1 == pytest.approx(g0 / 4, rel=1e-9)    # DC gain G_a K_t / k

    def f_n(sysd):
        M, _, K, _, _ = compose.mechanics(sysd)
        return math.sqrt(K[0, 0] / M[0, 0]) / (2 * math.pi)
    assert f_n(stiff) == pytest.approx(2 * f_n(s), rel=1e-12)
    assert f_n(s) == pytest.approx(math.sqrt(3430.0 / 0.148) / (2 * math.pi), rel=1e-9)
    # the twin built from the modified description follows it (plant from physics)
    t0 = StageTwin(s, plant="physics", noise=False)
    t1 = StageTwin(stiff, plant="physics", noise=False)
    u = np.full(3000, 0.1)
    assert t1.run_open_loop(u)[-1] == pytest.approx(t0.run_open_loop(u)[-1] / 4, rel=0.05)
    fast = s.with_values(loop__rate=5000.0)
    assert StageTwin(fast, plant="physics").fs == 5000.0


def test_thesis_twins_follow_a_modified_system():
    from nanopos.sim import SingleAxisTwin, XYTwin

    s = load_system("single-axis").with_values({"electronics.dac_bits": 12, "limits.power": 5.0})
    t = SingleAxisTwin(system=s, noise=False)
    assert t.dac_step == pytest.approx(20.0 / 2 ** 12) and t.power_rating == 5.0
    xy = XYTwin(system=load_system("xy").with_values({"axis.*.actuator.peak_force": 55.6}), noise=False)
    assert xy.current_limit == pytest.approx(5.0)


def test_current_limit_is_the_stated_one_or_the_actuators_rating():
    xy = load_system("xy")
    assert xy.limits.get("current") == 0.0 and xy.current_limit_a() == pytest.approx(111.2 / 11.12)
    assert xy.with_values({"limits.current": 3.0}).current_limit_a() == 3.0
    assert load_system("single-axis").current_limit_a() is None        # no rating: not checked
    assert "limits.current" in load_system("single-axis").checks_off()


@pytest.mark.parametrize("text, needle", [
    ("[loop]\nrate = -1\n", "loop.rate must be a number >= 10"),
    ("[loop]\nrate = { value = 5, unit = \"kHz\" }\n", "loop.rate must be given in Hz"),
    ("[loop]\nrate = nan\n", "loop.rate"),
    ("[loop]\nrat = 5000\n", "unknown key(s) rat"),
    ("", "[loop] is missing rate"),
])
def test_bad_values_name_the_key(tmp_path, text, needle):
    good = to_toml(load_system("single-axis"))
    body = re.sub(r"\[loop\]\n(#[^\n]*\n|rate[^\n]*\n|delay_samples[^\n]*\n)*", text, good, count=1)
    p = tmp_path / "bad.toml"
    p.write_text(body, encoding="utf-8")
    with pytest.raises(NanoposError) as exc:
        load_system(p)
    assert needle in str(exc.value) and "\n" not in str(exc.value)


def test_overrides_are_validated():
    s = load_system("single-axis")
    with pytest.raises(NanoposError, match="stiffness must be a number >= 0.001"):
        s.with_values({"axis.x.flexure.stiffness": 0.0})
    with pytest.raises(NanoposError, match="has no key 'stifness'"):
        s.with_values({"axis.x.flexure.stifness": 1.0})
    with pytest.raises(NanoposError, match="has no axis 'z'"):
        s.with_values({"axis.z.flexure.stiffness": 1.0})


def test_system_loop_for_a_user_system_is_stable():
    from nanopos.control.ilc import rig as R

    s = load_system("single-axis").with_values(loop__rate=5000.0)
    T, S, F = R.system_loop(s, plant="physics")
    assert T.dt == pytest.approx(1 / 5000) and np.max(np.abs(T.poles())) < 1 and F is not None


def test_no_hidden_parameter_reads_in_models():
    """params.load( only at the edges: the params package itself, the CLI and the user-file readers."""
    allowed = {"params", "cli"}
    bad = []
    for path in SRC.rglob("*.py"):
        rel = path.relative_to(SRC)
        if rel.parts[0] in allowed or rel.as_posix() == "identify/io.py":
            continue
        for n, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
            if re.search(r"\bparams\.load\(", line) and not line.lstrip().startswith(("#", "``")):
                bad.append(f"{rel}:{n}: {line.strip()}")
    assert not bad, "\n".join(bad)


def test_cli_init_simulate_and_ilc_config_update(tmp_path):
    r = _cli("init", "xy", "--out", "s.toml", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    r = _cli("simulate", "--system", "s.toml", "circle", "--json", "--no-log", "--periods", "1", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    import json

    out = json.loads(r.stdout)
    assert out["metrics"]["contour_rms_m"] > 0 and "limits.peak_power" in out["limits"]["checks_off"]
    r = _cli("init", "xy", "--out", "s.toml", cwd=tmp_path)
    assert r.returncode != 0 and "nanopos: error:" in r.stderr            # no silent overwrite
    r = _cli("ilc", "run", "--iterations", "2", "--log", "run.h5", "--json", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    r = _cli("ilc", "config", "--template", "--out", "ilc.toml", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    r = _cli("ilc", "update", "--log", "run.h5", "--config", "ilc.toml", "--out", "u.csv", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    rows = [r for r in (tmp_path / "u.csv").read_text().splitlines() if not r.startswith("#")]
    assert rows[0] == "t_s,u_m"
    u = np.array([[float(v) for v in r.split(",")] for r in rows[1:]])
    assert u.shape == (5000, 2) and np.all(np.isfinite(u)) and np.max(np.abs(u[:, 1])) > 0


def test_cli_bad_system_value_is_one_line(tmp_path):
    text = to_toml(load_system("single-axis")).replace('amplifier_mode = "voltage"', 'amplifier_mode = "torque"')
    (tmp_path / "s.toml").write_text(text, encoding="utf-8")
    r = _cli("simulate", "--system", "s.toml", "sine", "--no-log", cwd=tmp_path)
    assert r.returncode == 1
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "meta.amplifier_mode must be one of voltage, current" in lines[0]
    r = _cli("ilc", "analyze", "--set", "axis.x.flexure.stiffness=-3", cwd=tmp_path)
    assert r.returncode == 1 and "axis.x.flexure.stiffness must be a number >= 0.001" in r.stderr


def test_physics_plant_of_a_mechanism_flexure():
    """XY axis composed from the Chapter IV mechanism: DC gain K_t G / k_x is finite and positive."""
    P = compose.physics_plant("xy", "x")
    g = control.dcgain(P)
    assert math.isfinite(g) and g > 0
    Py = compose.physics_plant("xy", "y")
    assert control.dcgain(Py) == pytest.approx(g, rel=0.05)        # the mechanism is symmetric


def test_a_modified_system_file_changes_plant_twin_and_loop(tmp_path):
    """Edit the file `nanopos init` wrote: the composed plant, the twin and the ILC loop follow it."""
    from nanopos.control.ilc import rig as R
    from nanopos.sim.twin import StageTwin

    base = load_system("single-axis")
    text = to_toml(base)
    old = 'stiffness = { value = 3430.0, unit = "N/m"'
    assert old in text
    p = tmp_path / "stiff.toml"
    p.write_text(text.replace(old, 'stiffness = { value = 6860.0, unit = "N/m"'), encoding="utf-8")
    stiff = load_system(p)
    assert control.dcgain(compose.physics_plant(stiff)) == pytest.approx(
        control.dcgain(compose.physics_plant(base)) / 2, rel=1e-9)
    u = np.full(4000, 0.2)
    y0 = StageTwin(base, plant="physics", noise=False).run_open_loop(u)[-1]
    y1 = StageTwin(stiff, plant="physics", noise=False).run_open_loop(u)[-1]
    assert y1 == pytest.approx(y0 / 2, rel=0.02)
    T0 = R.system_loop(base, plant="physics")[0]
    T1 = R.system_loop(stiff, plant="physics")[0]
    assert not np.allclose(np.sort_complex(T0.poles()), np.sort_complex(T1.poles()))


def test_axes_sharing_a_mechanism_are_coupled_through_it():
    """XY from the Chapter IV mechanism: decoupled at the centre by symmetry, coupled off-centre."""
    s = load_system("xy")
    f = 2j * np.pi * np.array([1.0, 10.0, 100.0])

    def cross(sysd):
        G = compose.plant_model(sysd, "physics").sys
        return max(abs(G(x)[0, 1]) / abs(G(x)[0, 0]) for x in f)
    assert cross(s) < 1e-12
    off = cross(s.with_values({"axis.y.flexure.operating_point": 5e-3}))
    assert 1e-4 < off < 0.1                          # geometric nonlinearity, Ch. IV
    pm = compose.plant_model(s, "physics")
    assert pm.nch == 2 and "shared mechanism" in pm.description


def test_cli_sweep_in_process(tmp_path):
    import h5py

    stage = Path(__file__).parents[2] / "examples" / "voice_coil_stage" / "stage.toml"
    r = _cli("sweep", "--system", str(stage), "--grid", "axis.x.actuator.force_constant=4,6", "--workers", "0",
             "--iterations", "3", "--out", "sw.h5", "--json", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    import json

    out = json.loads(r.stdout)
    assert [row["status"] for row in out["results"]] == ["ok", "ok"]
    with h5py.File(tmp_path / "sw.h5", "r") as f:
        assert len(f.keys()) > 0
    r = _cli("sweep", "--system", str(stage), "--grid", "axis.x.actuator.force_constant=4,nan", cwd=tmp_path)
    assert r.returncode != 0 and r.stderr.startswith("nanopos: error:")


def test_model_plant_with_a_fitted_delay_says_what_the_loop_does_not_model(tmp_path):
    """An identified plant put in a system lost its fitted delay without a word (margins looked better)."""
    import warnings

    from nanopos.identify.fit import FitResult
    from nanopos.identify.io import write_model_toml
    from nanopos.system import bundled_text

    G = control.tf([26.49], [1.0, 2.007, 1.349e4])
    fit = FitResult(G, delay_s=181.7e-6, method="sk", orders=(0, 2), iterations=3)
    write_model_toml(tmp_path / "plant.toml", fit)
    text = bundled_text("single-axis").replace('from = "single_axis:P"', 'kind = "model"\nfile = "plant.toml"')
    text = text.replace("delay_samples = { value = 0,", "delay_samples = { value = 1,")
    (tmp_path / "s.toml").write_text(text)
    with pytest.warns(UserWarning) as got:
        P = compose.identified_plant(tmp_path / "s.toml", form="tf")
    msg = str(got[0].message)
    assert "fitted delay of 181.7 us" in msg and "hold's 50.0 us and delay_samples = 1 (100 us)" in msg
    assert ("31.7 us stay unmodelled if the recording went through that computation delay, 131.7 us stay "
            "unmodelled if not") in msg
    assert control.dcgain(P) == pytest.approx(26.49 / 1.349e4, rel=1e-9)
    fit0 = FitResult(G, delay_s=150e-6, method="sk", orders=(0, 2), iterations=3)
    write_model_toml(tmp_path / "plant.toml", fit0, overwrite=True)       # = T/2 + 1 sample: nothing to say
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        compose.identified_plant(tmp_path / "s.toml")


def test_system_controller_can_name_a_shaped_controller_file(tmp_path):
    """`kind = "model"` read only identify's model files: a `control shape --out` file was refused
    ("parameter set 'c' has no transfer function 'fit'"), so the design could not go back into the system."""
    from nanopos.control.shaping import read_controller_file
    from nanopos.system import bundled_text

    c = tmp_path / "c.toml"
    c.write_text('[controller]\nkind = "tf"\ndomain = "s"\ngain = 4.9e4\nnum = [[1.0, 75.4], [1.0, 95.6]]\n'
                 'den = [[1.0, 0.0], [1.0, 3126.0]]\nunit = "V/m"\nsource = "nanopos control shape"\n'
                 '[design]\ntool = "nanopos control shape"\n')
    text = bundled_text("single-axis")
    i, j = text.index("[axis.x.controller]"), text.index("[axis.x.feedforward]")
    (tmp_path / "s.toml").write_text(text[:i] + '[axis.x.controller]\nkind = "model"\nfile = "c.toml"\n\n' + text[j:])
    f = 2j * np.pi * np.array([1.0, 60.0, 1e3])
    want = compose.lti(read_controller_file(c), 1e-4, "tf")(f)
    np.testing.assert_allclose(compose.controller(tmp_path / "s.toml")(f), want, rtol=1e-12)
    from nanopos.export import load_sources

    assert load_sources(str(tmp_path / "s.toml"), axis=0)[0].spec == read_controller_file(c)   # C export too
    wrong = text.replace('from = "single_axis:P"', 'kind = "model"\nfile = "c.toml"')   # the plant names it
    (tmp_path / "wrong.toml").write_text(wrong)
    with pytest.raises(NanoposError, match="c.toml is a controller file .* only \\[axis.NAME.controller\\] can"):
        compose.identified_plant(tmp_path / "wrong.toml")
    c.write_text('[controller]\nkind = "model"\nfile = "c.toml"\n')          # names itself: one line, no recursion
    with pytest.raises(NanoposError, match="must name a model file"):
        compose.controller(tmp_path / "s.toml")


def test_a_z_domain_controller_file_runs_only_at_the_rate_it_was_designed_for(tmp_path, capsys):
    """A z-domain controller designed at 10 kHz was silently run at another system's loop rate."""
    from nanopos.cli.main import main
    from nanopos.system import bundled_text

    c = tmp_path / "cz.toml"
    c.write_text('[controller]\nkind = "tf"\ndomain = "z"\ngain = 0.5\nnum = [[1.0, -0.9]]\nden = [[1.0, -1.0]]\n'
                 'unit = "V/m"\nsource = "nanopos control shape"\n[design]\nloop_rate_hz = 10000.0\n')
    text = bundled_text("single-axis")
    i, j = text.index("[axis.x.controller]"), text.index("[axis.x.feedforward]")
    body = text[:i] + '[axis.x.controller]\nkind = "model"\nfile = "cz.toml"\n\n' + text[j:]
    (tmp_path / "s10.toml").write_text(body)
    assert compose.controller(tmp_path / "s10.toml").dt == pytest.approx(1e-4)      # same rate: runs
    slow = body.replace('rate = { from = "single_axis:loop_rate" }', 'rate = { value = 5000.0, unit = "Hz" }')
    assert slow != body
    (tmp_path / "s5.toml").write_text(slow)
    with pytest.raises(NanoposError, match="designed at 10000 Hz .* cannot run at the loop rate 5000 Hz"):
        compose.controller(tmp_path / "s5.toml")
    (tmp_path / "plain5.toml").write_text(text.replace('rate = { from = "single_axis:loop_rate" }',
                                                       'rate = { value = 5000.0, unit = "Hz" }'))
    assert main(["control", "analyze", "--system", str(tmp_path / "plain5.toml"), "--controller", str(c)]) == 1
    assert "cannot run at the loop rate 5000 Hz" in capsys.readouterr().err
    assert main(["simulate", "--system", str(tmp_path / "plain5.toml"), "--controller", str(c), "hold",
                 "--duration", "0.1", "--no-log"]) == 1
    assert "cannot run at the loop rate 5000 Hz" in capsys.readouterr().err
