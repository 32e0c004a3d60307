"""Stability verdict on FRF data whose lines do not resolve a lightly damped mode (user report).

The user's stage: voice coil, 0.3 kg on a 4 kN/m flexure (18.38 Hz, zeta = 0.01, half-power
width 0.37 Hz), 8 N/A, 1 A/V current amplifier (10 kHz bandwidth), 10 kHz loop, 1 sample
delay; the controller ``nanopos control shape --system`` designs for 150 Hz / 40 deg.  Its
FRF measured with a 2 s excitation period has 0.5 Hz lines: the mode sits on one or two lines.
"""

import control
import numpy as np
import pytest

from nanopos.cli import control as cli
from nanopos.cli.main import main
from nanopos.control import analysis as an
from nanopos.control import frf_loop as fl
from nanopos.control import shaping as sh
from nanopos.errors import NanoposError
from nanopos.identify.frf import FRF

FS = 10_000.0
M, K, ZETA, KT = 0.3, 4000.0, 0.01, 8.0


def _plant():
    c = 2 * ZETA * np.sqrt(K * M)
    return control.tf([KT], [M, c, K]) * control.tf([1.0], [1 / (2 * np.pi * 1e4), 1.0])


def _controller():
    """The model design of ``control shape --system`` (150 Hz, 40 deg, 1 sample delay)."""
    return sh.Controller((sh.Block.make("weak_integrator", f_hz=30.0),
                          sh.Block.make("lead", f_hz=180.1, ratio=14.45)), 37710.3)


def _frf(df_hz: float, rotate_18p5_deg: float = 0.0) -> fl.FrfData:
    """Exact sampled FRF (ZOH, 1 sample delay) on lines df_hz apart, 1-1000 Hz.

    ``rotate_18p5_deg`` turns the 18.5 Hz line, as leakage from an undecayed transient does
    on the lines next to the mode (the twin's measured FRF is off by 100+ deg there).
    """
    Pd = control.sample_system(an.conditioned_ss(_plant()), 1 / FS, "zoh")
    f = np.arange(1.0, 1000.0 + df_hz / 2, df_hz)
    h = an.freqresp(Pd, f) * np.exp(-2j * np.pi * f / FS)
    h = np.where(np.isclose(f, 18.5), h * np.exp(1j * np.radians(rotate_18p5_deg)), h)
    return fl.FrfData(FRF(f, h, np.full(f.size, 0.999), None, "exact"), FS, averages=4)


def test_the_model_loop_is_stable():
    L = an.sampled_loop(_plant(), _controller().ss(), FS, "tustin", 1)
    m = an.loop_margins(L)
    assert m.closed_loop_stable is True
    assert m.phase_margin_deg == pytest.approx(40.0, abs=0.1)
    assert m.upper_gain_margin_db == pytest.approx(16.1, abs=0.1)
    assert m.lower_gain_margin_db == pytest.approx(-18.0, abs=0.1)


def test_half_hz_lines_do_not_resolve_the_mode():
    loop = fl.frf_loop(_frf(0.5), _controller().ss())
    res = fl.winding_resolution(loop.f_hz, loop.L)
    assert res.reliable is False
    assert res.max_step_hz == (18.0, 18.5) and res.max_step_deg == pytest.approx(96.8, abs=0.1)
    assert res.steep_steps == 1 and res.narrow_peaks_hz == (18.5,)
    assert fl.nyquist_crossings(loop)[0] == 0  # right here by luck of the line placement ...
    stable, why = fl.nyquist_verdict(loop)
    assert stable is None  # ... but not trusted
    assert why.startswith("Nyquist count unreliable: L and 1+L turn by 97 deg or more between the adjacent lines 18 and "
                          "18.5 Hz, more than 90 deg; the |L| peak at 18.5 Hz is narrower than 2 line spacings")
    assert "0.5 Hz apart there, a 2 s excitation period" in why and "longer excitation period" in why


def test_a_leaked_line_gave_a_false_no_and_now_gives_unknown():
    loop = fl.frf_loop(_frf(0.5, rotate_18p5_deg=-100.0), _controller().ss())
    assert fl.nyquist_crossings(loop)[0] == -1  # nonzero: what the old verdict read as "closed loop stable NO"
    out = fl.analyze_frf(loop)
    assert out["closed_loop_stable"] is None
    assert out["nyquist_max_line_step_deg"] == pytest.approx(163.2, abs=0.1)
    assert out["nyquist_max_line_step_hz"] == [18.0, 18.5]
    assert out["stability_note"].startswith("Nyquist count unreliable: L and 1+L turn by 163 deg")


