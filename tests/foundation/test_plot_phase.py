"""Bode and identification plots of a user's voice-coil stage (0.3 kg, 4 kN/m, zeta 0.01, 8 N/A,
1 A/V current drive, 10 kHz loop, one sample of delay): the plotted phase data, not pixels."""

import control
import numpy as np
import pytest

import nanopos.plot as nplot
from nanopos.control.analysis import freqresp
from nanopos.control.shaping import sampled_or_continuous_loop
from nanopos.identify.fit import FitResult
from nanopos.identify.frf import FRF

FS = 10e3
M, K, ZETA, KT = 0.3, 4e3, 0.01, 8.0


def _stage():
    """P [m/V] of the stage (current drive 1 A/V: F = 8 N per V) and a lead controller C [V/m]."""
    w0 = np.sqrt(K / M)
    P = control.tf([KT / M], [1.0, 2 * ZETA * w0, w0 ** 2])
    wz, wp, wi = 2 * np.pi * 70, 2 * np.pi * 600, 2 * np.pi * 40
    C0 = control.tf([1, wi], [1, 0]) * control.tf([1, wz], [1, wp]) ** 2
    wc = 2 * np.pi * 200
    g = 1 / abs(freqresp(P * C0, wc / (2 * np.pi)))
    return P, g * C0


def _phase_line(fig, gid="phase-L"):
    ap = fig.axes[1]
    return next(ln for ln in ap.get_lines() if ln.get_gid() == gid), ap


@pytest.mark.parametrize("given", ["pair", "loop"])
def test_loop_phase_is_continuous_from_the_low_frequency_end(given):
    """The phase was wrapped into (-360, 0]: it left the panel below -360 deg and a line jumped
    from 0 to -180 deg between 2.8 and 5 kHz (one sample of delay near Nyquist)."""
    P, C = _stage()
    if given == "pair":
        fig = nplot.loop((P, C), FS, delay_samples=1)
    else:
        fig = nplot.loop(sampled_or_continuous_loop(P, C, FS, 1))
    line, ap = _phase_line(fig)
    f, ph = line.get_xdata(), line.get_ydata()
    assert np.all(np.isfinite(ph))
    assert np.max(np.abs(np.diff(ph))) < 180.0                  # no connecting jump
    assert -90.0 < ph[0] < -85.0           # the integrator at the low end (its zero at 40 Hz adds a little)
    # near Nyquist: the mode's -180, the lead, ZOH + one sample of delay: past -360, continuously
    hi = f > 4000
    assert np.all(ph[hi] < -360.0) and ph[-1] > -720.0
    lo, top = ap.get_ylim()
    assert lo <= np.min(ph) and top >= np.max(ph) and lo % 90 == 0 and top % 90 == 0
    # it is the phase of L, only on another branch
    L = nplot.loop_response((P, C), FS, 1)["L"]
    assert np.allclose(np.angle(np.exp(1j * np.radians(ph)) / L), 0.0, atol=1e-9)

def test_loop_of_a_model_pair_draws_p_and_c():
    """docs/control.md promises P and C with L; for a model loop only L was drawn."""
    P, C = _stage()
    fig = nplot.loop((P, C), FS, delay_samples=1)
    am = fig.axes[0]
    labels = [ln.get_label() for ln in am.get_lines()]
    assert "P [dB m/V]" in labels and "C [dB V/m]" in labels
    f = _phase_line(fig)[0].get_xdata()
    p_db = next(ln for ln in am.get_lines() if ln.get_label() == "P [dB m/V]").get_ydata()
    k = 0
    # the low end (1.8 Hz), far below the 18.4 Hz mode: |P| ~ KT / K = 2 mm/V (the ZOH changes nothing)
    assert f[k] < 2.0
    assert p_db[k] == pytest.approx(20 * np.log10(abs(freqresp(P, f[k]))), abs=0.01)
    assert p_db[k] == pytest.approx(20 * np.log10(KT / K), abs=0.2)
    ph_p = _phase_line(fig, "phase-P")[0].get_ydata()
    assert abs(ph_p[k]) < 1.0 and np.max(np.abs(np.diff(ph_p))) < 180.0
    # a loop given whole has no parts to draw
    solo = nplot.loop(sampled_or_continuous_loop(P, C, FS, 1))
    assert [ln.get_label() for ln in solo.axes[0].get_lines()][0] == "L = P C"
    assert "P [dB m/V]" not in [ln.get_label() for ln in solo.axes[0].get_lines()]


