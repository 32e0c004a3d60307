"""Chapter V on three XY twins (producer ``xy_chain``), the physics default of ``simulate xy`` and
the physics twin's loop-stability checks (issue 11)."""

import json
import warnings

import numpy as np
import pytest

from nanopos.cli.main import main
from nanopos.control import analysis as an
from nanopos.control.ilc import rig as R
from nanopos.errors import NanoposError
from nanopos.plant import compose
from nanopos.plant import xy_physical as XP
from nanopos.reproduce.producers import xy_chain as XC
from nanopos.reproduce.registry import ProducerContext
from nanopos.sim import XYTwin

# fewer circles and iterations than the report (the relations below hold at any length)
FB = ((2e-3, 1.0), (3e-3, 1.0))
ILC = ((2e-3, 1.0),)
ITER = 20


def _ctx(tmp_path, selected):
    from nanopos.reproduce.registry import load_catalog

    return ProducerContext({}, tmp_path, "xy_chain", XC.CHAPTERS, catalog=load_catalog(), selected=selected)


@pytest.fixture(scope="module")
def produced(tmp_path_factory):
    mp = pytest.MonkeyPatch()
    mp.setattr(XC, "CIRCLES_FB", FB)
    mp.setattr(XC, "CIRCLES_ILC", ILC)
    mp.setattr(XC, "ITERATIONS", ITER)
    ctx = _ctx(tmp_path_factory.mktemp("xy_chain"), {"ch5"})
    try:
        XC.produce(ctx)
    finally:
        mp.undo()
    return ctx


def test_skipped_when_ch5_is_not_selected(tmp_path):
    ctx = _ctx(tmp_path, {"ch3"})
    XC.produce(ctx)
    assert ctx.extra == {} and ctx.figures == [] and ctx.tables == []


def test_producer_writes_its_figure_and_numbers(produced):
    res = produced.extra["xy_chain"]
    assert list(res["variants"]) == list(XC.VARIANTS) and res["iterations"] == ITER
    (fig,) = produced.figures
    assert fig.name == XC.FIGURE and (produced.out_dir / fig.path).is_file()
    closed = res["variants"]["linear"]["hold"]["closed_rms_m"] * 1e9
    assert f"{closed:.3g}" in fig.caption and "not catalogued" in fig.caption.lower()
    for v in res["variants"].values():
        assert all(np.isfinite(x) for x in (*v["fb_rms_m"].values(), *v["ilc_rms_m"].values()))
    tables = {t.name: t for t in produced.tables}
    assert set(tables) == {"disturbance_model", "ch5_claims_three_twins"}
    assert tables["disturbance_model"].claims == ("ch5.hold.open_to_closed_ratio",)
    row = next(r for r in tables["ch5_claims_three_twins"].rows if r[1] == "ch5.hold.noise_rms_nm")
    assert row[3] == pytest.approx(closed)


def test_quiet_linear_hold_is_the_white_noise_prediction(produced):
    res = produced.extra["xy_chain"]
    hold, lp = res["variants"]["linear"]["hold"], res["loops"]["identified"]
    # the 4 nm reading noise through |S| of the sampled loop, and the 16-bit DAC (step/sqrt 12) and
    # white amplifier noise through |P S|: the command is a third of a DAC step RMS, so its
    # quantization is somewhat larger than the white estimate
    assert 1.0 < hold["closed_rms_m"] / lp["hold_white_m"] < 1.06
    assert lp["hold_sensor_m"] < lp["hold_white_m"]
    # open loop: the reading noise and the amplifier noise through the plant; nothing for feedback to reject
    assert hold["open_rms_m"] == pytest.approx(lp["open_white_m"], rel=0.04)
    assert 0.93 < hold["open_to_closed"] < 1.05