def test_fine_lines_resolve_the_mode_and_decide():
    loop = fl.frf_loop(_frf(0.05), _controller().ss())  # a 20 s period: 7 lines in the half-power band
    res = fl.winding_resolution(loop.f_hz, loop.L)
    assert res.reliable is True and res.narrow_peaks_hz == () and res.reason == ""
    assert res.max_step_deg < 30.0
    assert fl.nyquist_verdict(loop) == (True, "")
    with pytest.raises(Exception, match=r"in \(0, 180\) deg"):
        fl.winding_resolution(loop.f_hz, loop.L, max_step_deg=180.0)


def test_shape_does_not_reject_a_design_for_an_unreliable_verdict():
    res = sh.shape(_frf(0.5, rotate_18p5_deg=-100.0), 150.0, 40.0)
    assert res.violations == () and res.met
    assert len(res.unverified) == 1 and res.unverified[0].startswith("Nyquist count unreliable")
    a = res.achieved
    assert a["phase_margin_deg"] == pytest.approx(40.0, abs=0.1)
    assert a["s_peak_db"] == pytest.approx(3.4, abs=0.1)
    assert a["closed_loop_stable"] is None
    table = sh.design_table(res)
    assert table["met"] is True and table["verified"] is False and table["unverified"] == list(res.unverified)
    # the design is stable on the model
    L = an.sampled_loop(_plant(), res.controller.ss(), FS, "tustin", 1)
    assert an.is_closed_loop_stable(L)


def test_unverified_stability_costs_no_penalty():
    t = sh.ShapeTargets(150.0, 40.0)
    a = {"phase_margin_deg": 40.0, "gain_margin_db": 10.0, "s_peak_db": 3.0, "hf_gain_db": 0.0}
    assert sh._penalty({**a, "closed_loop_stable": None}, t) == 0.0
    assert sh._penalty({**a, "closed_loop_stable": False}, t) == 10.0
    # an unreliable count that says unstable is not discarded, but a count that says stable wins
    assert sh._penalty({**a, "closed_loop_stable": None, "nyquist_net": 1}, t) == sh.UNVERIFIED_PENALTY == 1.0
    assert sh._penalty({**a, "closed_loop_stable": None, "nyquist_net": 0}, t) == 0.0


def test_a_single_outlier_line_does_not_withhold_the_verdict():
    """One line raised 1.6x (mains pickup, |L| = 3.7 far from -1) was called an unresolved mode."""
    f = np.arange(1.0, 2000.0, 1.0)
    s = 2j * np.pi * f
    L = 2 * np.pi * 100 / s * (1 + s / (2 * np.pi * 30)) / (s / (2 * np.pi * 30)) * np.exp(-s * 1e-4)
    ones = np.ones_like(L)
    assert fl.nyquist_verdict(fl.FrfLoop(f, L, ones, ones))[0] is True
    L[49] *= 1.6
    assert fl.winding_resolution(f, L).reliable and fl.nyquist_verdict(fl.FrfLoop(f, L, ones, ones))[0] is True
    with pytest.raises(NanoposError, match="two or more lines"):
        fl.winding_resolution([1.0], [2 + 0j])


def test_analyze_text_labels_margins_distance_and_verdict(capsys, tmp_path):
    data = _frf(0.5, rotate_18p5_deg=-100.0)
    csv = fl.write_frf_csv(tmp_path / "frf.csv", data.frf, FS, averages=4)
    ctl = tmp_path / "c.toml"
    sh.write_controller_file(ctl, sh.controller_spec(_controller(), "s", FS))
    assert main(["control", "analyze", "--frf", str(csv), "--controller", str(ctl), "--delay-samples", "0"]) == 0
    out = capsys.readouterr().out.splitlines()
    line = {x[:21].strip(): x[22:] for x in out if len(x) > 22}
    assert line["gain margin (upper)"].startswith("16.1 dB at 65")
    assert "(gain increase that puts L on -1, the nearest to instability)" in line["gain margin (upper)"]
    assert line["gain margin (lower)"].startswith("-18.0 dB at 41.")
    assert "gain reduction that puts L on -1: conditionally stable)" in line["gain margin (lower)"]
    assert line["closed loop stable"].startswith("unknown: Nyquist count unreliable: L and 1+L turn by 163 deg")
    assert "NO" not in line["closed loop stable"]
    rd = line["robust distance to -1"]
    assert "(min over f of |1+L| less the 95 % disk radius, linear, in units of L; modulus margin" in rd


def test_gain_margin_lines_say_none_for_a_missing_margin():
    s = control.tf("s")
    a = sh.loop_summary(200 / (s * (s + 10) * (s + 100)))  # 1/|L| = 550 at sqrt(1000) rad/s; none with |L| > 1
    assert a["lower_gain_margin_db"] == float("-inf")
    up, lo = cli.gain_margin_lines(a)
    assert up.startswith("gain margin (upper)   54.8 dB at 5.0 Hz (gain increase that puts L on -1)")
    assert lo == ("gain margin (lower)   none (no phase crossover with |L| > 1: no gain reduction puts L on -1)")
