"""Loop analysis on FRF data (issue 12, item 2): against the model loop, python-control and the twin."""

import control
import numpy as np
import pytest

from nanopos.control import analysis as an
from nanopos.control import frf_loop as fl
from nanopos.errors import NanoposError
from nanopos.identify.frf import FRF
from nanopos.plant import linear

FS = 10_000.0


def _sampled_frf(P, f, fs=FS, **kw) -> fl.FrfData:
    """The exact FRF a sampled rig measures of P (ZOH at fs): P_zoh(e^{j2πf/fs})."""
    Pd = control.sample_system(an.conditioned_ss(P), 1 / fs, "zoh")
    return fl.FrfData(FRF(f, an.freqresp(Pd, f), **kw), fs)


@pytest.fixture(scope="module")
def xy():
    """Eq. (5.2) sampled at 10 kHz as FRF data and as a model, with C_yy of Eq. (5.3)."""
    P, C = linear.xy_plant(), linear.xy_controller()
    f = np.logspace(0, np.log10(4900), 6000)
    return {"P": P, "C": C, "f": f, "data": _sampled_frf(P, f), "L": an.sampled_loop(P, C, FS)}


# --------------------------------------------------------------------------- the loop
@pytest.mark.parametrize("delay", [0, 1, 2])
def test_frf_loop_equals_sampled_model_loop(delay):
    P, C = linear.single_axis_plant(), linear.single_axis_controller()
    f = np.logspace(0, np.log10(4500), 800)
    loop = fl.frf_loop(_sampled_frf(P, f), C, delay_samples=delay)
    ref = an.freqresp(an.sampled_loop(P, C, FS, "tustin", delay), f)
    np.testing.assert_allclose(loop.L, ref, rtol=1e-9)
    np.testing.assert_allclose(loop.S, 1 / (1 + ref), rtol=1e-9)
    np.testing.assert_allclose(loop.T, ref / (1 + ref), rtol=1e-9)


def test_controller_response_tustin_is_exact_and_continuous_without_rate():
    C = linear.single_axis_controller()
    f = np.logspace(0, 3.6, 50)
    Cd = control.sample_system(an.conditioned_ss(C), 1 / FS, "tustin")
    np.testing.assert_allclose(fl.controller_response(C, f, FS), an.freqresp(Cd, f), rtol=1e-9)
    np.testing.assert_allclose(fl.controller_response(C, f), an.freqresp(C, f), rtol=1e-12)
    np.testing.assert_allclose(fl.controller_response(Cd, f, FS), an.freqresp(Cd, f), rtol=1e-12)
    with pytest.raises(NanoposError, match="sampled at 10000 Hz, the loop runs at 5000 Hz"):
        fl.controller_response(Cd, f, 5000.0)


# --------------------------------------------------------------------------- margins
def test_frf_margins_agree_with_model_and_python_control(xy):
    loop = fl.frf_loop(xy["data"], xy["C"])
    m, ref = fl.frf_margins(loop), an.loop_margins(xy["L"])
    assert m.phase_margin_deg == pytest.approx(ref.phase_margin_deg, abs=0.01)
    assert m.gain_crossover_hz == pytest.approx(ref.gain_crossover_hz, rel=1e-4)
    assert m.gain_margin_db == pytest.approx(ref.gain_margin_db, abs=0.1)  # spline through a light resonance
    assert m.phase_crossover_hz == pytest.approx(ref.phase_crossover_hz, rel=1e-3)
    assert m.closed_loop_stable is None
    gm, pm, sm, wpc, wgc, wms = control.stability_margins(control.frd(loop.L, 2 * np.pi * xy["f"]))
    assert m.gain_margin_db == pytest.approx(20 * np.log10(gm), abs=1e-6)
    assert m.phase_margin_deg == pytest.approx(pm, abs=1e-6)
    assert m.phase_crossover_hz == pytest.approx(wpc / (2 * np.pi), rel=1e-6)
    assert m.gain_crossover_hz == pytest.approx(wgc / (2 * np.pi), rel=1e-6)
    assert m.stability_margin == pytest.approx(sm, rel=1e-6)


