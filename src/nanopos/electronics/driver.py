"""Linear servo amplifier of Appendix B (MP111 power op-amp), voltage and current mode.

Model (per mode), input command u [V] -> output [V in voltage mode, A in current mode]::

    y = G * H(s) [ u + c2 u^2 + c3 u^3 ] + n(t)

* ``G`` and the first-order bandwidth ``H(s) = w_b / (s + w_b)``: 5 V/V and about 10 kHz in
  voltage mode, 1 A/V and 1 kHz in current mode (§3.2, §2.3, Appendix B, Fig. B.2);
* the static polynomial gives the harmonic distortion.  It is calibrated so that at the
  Appendix B test signal (1 Hz, 19 V peak-to-peak across the 2.2 ohm, 2.05 mH test coil)
  the THD equals -87 dB (voltage mode) or -76 dB (current mode), split between the 2nd and
  3rd harmonic by ``second_harmonic_share``.  The 2nd harmonic then grows as A and the 3rd as
  A^2: THD rises with amplitude, as Appendix B and §5.3 observe;
* ``n(t)`` is white Gaussian output noise whose RMS follows from SNR = 110 dB at the test
  signal: sigma = (19 V / (2 sqrt 2)) / 10^(110/20) = 21.2 uV (thesis: "20 uV RMS"); in
  current mode the same voltage noise across the 2.2 ohm coil, i.e. a current noise of
  sigma/2.2 ohm.  The noise is white up to the simulation's Nyquist frequency.

Ratings: 20 W (§2.3) and the 25 V supply limit (§2.3.1) are checked by
:meth:`ServoAmplifier.check_limits`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import control
import numpy as np
from scipy import signal

from nanopos import params
from nanopos.errors import NanoposError

MODES = ("voltage", "current")
CALIBRATIONS = ("appendix_b", "ch3")


@dataclass(frozen=True)
class ServoAmplifier:
    """One operating mode of the servo amplifier (all values SI).

    mode: "voltage" (output V) or "current" (output A); gain [V/V or A/V]; bandwidth [Hz];
    noise_rms: output noise RMS [V or A]; c2 [1/V], c3 [1/V^2]: input-referred distortion
    polynomial; power_rating [W]; voltage_limit [V].  Left as None, the two ratings are the
    ``power_rating`` and ``supply_voltage_limit`` of the bundled driver set (20 W, 25 V).

    Attributes
    ----------
    mode : {"voltage", "current"}
        Operating mode: output in V (voltage mode) or A (current mode).
    gain : float
        Gain G [V/V in voltage mode, A/V in current mode], > 0.
    bandwidth : float
        First-order bandwidth f_b [Hz], > 0 (w_b = 2 pi f_b).
    noise_rms : float
        White output noise RMS [V or A], >= 0.
    c2 : float
        Second-order coefficient of the input-referred distortion polynomial [1/V].
    c3 : float
        Third-order coefficient of the input-referred distortion polynomial [1/V^2].
    power_rating : float or None
        Power rating [W], > 0 (inf: no rating); None: ``power_rating`` of the bundled driver set.
    voltage_limit : float or None
        Supply voltage limit [V], > 0 (inf: no limit); None: ``supply_voltage_limit`` of the
        bundled driver set.

    Raises
    ------
    NanoposError
        If ``mode`` is unknown, ``gain``, ``bandwidth`` or a rating is not positive, or
        ``noise_rms`` is negative or not finite.
    """

    mode: str
    gain: float
    bandwidth: float
    noise_rms: float
    c2: float
    c3: float
    power_rating: float | None = None
    voltage_limit: float | None = None

    def __post_init__(self):
        if self.power_rating is None or self.voltage_limit is None:
            dr = params.bundled("driver")
            if self.power_rating is None:
                object.__setattr__(self, "power_rating", dr.value("power_rating"))
            if self.voltage_limit is None:
                object.__setattr__(self, "voltage_limit", dr.value("supply_voltage_limit"))
        if self.mode not in MODES:
            raise NanoposError(f"amplifier mode must be one of {', '.join(MODES)}, got {self.mode!r}")
        for name in ("gain", "bandwidth", "power_rating", "voltage_limit"):
            v = getattr(self, name)
            unrated = name in ("power_rating", "voltage_limit") and v == math.inf   # inf: no rating
            if not (v > 0 and (math.isfinite(v) or unrated)):
                raise NanoposError(f"amplifier {name} must be positive and finite (ratings may be inf: "
                                   f"none), got {v!r}")
        if not (self.noise_rms >= 0 and math.isfinite(self.noise_rms)):
            raise NanoposError(f"amplifier noise_rms must be >= 0, got {self.noise_rms!r}")

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_params(cls, mode: str = "voltage", calibration: str = "appendix_b",
                    noise: bool = True, distortion: bool = True, ps=None) -> "ServoAmplifier":
        """The Appendix B amplifier in ``mode`` with the parameters of the driver set ``ps``.

        ``ps`` defaults to the bundled thesis set ``driver``.
        ``calibration="appendix_b"`` sets the THD at the Appendix B test signal (-87/-76 dB);
        ``"ch3"`` sets -90 dB at the 15 V amplitude of §3.3 (voltage mode only).

        Parameters
        ----------
        mode : {"voltage", "current"}
            Operating mode (default ``"voltage"``).
        calibration : {"appendix_b", "ch3"}
            THD calibration (default ``"appendix_b"``; ``"ch3"`` only in voltage mode).
        noise : bool
            Include the output noise (SNR calibration); False: ``noise_rms = 0``.
        distortion : bool
            Include the distortion polynomial; False: ``c2 = c3 = 0``.
        ps : ParameterSet, optional
            Driver parameter set (default: the bundled thesis set ``driver``).

        Returns
        -------
        ServoAmplifier

        Raises
        ------
        NanoposError
            If ``mode`` or ``calibration`` is unknown, or ``"ch3"`` is asked for in current mode.
        """
        if mode not in MODES:
            raise NanoposError(f"amplifier mode must be one of {', '.join(MODES)}, got {mode!r}")
        if calibration not in CALIBRATIONS:
            raise NanoposError(f"THD calibration must be one of {', '.join(CALIBRATIONS)}, got {calibration!r}")
        ps = params.resolve(ps, "driver")
        gain = ps.value(f"{mode}_mode_gain")
        bw = ps.value(f"{mode}_mode_bandwidth")
        v_test_amp = ps.value("test_signal_pp") / 2.0
        r_load = ps.value("test_load_resistance")
        l_load = ps.value("test_load_inductance")
        f_test = ps.value("test_frequency")
        z_load = abs(complex(r_load, 2 * math.pi * f_test * l_load))
        sigma_v = test_noise_rms(v_test_amp / math.sqrt(2), ps.value("snr_db"))
        if mode == "voltage":
            out_amp, sigma = v_test_amp, sigma_v
        else:
            out_amp, sigma = v_test_amp / z_load, sigma_v / r_load
        thd = ps.value(f"thd_{mode}_mode_db")
        if calibration == "ch3":
            if mode != "voltage":
                raise NanoposError("the §3.3 THD calibration applies to the voltage mode only")
            thd, out_amp = ps.value("thd_ch3_db"), ps.value("thd_ch3_amplitude")
        c2, c3 = distortion_coefficients(thd, out_amp / gain, ps.value("second_harmonic_share"))
        return cls(mode, gain, bw, sigma if noise else 0.0, c2 if distortion else 0.0,
                   c3 if distortion else 0.0, ps.value("power_rating"), ps.value("supply_voltage_limit"))

    # ------------------------------------------------------------------ model
    def transfer_function(self) -> control.TransferFunction:
        """Small-signal G w_b/(s + w_b) [V/V or A/V] (Fig. B.2 analog)."""
        wb = 2 * math.pi * self.bandwidth
        return control.tf([self.gain * wb], [1.0, wb])

    def distort(self, u) -> np.ndarray:
        """Static distortion u + c2 u^2 + c3 u^3 of the command ``u`` [V]."""
        u = np.asarray(u, dtype=float)
        return u + self.c2 * u * u + self.c3 * u * u * u

    @property
    def input_noise_rms(self) -> float:
        """Output noise referred to the command [V]."""
        return self.noise_rms / self.gain

    def output(self, u, fs: float, rng: np.random.Generator | int | None = None) -> np.ndarray:
        """Output samples [V or A] for the command samples ``u`` [V] held over 1/fs (ZOH).

        The low-pass is discretised exactly (ZOH) at ``fs`` [Hz]; noise is added at the output.

        Parameters
        ----------
        u : array_like
            Command samples [V].
        fs : float
            Sample rate [Hz], > 0.
        rng : numpy.random.Generator or int or None
            Random generator or seed for the noise (None: fresh entropy).

        Returns
        -------
        numpy.ndarray, same shape as ``u``
            Output samples [V in voltage mode, A in current mode].

        Raises
        ------
        NanoposError
            If ``fs`` is not positive.
        """
        if not fs > 0:
            raise NanoposError(f"sample rate must be positive [Hz], got {fs!r}")
        u = np.asarray(u, dtype=float)
        a = math.exp(-2 * math.pi * self.bandwidth / fs)
        y = self.gain * signal.lfilter([0.0, 1.0 - a], [1.0, -a], self.distort(u))
        if self.noise_rms > 0:
            rng = np.random.default_rng(rng)
            y = y + self.noise_rms * rng.standard_normal(u.shape)
        return y

    def check_limits(self, voltage, current, resistance: float) -> dict:
        """Peak output voltage [V] and coil dissipation i^2 R [W] against the ratings.

        Parameters
        ----------
        voltage : array_like
            Output voltage samples [V].
        current : array_like
            Coil current samples [A].
        resistance : float
            Coil resistance R [ohm].

        Returns
        -------
        dict
            ``peak_voltage_v`` [V], ``peak_power_w`` and ``mean_power_w`` [W],
            ``voltage_limit_v`` [V], ``power_rating_w`` [W], and the flags
            ``voltage_exceeded`` and ``power_exceeded`` (bool).
        """
        voltage = np.asarray(voltage, dtype=float)
        current = np.asarray(current, dtype=float)
        p = current ** 2 * resistance
        out = {"peak_voltage_v": float(np.max(np.abs(voltage))) if voltage.size else 0.0,
               "peak_power_w": float(np.max(p)) if p.size else 0.0,
               "mean_power_w": float(np.mean(p)) if p.size else 0.0,
               "voltage_limit_v": self.voltage_limit, "power_rating_w": self.power_rating}
        out["voltage_exceeded"] = out["peak_voltage_v"] > self.voltage_limit
        out["power_exceeded"] = out["peak_power_w"] > self.power_rating
        return out


def test_noise_rms(signal_rms: float, snr: float) -> float:
    """Noise RMS [same unit] for a signal RMS and an SNR [dB]: signal_rms / 10^(SNR/20).

    Parameters
    ----------
    signal_rms : float
        Signal RMS [any unit, e.g. V].
    snr : float
        Signal-to-noise ratio [dB].

    Returns
    -------
    float
        Noise RMS [unit of ``signal_rms``].
    """
    return signal_rms / 10 ** (snr / 20.0)


def distortion_coefficients(thd: float, amplitude: float, second_share: float = 0.5) -> tuple[float, float]:
    """Coefficients (c2 [1/V], c3 [1/V^2]) of u + c2 u^2 + c3 u^3 giving ``thd`` [dB] at amplitude [V].

    For u = A sin(wt): the 2nd harmonic amplitude is c2 A^2 / 2 and the 3rd c3 A^3 / 4, so
    relative to A they are h2 = c2 A / 2 and h3 = c3 A^2 / 4; THD^2 = h2^2 + h3^2 with
    h2^2 = share * THD^2.

    Parameters
    ----------
    thd : float
        Total harmonic distortion [dB] at the calibration amplitude.
    amplitude : float
        Calibration amplitude A of the command sine [V], > 0.
    second_share : float
        Share of THD^2 carried by the 2nd harmonic, in [0, 1] (default 0.5).

    Returns
    -------
    tuple of float
        ``(c2, c3)`` [1/V], [1/V^2].

    Raises
    ------
    NanoposError
        If ``second_share`` is outside [0, 1] or ``amplitude`` is not positive.
    """
    if not (0.0 <= second_share <= 1.0):
        raise NanoposError(f"second-harmonic share must be within [0, 1], got {second_share!r}")
    if not amplitude > 0:
        raise NanoposError(f"calibration amplitude must be positive [V], got {amplitude!r}")
    t = 10 ** (thd / 20.0)
    h2 = t * math.sqrt(second_share)
    h3 = t * math.sqrt(1.0 - second_share)
    return 2.0 * h2 / amplitude, 4.0 * h3 / amplitude ** 2