def test_disturbances_raise_the_hold_noise(produced):
    V = produced.extra["xy_chain"]["variants"]
    mech, dist = V["+ mechanism"]["hold"], V["+ disturbances"]["hold"]
    assert dist["closed_rms_m"] > 1.3 * mech["closed_rms_m"]
    assert dist["open_rms_m"] > 2.0 * mech["open_rms_m"]
    assert dist["open_to_closed"] > mech["open_to_closed"] > V["linear"]["hold"]["open_to_closed"]
    # the mechanism's lightly damped suspension mode lets the white amplifier noise move the open-loop stage
    lp = produced.extra["xy_chain"]["loops"]
    assert lp["physics"]["open_white_m"] > 2 * lp["identified"]["open_white_m"]
    assert mech["open_rms_m"] > 1.5 * V["linear"]["hold"]["open_rms_m"]


def _T_at(P, f_hz: float) -> float:
    s = XC.load_system("xy")
    T, _ = R.closed_loop(P, compose.controller(s, 1, form="ss"), s.rate_hz)
    return abs(complex(np.asarray(an.freqresp(T, np.array([f_hz]))).ravel()[0]))


def test_feedback_circle_error_is_radius_times_closed_loop_gain_error(produced):
    """A circle through identical decoupled axes comes back with radius R |T(jw)|; each twin's contour
    error is that of its own loop (Eq. 5.2, or the mechanism linearised at the centre) within 1 %."""
    V = produced.extra["xy_chain"]["variants"]
    s = XC.load_system("xy")
    plants = {"linear": compose.axis_plant(s, 1, "identified"),
              "+ mechanism": XP.siso(XP.XYPhysics(s).linearise((0.0, 0.0)), 1, 1)}
    for v, P in plants.items():
        for d, f in FB:
            pred = d / 2 * abs(_T_at(P, f) - 1.0)
            assert V[v]["fb_rms_m"][f"d{d * 1e3:g}mm_f{f:g}hz"] == pytest.approx(pred, rel=0.01)
    assert V["+ mechanism"]["fb_rms_m"]["d2mm_f1hz"] < 0.9 * V["linear"]["fb_rms_m"]["d2mm_f1hz"]


def test_ilc_converges_on_eq_5_2_and_not_on_the_mechanism(produced):
    res = produced.extra["xy_chain"]
    V, lp = res["variants"], res["loops"]
    assert lp["identified"]["ilc_criterion"] < 1 < lp["physics"]["ilc_criterion"]
    lin = V["linear"]                 # learns down to the hold-noise floor (from µm under feedback)
    floor = lin["hold"]["closed_rms_m"]
    assert lin["ilc_rms_m"]["d2mm_f1hz"] < 1.1 * floor < 2e-3 * lin["fb_rms_m"]["d2mm_f1hz"]
    assert lin["y_sine"]["final_rms_m"] < 1.1 * floor < 1e-3 * lin["y_sine"]["initial_rms_m"]
    for v in ("+ mechanism", "+ disturbances"):
        h = np.array(V[v]["ilc_history_m"]["d2mm_f1hz"])
        k = int(np.argmin(h))
        assert 0 < k < ITER and h[-1] > 1.5 * h[k]       # learns first, then grows (criterion > 1)
        y = V[v]["y_sine"]
        assert y["lowest_at"] < ITER and y["history_both_m"][-1] > 1.5 * y["lowest_both_rms_m"]


def test_mechanism_coupling_is_zero_at_the_centre_only(produced):
    cp = produced.extra["xy_chain"]["loops"]["coupling"]
    assert cp["linear_assumed"] == 0.01
    assert cp["physics_origin"] == pytest.approx(0.0, abs=1e-12)
    assert 1e-4 < cp["physics_diagonal_2.5mm"] < cp["linear_assumed"]


def test_rms_gain_is_the_mean_square_frequency_response():
    s = XC.load_system("xy")
    _, S = R.closed_loop(compose.axis_plant(s, 1, "identified"), compose.controller(s, 1, form="ss"), s.rate_hz)
    f = np.linspace(0.0, s.rate_hz / 2, 40_001)
    m2 = np.abs(an.freqresp(S, f)) ** 2
    assert XC.rms_gain(S) == pytest.approx(float(np.sqrt(np.trapezoid(m2, f) / f[-1])), rel=1e-3)