def test_loop_phase_deg_branch():
    """First value into (-270, 90]: 0 for a loop with DC gain, -180 for a double integrator."""
    f = np.geomspace(1, 1e3, 200)
    s = 2j * np.pi * f
    ph, lim = nplot.loop_phase_deg(10.0 / (1 + s / 1e5))
    assert ph[0] == pytest.approx(0.0, abs=1.0) and lim == (-90.0, 0.0)
    ph, _ = nplot.loop_phase_deg(1e4 / s ** 2)
    assert ph[0] == pytest.approx(-180.0, abs=1e-6)


def _measured():
    """The stage's FRF 1..1000 Hz at 0.5 Hz resolution with a 108 us delay, as measured: one noisy
    point in the resonance's phase drop makes np.unwrap of the data take the step the other way,
    and everything after it sits 360 deg off the fit."""
    f = np.arange(1.0, 1000.0 + 1e-9, 0.5)
    P, _ = _stage()
    h = freqresp(P, f) * np.exp(-2j * np.pi * f * 108e-6)
    rng = np.random.default_rng(3)
    h = h * (1 + 0.01 * (rng.normal(size=f.size) + 1j * rng.normal(size=f.size)))
    k = np.flatnonzero(np.angle(h) < -np.pi / 2)[0]              # the first point past the mode
    h[k] = abs(h[k]) * np.exp(1j * (np.angle(h[k - 1]) - np.radians(200.0)))
    return FRF(f, h, np.ones_like(f), method="periodic"), P

def test_frf_data_phase_follows_the_fit_branch():
    """Past the resonance the data sat at about -540 deg and the fit at -180 deg."""
    frf, P = _measured()
    naive = np.degrees(np.unwrap(np.angle(frf.response)))
    assert naive[frf.f_hz > 100][0] > 90.0                      # the old way: 360 deg off
    fit = FitResult(P, delay_s=108e-6, method="sk", orders=(0, 2))
    fig = nplot.frf(frf, fit, reference=P, reference_label="prior model")
    ap = fig.axes[1]
    lines = {ln.get_gid(): ln for ln in ap.get_lines()}
    dots = lines["phase-data"].get_ydata()
    fit_ph = np.interp(frf.f_hz, lines["phase-fit"].get_xdata(), lines["phase-fit"].get_ydata())
    ref_ph = np.interp(frf.f_hz, lines["phase-reference"].get_xdata(), lines["phase-reference"].get_ydata())
    above = frf.f_hz > 100
    assert np.max(np.abs(dots[above] - fit_ph[above])) < 10.0
    assert -190.0 < np.median(dots[above & (frf.f_hz < 200)]) < -170.0
    assert np.max(np.abs(dots - fit_ph)) <= 180.0
    assert abs(fit_ph[0]) < 1.0 and np.max(np.abs(np.diff(lines["phase-fit"].get_ydata()))) < 180.0
    # the prior (no delay) on the same branch: -180 deg after the mode, not -540
    assert -185.0 < np.median(ref_ph[above & (frf.f_hz < 200)]) < -175.0
    legend = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert legend == ["data (periodic)", "fit 0/2 (sk), delay 108 us", "prior model"]


def test_frf_without_a_model_unwraps_from_the_low_end():
    frf, _ = _measured()
    fig = nplot.frf(frf)
    dots = next(ln for ln in fig.axes[1].get_lines() if ln.get_gid() == "phase-data").get_ydata()
    assert abs(dots[0]) < 5.0


def test_noisy_lines_far_below_crossover_do_not_stretch_the_phase_axis():
    """Unwrapped noise above the noise floor random-walked: an axis of -1890..9990 deg, crossover flat."""
    from nanopos.plot import loop_phase_deg

    rng = np.random.default_rng(0)
    f = np.arange(1, 5000, 1.0)
    L = 3e4 / (1j * f) ** 2 * np.exp(-2j * np.pi * f / 1e4) + (rng.normal(size=f.size)
                                                                + 1j * rng.normal(size=f.size)) * 0.01
    ph, (lo, hi) = loop_phase_deg(L)
    near = np.abs(L) >= 0.1
    assert hi - lo <= 1080.0 and lo <= np.nanmin(ph[near]) and np.nanmax(ph[near]) <= hi
    assert np.nanmax(ph) - np.nanmin(ph) > 1080.0            # the data do wander; the axis frames the loop