def test_frf_disk_margin_waterbed_and_bandwidths_match_the_model(xy):
    loop = fl.frf_loop(xy["data"], xy["C"])
    dm, ref = fl.frf_disk_margin(loop), an.disk_margin(xy["L"], f_hz=xy["f"])
    for k in ("alpha", "gain_margin_db", "phase_margin_deg"):
        assert dm[k] == pytest.approx(ref[k], rel=1e-9)
    w, wr = fl.frf_waterbed(loop, 10, 1000, 1), an.waterbed_check(xy["L"], 10, 1000, 1, f_hz=xy["f"])
    assert (w.alpha, w.epsilon, w.bound_db, w.actual_peak_db) == pytest.approx(
        (wr.alpha, wr.epsilon, wr.bound_db, wr.actual_peak_db), rel=1e-9)
    bw = fl.frf_bandwidths(loop)
    assert bw["closed_loop_bandwidth_hz"] == pytest.approx(an.closed_loop_bandwidth_hz(xy["L"]), rel=5e-3)
    assert bw["sensitivity_bandwidth_hz"] == pytest.approx(an.sensitivity_bandwidth_hz(xy["L"]), rel=1e-4)
    with pytest.raises(NanoposError, match="f1 < fc"):
        fl.frf_waterbed(loop, 10, 9000, 1)


@pytest.mark.parametrize("k", [0.5, 1.0, 2.0, 3.0, 5.0])
def test_nyquist_stability_from_data_matches_closed_loop_poles(xy, k):
    loop = fl.frf_loop(xy["data"], xy["C"] * k)
    assert fl.nyquist_stable(loop) == an.is_closed_loop_stable(an.sampled_loop(xy["P"], xy["C"] * k, FS))


def test_nyquist_undecided_when_the_data_stop_above_0_db(xy):
    f = np.logspace(0, 1.5, 200)  # 1..32 Hz: |L| > 1 throughout
    loop = fl.frf_loop(_sampled_frf(xy["P"], f), xy["C"])
    assert fl.nyquist_stable(loop) is None
    notes = fl.analyze_frf(loop)["notes"]
    assert any("gain crossover may lie above the data" in n for n in notes)


# --------------------------------------------------------------------------- confidence
def test_confidence_from_coherence_and_variance(xy):
    f, data = xy["f"], xy["data"]
    coh = np.full(f.size, 0.9)
    loop = fl.frf_loop(fl.FrfData(FRF(f, data.frf.response, coherence=coh), FS, averages=4), xy["C"])
    r = fl.relative_uncertainty(loop)
    np.testing.assert_allclose(r, np.sqrt(0.1 / (4 * 0.9)))
    conf = fl.frf_confidence(loop, level=0.95)
    k = np.sqrt(-np.log(0.05))
    m = fl.frf_margins(loop)
    half = np.degrees(np.arcsin(k * r[0]))
    assert conf.phase_margin_deg == pytest.approx((m.phase_margin_deg - half, m.phase_margin_deg + half))
    assert conf.gain_margin_db[0] < m.gain_margin_db < conf.gain_margin_db[1]
    np.testing.assert_allclose(conf.radius, k * r * np.abs(loop.L))
    assert conf.robust_distance < m.stability_margin
    # the variance of the estimate, where given, is used instead of the coherence
    var = (0.01 * np.abs(data.frf.response)) ** 2
    loop_v = fl.frf_loop(fl.FrfData(FRF(f, data.frf.response, coherence=coh, variance=var), FS), xy["C"])
    np.testing.assert_allclose(fl.relative_uncertainty(loop_v), 0.01)
    assert fl.frf_confidence(fl.frf_loop(data, xy["C"])) is None