# ---------------------------------------------------------------- the physics twin's loop stability
def test_unstable_scheduling_point_is_refused_in_one_line():
    r = np.full((2000, 2), [0.0, 3.2e-3])
    with pytest.raises(NanoposError, match="unstable") as e:
        XYTwin(seed=0, fidelity="physics", schedule=(0.0, 3.2e-3)).run_closed_loop(r)
    assert "\n" not in str(e.value)
    tw = XYTwin(seed=0, fidelity="physics", schedule=(0.0, 3.2e-3), on_limit="ignore")
    with pytest.warns(RuntimeWarning, match="unstable"):
        rec = tw.run_closed_loop(r)
    assert rec.limits["loop_stability"]["loop_spectral_radius"] > 1.0
    assert tw.loop_radius((0.0, 0.0))[0] < 1.0


def test_trajectory_through_an_unstable_point_warns():
    tw = XYTwin(seed=0, fidelity="physics")
    r = np.zeros((10_000, 2))
    r[:, 1] = 3.2e-3 * np.sin(np.pi * np.arange(10_000) / 10_000) ** 2      # out to 3.2 mm and back in 1 s
    with pytest.warns(RuntimeWarning, match=r"reaches \(0, 3\.\d\) mm"):
        rec = tw.run_closed_loop(r)
    st = rec.limits["loop_stability"]
    assert st["loop_spectral_radius"] < 1.0 and st["unstable_points_m"]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        tw.run_closed_loop(np.zeros((2000, 2)))


def test_simulate_xy_defaults_to_the_physics_twin(capsys):
    rc = main(["simulate", "xy", "circle", "--diameter", "2e-3", "--frequency", "1", "--periods", "2",
               "--no-log", "--json"])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    assert out["limits"]["loop_stability"]["loop_spectral_radius"] < 1.0     # only the physics twin reports it
    assert out["metrics"]["contour_rms_m"] < 3e-6
    assert main(["simulate", "xy", "circle", "--diameter", "2e-3", "--periods", "2", "--no-log", "--json",
                 "--fidelity", "linear"]) == 0
    assert "loop_stability" not in json.loads(capsys.readouterr().out)["limits"]


def test_default_xy_step_to_3mm_warns_in_one_line(capsys):
    assert main(["simulate", "xy", "step", "--no-log"]) == 0
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert len(err) == 1 and err[0].startswith("nanopos: warning: this trajectory reaches (0, 3) mm")


def test_claims_table_maps_each_experiment_to_its_catalogued_claim():
    from nanopos.reproduce.producers import xy_chain as X
    from nanopos.reproduce.registry import load_catalog

    one = {"hold": {"closed_rms_m": 4e-9, "open_rms_m": 1e-8, "open_to_closed": 2.5},
           "fb_rms_m": {f"d{d * 1e3:g}mm_f{f:g}hz": 1e-6 for d, f in X.CIRCLES_FB},
           "ilc_rms_m": {f"d{d * 1e3:g}mm_f{f:g}hz": 1e-8 for d, f in X.CIRCLES_ILC},
           "y_sine": {"initial_rms_m": 1e-6, "final_rms_m": 2e-8}}
    cols, rows = X.claims_table({"variants": {v: one for v in X.VARIANTS}, "iterations": 70})
    assert cols[3:] == tuple(X.VARIANTS) and all(len(r) == len(cols) for r in rows)
    cat = load_catalog()
    ids = [r[1] for r in rows if r[1]]
    assert len(ids) == len(rows) - 1 and set(ids) <= set(cat)          # all but the open-loop hold
    by_id = {r[1]: r for r in rows}
    assert by_id["ch5.hold.open_to_closed_ratio"][2] == 3.6 and by_id["ch5.hold.open_to_closed_ratio"][3] == 2.5
    assert by_id["ch5.ilc.y_sine_final_rms_nm"][2] == "withheld"
    assert by_id["ch5.ilc.y_sine_final_rms_nm"][4] == pytest.approx(20.0)   # nm
