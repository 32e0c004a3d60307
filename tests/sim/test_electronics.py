"""Electronics models against their specs: quantizer step, SNR -> noise RMS, THD from a sine."""

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from nanopos.electronics import DAC, CapacitanceProbe, Encoder, ServoAmplifier, quantize
from nanopos.electronics.distortion import harmonic_amplitudes, snr_db, thd_db
from nanopos.electronics.driver import distortion_coefficients
from nanopos.electronics.driver import test_noise_rms as noise_rms_from_snr
from nanopos.errors import NanoposError

FS = 10_000.0


def test_dac_step_is_16_bit_over_plus_minus_10_v():
    dac = DAC.from_params()
    assert dac.step == pytest.approx(20.0 / 65536)  # 305.2 uV
    res = dac.convert([0.0, 1e-4, 2e-4, 9.999, 12.0, -11.0])
    assert res.value[1] == 0.0 and res.value[2] == pytest.approx(dac.step)
    assert res.n_saturated == 2 and res.saturated
    assert res.value[4] == pytest.approx(10.0 - dac.step) and res.value[5] == -10.0
    assert res.peak_request == 12.0


@settings(max_examples=50, deadline=None)
@given(st.floats(-1e-3, 1e-3), st.floats(1e-10, 1e-6))
def test_quantize_error_bounded_by_half_step(x, q):
    assert abs(float(quantize(x, q)) - x) <= q / 2 * (1 + 1e-9) + 1e-18


def test_quantization_noise_rms_is_step_over_sqrt12():
    x = np.random.default_rng(1).uniform(-1e-6, 1e-6, 200_000)
    e = quantize(x, 5e-9) - x
    assert np.std(e) == pytest.approx(5e-9 / math.sqrt(12), rel=0.01)


def test_quantize_rejects_bad_step():
    with pytest.raises(NanoposError):
        quantize(1.0, 0.0)
    with pytest.raises(NanoposError):
        DAC(bits=1)


def test_encoder_jitter_and_step():
    enc = Encoder.from_params()
    x = np.full(100_000, 1.2345e-6)
    y = enc.measure(x, rng=0)
    assert np.allclose(y / 5e-9, np.round(y / 5e-9))  # on the 5 nm grid
    # Fig. 3.7: a clamped stage reads 4 nm RMS including the 5 nm quantization
    assert np.std(y) == pytest.approx(4e-9, rel=0.02)
    assert enc.jitter_rms == pytest.approx(math.sqrt(16e-18 - 25e-18 / 12))
    # thermal expansion: 10 K -> 60 nm less reading over 10 mm (§2.3.2)
    e0 = Encoder(jitter_rms=0.0)
    assert 10e-3 - float(e0.measure(10e-3, delta_t=10.0)) == pytest.approx(60e-9, abs=5e-9)


def test_capacitance_probe_range_and_resolution():
    p = CapacitanceProbe.from_params()
    assert p.step == pytest.approx(50e-6 / 65536)
    y, n_out = p.measure(np.array([0.0, 10e-6, 30e-6, -40e-6]), rng=0)
    assert n_out == 2
    y, _ = p.measure(np.zeros(50_000), rng=1)
    assert np.std(y) == pytest.approx(math.sqrt(1e-18 + p.step ** 2 / 12), rel=0.05)


def test_noise_from_snr_matches_appendix_b_20uV():
    # 19 V peak-to-peak, 110 dB -> 21.2 uV RMS (thesis: "20 uV RMS")
    s = noise_rms_from_snr(19.0 / 2 / math.sqrt(2), 110.0)
    assert s == pytest.approx(21.24e-6, rel=1e-3)
    amp = ServoAmplifier.from_params("voltage")
    assert amp.noise_rms == pytest.approx(s)
    assert ServoAmplifier.from_params("current").noise_rms == pytest.approx(s / 2.2)


def test_distortion_coefficients_hand_calculation():
    c2, c3 = distortion_coefficients(-80.0, 2.0, 0.5)
    h = 1e-4 / math.sqrt(2)
    assert c2 == pytest.approx(2 * h / 2.0) and c3 == pytest.approx(4 * h / 4.0)


def _sine(A, f0=1.0, seconds=20.0, fs=FS):
    t = np.arange(int(seconds * fs)) / fs
    return A * np.sin(2 * np.pi * f0 * t)


def test_snr_and_thd_measured_from_a_known_signal():
    # fundamental 1 V RMS, 2nd harmonic -80 dB, 3rd -86 dB, white noise 10 uV RMS -> SNR 100 dB
    rng = np.random.default_rng(0)
    t = np.arange(200_000) / FS
    A = math.sqrt(2)
    x = A * (np.sin(2 * np.pi * t) + 1e-4 * np.sin(4 * np.pi * t) + 10 ** (-86 / 20) * np.sin(6 * np.pi * t))
    x = x + 10e-6 * rng.standard_normal(t.size)
    assert snr_db(x, FS, 1.0) == pytest.approx(100.0, abs=0.3)
    expect = 10 * math.log10(1e-8 + 10 ** (-8.6))
    assert thd_db(x, FS, 1.0, 50.0) == pytest.approx(expect, abs=0.2)
    h = harmonic_amplitudes(x, FS, 1.0, 50.0)
    assert h[1] == pytest.approx(1.0, rel=1e-3) and h[2] == pytest.approx(1e-4, rel=0.02)


def test_thd_ignores_harmonics_below_noise_floor():
    rng = np.random.default_rng(1)
    x = _sine(1.0) + 1e-3 * rng.standard_normal(200_000)
    assert thd_db(x, FS, 1.0) == float("-inf") or thd_db(x, FS, 1.0) < -100


@pytest.mark.parametrize("mode,thd", [("voltage", -87.0), ("current", -76.0)])
def test_amplifier_snr_and_thd_at_the_appendix_b_test_signal(mode, thd):
    amp = ServoAmplifier.from_params(mode)
    out_amp = 9.5 if mode == "voltage" else 9.5 / abs(complex(2.2, 2 * math.pi * 2.05e-3))
    y = amp.output(_sine(out_amp / amp.gain), FS, rng=0)
    assert snr_db(y, FS, 1.0) == pytest.approx(110.0, abs=0.5)
    assert thd_db(y, FS, 1.0, 50.0) == pytest.approx(thd, abs=0.5)


def test_thd_rises_with_amplitude():
    amp = ServoAmplifier.from_params("voltage", noise=False)
    lo = thd_db(amp.output(_sine(0.5), FS), FS, 1.0)
    hi = thd_db(amp.output(_sine(3.0), FS), FS, 1.0)
    assert hi > lo + 10


def test_amplifier_bandwidth_and_gain():
    import control

    for mode, g, bw in (("voltage", 5.0, 1e4), ("current", 1.0, 1e3)):
        tf = ServoAmplifier.from_params(mode).transfer_function()
        assert control.dcgain(tf) == pytest.approx(g)
        assert abs(tf(2j * math.pi * bw)) == pytest.approx(g / math.sqrt(2), rel=1e-9)


def test_amplifier_rejects_bad_mode():
    with pytest.raises(NanoposError, match="mode"):
        ServoAmplifier.from_params("pwm")
    with pytest.raises(NanoposError):
        ServoAmplifier.from_params("current", calibration="ch3")