def test_low_coherence_at_crossover_is_reported(xy):
    f, data = xy["f"], xy["data"]
    coh = np.where((f > 50) & (f < 90), 0.5, 0.99)
    loop = fl.frf_loop(fl.FrfData(FRF(f, data.frf.response, coherence=coh), FS, averages=10), xy["C"])
    out = fl.analyze_frf(loop)
    assert out["confidence"]["min_coherence_near_crossover"] == pytest.approx(0.5)
    assert any("coherence drops to 0.50" in n for n in out["notes"])


# --------------------------------------------------------------------------- files
def test_frf_csv_round_trip(tmp_path, xy):
    f = xy["f"][::10]
    frf = FRF(f, xy["data"].frf.response[::10], np.full(f.size, 0.97), np.full(f.size, 1e-20), "periodic")
    p = fl.write_frf_csv(tmp_path / "p.csv", frf, FS, averages=4)
    back = fl.read_frf_csv(p)
    assert back.fs_hz == FS and back.averages == 4
    np.testing.assert_allclose(back.frf.f_hz, f, rtol=1e-11)
    np.testing.assert_allclose(back.frf.response, frf.response, rtol=1e-10)
    np.testing.assert_allclose(back.frf.coherence, 0.97)
    assert fl.read_frf_csv(p, fs_hz=20_000).fs_hz == 20_000
    with pytest.raises(NanoposError, match="exists"):
        fl.write_frf_csv(p, frf, FS)


def test_frf_csv_magnitude_phase_columns(tmp_path):
    f = np.linspace(1, 100, 20)
    h = 1 / (1 + 1j * f / 10)
    (tmp_path / "m.csv").write_text("f_hz,mag,phase_deg\n" + "\n".join(
        f"{a},{abs(b)},{np.degrees(np.angle(b))}" for a, b in zip(f, h)))
    np.testing.assert_allclose(fl.read_frf_csv(tmp_path / "m.csv").frf.response, h, rtol=1e-9)


@pytest.mark.parametrize("text, match", [
    ("f_hz,re\n1,2\n", "needs columns f_hz and re, im"),
    ("freq,re,im\n1,2,3\n", "needs a column f_hz"),
    ("f_hz,re,im,phase\n" + "".join(f"{i},1,0,0\n" for i in range(1, 10)), "unknown FRF column"),
    ("f_hz,re,im\n" + "".join(f"{10 - i},1,0\n" for i in range(9)), "strictly increasing"),
    ("f_hz,re,im,coherence\n" + "".join(f"{i},1,0,1.5\n" for i in range(1, 10)), r"coherence must hold .* \[0, 1\]"),
    ("# fs = 10\nf_hz,re,im\n" + "".join(f"{i},1,0\n" for i in range(1, 10)), "at least twice the highest"),
    ("f_hz,re,im\n1,1,0\n2,1,0\n", "need 8.."),
    ("f_hz,re,im\n" + "".join(f"{i},nan,0\n" for i in range(1, 10)), "finite"),
])
def test_bad_frf_files_give_one_line_errors(tmp_path, text, match):
    p = tmp_path / "bad.csv"
    p.write_text(text)
    with pytest.raises(NanoposError, match=match) as exc:
        fl.read_frf_csv(p)
    assert "\n" not in str(exc.value)


def test_frf_loop_refuses_bad_arguments(xy):
    with pytest.raises(NanoposError, match="delay in samples needs the loop rate"):
        fl.frf_loop(FRF(xy["f"], xy["data"].frf.response), xy["C"], delay_samples=1)
    with pytest.raises(NanoposError, match="at or above the Nyquist"):
        fl.frf_loop(xy["data"], xy["C"], fs_hz=5000.0)
    with pytest.raises(NanoposError, match="delay must be >= 0"):
        fl.frf_loop(xy["data"], xy["C"], delay_samples=-1)


def test_loop_figure_draws_all_panels(xy):
    loop = fl.frf_loop(xy["data"], xy["C"])
    from nanopos import plot

    fig = plot.loop(loop, title="t")
    assert len(fig.axes) == 4
