"""Non-repeatable disturbances of the rigs: spectra and seeded, vectorised generators.

Shared by both digital twins (:mod:`nanopos.sim.twin`); every generator takes a
:class:`numpy.random.Generator` and returns a whole record at once (spectral shaping by FFT,
no loop per sample).  Spectra are *one-sided* power spectral densities S(f) [unit^2/Hz]
with the variance sigma^2 = int_0^{fs/2} S(f) df.

* :func:`floor_vibration_psd` / :func:`floor_vibration` - relative stage/read-head motion
  caused by table vibration, an output disturbance [m];
* :func:`amplifier_noise_psd` / :func:`amplifier_noise` - white floor (Appendix B SNR) plus
  a 1/f part below a corner frequency [V or A];
* :func:`amplifier_noise_power_factor` - the noise level as a function of the delivered
  electrical power (§2.3, §5.3: noise grows with power);
* :func:`sensor_jitter` - white encoder interpolation jitter [m] (§3.3, Fig. 3.7);
* :func:`scale_expansion_drift` - encoder reading error of a scale warming along a
  temperature ramp [m] (§2.3.2).

Where the thesis gives no spectrum, the shape is an assumption stated in the docstring; the
levels and their sources are in the system files (``[disturbances]``) and in
docs/thesis-notes.md, section "Disturbance model and calibration".
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from nanopos.errors import NanoposError


def _check(n: int, fs: float) -> None:
    if not (isinstance(n, (int, np.integer)) and n >= 0) or not (fs > 0 and math.isfinite(fs)):
        raise NanoposError(f"need n >= 0 samples and fs > 0 Hz, got n={n!r}, fs={fs!r}")


def rms_of_psd(psd, fs: float, n: int = 1 << 16) -> float:
    """RMS [unit] of a one-sided PSD callable ``psd(f)`` [unit^2/Hz] over 0..fs/2.

    sigma^2 = int_0^{fs/2} S(f) df, evaluated on the FFT grid of an ``n``-sample record
    (the same grid the generators use, so it is the generators' expected RMS).

    Parameters
    ----------
    psd : callable
        ``psd(f_hz) -> S`` [unit²/Hz], one-sided, vectorised over f [Hz].
    fs : float
        Sample rate [Hz].
    n : int
        Record length that sets the frequency grid [samples].

    Returns
    -------
    float
        RMS [unit].
    """
    f = np.fft.rfftfreq(n, 1.0 / fs)
    s = psd(f)
    w = np.full(f.size, fs / n)
    w[0] = 0.0                                   # the generators draw no DC
    if n % 2 == 0:
        w[-1] *= 0.5                             # the Nyquist bin is half as wide
    return math.sqrt(float(np.sum(s * w)))


def shaped_noise(n: int, fs: float, psd, rng: np.random.Generator, channels: int | None = None) -> np.ndarray:
    """Gaussian record(s) [unit] with the one-sided PSD ``psd(f)`` [unit^2/Hz], by FFT shaping.

    Each frequency bin k (0 < f_k < fs/2) gets X_k = N sqrt(S(f_k) df / 2) Z_k with Z_k complex
    unit-variance Gaussian, df = fs/N; x = irfft(X) then has E[x^2] = sum S(f_k) df (the
    periodogram of x is S on average).  DC is zero.  Returns (n,) or (n, channels).

    Parameters
    ----------
    n : int
        Number of samples.
    fs : float
        Sample rate [Hz].
    psd : callable
        ``psd(f_hz) -> S`` [unit²/Hz], one-sided, vectorised over f [Hz].
    rng : numpy.random.Generator
        Random generator.
    channels : int, optional
        Number of channels; None: a 1-D record.

    Returns
    -------
    numpy.ndarray
        Shape (n,) or (n, channels), in [unit].

    Raises
    ------
    NanoposError
        If ``n`` or ``fs`` is invalid, or the PSD is negative or not finite above 0 Hz.
    """
    _check(n, fs)
    m = 1 if channels is None else int(channels)
    if n == 0:
        return np.zeros(n) if channels is None else np.zeros((n, m))
    f = np.fft.rfftfreq(n, 1.0 / fs)
    s = np.asarray(psd(f), dtype=float)
    if s.shape != f.shape or np.any(~np.isfinite(s[1:])) or np.any(s[1:] < 0):
        raise NanoposError("a PSD must be finite and >= 0 at every frequency above 0 Hz")
    amp = n * np.sqrt(s * (fs / n) / 2.0)
    amp[0] = 0.0
    z = (rng.standard_normal((m, f.size)) + 1j * rng.standard_normal((m, f.size))) / math.sqrt(2.0)
    if n % 2 == 0:                               # the Nyquist bin is real, unit variance
        z[:, -1] = math.sqrt(2.0) * z[:, -1].real
    x = np.fft.irfft(z * amp, n=n, axis=1)
    return x[0] if channels is None else np.ascontiguousarray(x.T)


# ---------------------------------------------------------------------------- floor vibration
def floor_vibration_shape(f, corner: float, highpass: float, order: float) -> np.ndarray:
    """Normalised shape h(f) [-] of the relative stage/read-head floor-vibration PSD.

    h(f) = (f/f_hp)^2 / (1 + (f/f_hp)^2)  x  1 / (1 + (f/f_c)^(2 m)).

    Assumed shape (the thesis gives no vibration spectrum; §1.7: "an isolation table in a
    less-than-ideal laboratory environment"): above its mount resonance f_hp a pneumatic table
    top moves as the floor filtered by a 2nd-order isolator, displacement PSD ~ f^-4; below
    the stage's first mode f_c the flexure's base-excitation transmissibility (relative motion
    / table motion) rises as (f/f_c)^4.  Their product is flat between f_hp and f_c and falls
    as f^-4 (m = 2) above f_c.  The resonant peak at f_c is left out (its height depends on
    the stage damping, which the loop changes).

    Parameters
    ----------
    f : float or array_like
        Frequencies [Hz].
    corner : float
        Corner f_c (the stage's first mode) [Hz].
    highpass : float
        Table mount resonance f_hp [Hz].
    order : float
        Roll-off order m above f_c [-].

    Returns
    -------
    numpy.ndarray
        h(f) [-], same shape as ``f``.
    """
    f = np.asarray(f, dtype=float)
    hp = (f / highpass) ** 2 / (1.0 + (f / highpass) ** 2)
    return hp / (1.0 + (f / corner) ** (2.0 * order))


def floor_vibration_psd(f, rms: float, fs: float, corner: float, highpass: float, order: float = 2.0) -> np.ndarray:
    """One-sided PSD [m^2/Hz] of the floor-vibration output disturbance with RMS ``rms`` [m].

    S(f) = S0 h(f) (:func:`floor_vibration_shape`), S0 set so that int_0^{fs/2} S df = rms^2
    at the sample rate ``fs`` [Hz].

    Parameters
    ----------
    f : float or array_like
        Frequencies [Hz].
    rms : float
        RMS over 0..fs/2 [m].
    fs : float
        Sample rate [Hz].
    corner : float
        Corner f_c [Hz].
    highpass : float
        Table mount resonance f_hp [Hz].
    order : float
        Roll-off order m above f_c [-], > 0.

    Returns
    -------
    numpy.ndarray
        S(f) [m²/Hz], same shape as ``f``.

    Raises
    ------
    NanoposError
        If not 0 < highpass < corner < fs/2, or ``order`` <= 0.
    """
    if not (0 < highpass < corner < fs / 2):
        raise NanoposError(f"floor vibration needs 0 < highpass < corner < fs/2, got highpass={highpass!r}, "
                           f"corner={corner!r} Hz at fs={fs:g} Hz")
    if not order > 0:
        raise NanoposError(f"floor vibration roll-off order must be > 0, got {order!r}")
    s1 = rms_of_psd(lambda x: floor_vibration_shape(x, corner, highpass, order), fs) ** 2
    return rms ** 2 / s1 * floor_vibration_shape(f, corner, highpass, order)


def floor_vibration(n: int, fs: float, rms: float, rng: np.random.Generator, *, corner: float,
                    highpass: float, order: float = 2.0, channels: int | None = None) -> np.ndarray:
    """Floor-vibration output disturbance [m]: Gaussian with :func:`floor_vibration_psd`.

    Expected RMS ``rms`` [m] (a random record's RMS scatters about it; it is not rescaled).

    Parameters
    ----------
    n : int
        Number of samples.
    fs : float
        Sample rate [Hz].
    rms : float
        Expected RMS [m], >= 0.
    rng : numpy.random.Generator
        Random generator.
    corner : float
        Corner f_c [Hz].
    highpass : float
        Table mount resonance f_hp [Hz].
    order : float
        Roll-off order m above f_c [-].
    channels : int, optional
        Number of channels; None: a 1-D record.

    Returns
    -------
    numpy.ndarray
        Shape (n,) or (n, channels) [m].

    Raises
    ------
    NanoposError
        If ``rms`` < 0 or the shape parameters are invalid (:func:`floor_vibration_psd`).
    """
    if not rms >= 0:
        raise NanoposError(f"floor vibration RMS must be >= 0 [m], got {rms!r}")
    if rms == 0:
        return np.zeros(n) if channels is None else np.zeros((n, int(channels)))
    return shaped_noise(n, fs, lambda f: floor_vibration_psd(f, rms, fs, corner, highpass, order), rng, channels)


# ---------------------------------------------------------------------------- amplifier noise
def amplifier_noise_psd(f, white_rms: float, fs: float, flicker_corner: float = 0.0) -> np.ndarray:
    """One-sided PSD [V^2/Hz or A^2/Hz] of the amplifier output noise: S_w (1 + f_k / f).

    S_w = 2 sigma_w^2 / fs is the white floor whose RMS over 0..fs/2 is ``white_rms`` (from
    the Appendix B SNR of 110 dB: 21.2 uV at the 19 V pp test signal); below the 1/f corner
    ``flicker_corner`` f_k [Hz] the flicker part dominates (f_k is an assumption: Fig. B.3 is
    not available).  f_k = 0: white.

    Parameters
    ----------
    f : float or array_like
        Frequencies [Hz] (inf at 0 Hz).
    white_rms : float
        RMS σ_w of the white part over 0..fs/2 [V or A].
    fs : float
        Sample rate [Hz].
    flicker_corner : float
        1/f corner f_k [Hz]; 0: white.

    Returns
    -------
    numpy.ndarray
        PSD [V²/Hz or A²/Hz], same shape as ``f``.
    """
    f = np.asarray(f, dtype=float)
    sw = 2.0 * white_rms ** 2 / fs
    with np.errstate(divide="ignore"):
        return sw * (1.0 + np.where(f > 0, flicker_corner / np.where(f > 0, f, 1.0), np.inf))


def flicker_noise(n: int, fs: float, white_rms: float, flicker_corner: float, rng: np.random.Generator,
                  channels: int | None = None) -> np.ndarray:
    """The 1/f part alone [V or A]: Gaussian with PSD S_w f_k / f (DC excluded).

    Parameters
    ----------
    n : int
        Number of samples.
    fs : float
        Sample rate [Hz].
    white_rms : float
        RMS σ_w of the white part [V or A] (sets S_w = 2σ_w²/fs).
    flicker_corner : float
        1/f corner f_k [Hz]; <= 0 gives zeros.
    rng : numpy.random.Generator
        Random generator.
    channels : int, optional
        Number of channels; None: a 1-D record.

    Returns
    -------
    numpy.ndarray
        Shape (n,) or (n, channels) [V or A].
    """
    if flicker_corner <= 0 or white_rms <= 0:
        return np.zeros(n) if channels is None else np.zeros((n, int(channels)))
    sw = 2.0 * white_rms ** 2 / fs
    return shaped_noise(n, fs, lambda f: sw * flicker_corner / np.where(f > 0, f, np.inf), rng, channels)


def amplifier_noise(n: int, fs: float, white_rms: float, rng: np.random.Generator, *, flicker_corner: float = 0.0,
                    channels: int | None = None) -> np.ndarray:
    """Amplifier output noise [V or A] with :func:`amplifier_noise_psd`: white + 1/f.

    The white part is drawn first, sample by sample (``rng.standard_normal``), the 1/f part after
    it by FFT shaping, so a record with ``flicker_corner = 0`` is the plain white stream.

    Parameters
    ----------
    n : int
        Number of samples.
    fs : float
        Sample rate [Hz].
    white_rms : float
        RMS of the white part [V or A].
    rng : numpy.random.Generator
        Random generator.
    flicker_corner : float
        1/f corner f_k [Hz]; 0: white only.
    channels : int, optional
        Number of channels; None: a 1-D record.

    Returns
    -------
    numpy.ndarray
        Shape (n,) or (n, channels) [V or A].

    Raises
    ------
    NanoposError
        If ``n`` or ``fs`` is invalid.
    """
    _check(n, fs)
    shape = (n,) if channels is None else (n, int(channels))
    w = rng.standard_normal(shape) * white_rms
    if flicker_corner > 0:
        w = w + flicker_noise(n, fs, white_rms, flicker_corner, rng, channels)
    return w


def amplifier_noise_power_factor(power, exponent: float, power_scale: float, power_ref: float = 0.0):
    """Noise RMS at the delivered electrical power ``power`` [W] over its value at ``power_ref``.

    sigma(P) = sigma_ref ((1 + P / P_s) / (1 + P_ref / P_s))^a.

    ``power_ref`` [W]: the power at which sigma_ref was measured (Appendix B: 19 V pp across
    2.2 ohm = 20.5 W); ``power_scale`` P_s [W]: the power at which the load-dependent part
    equals the quiescent part; ``exponent`` a [-]: 0.5 is a noise *power* growing linearly
    with the electrical power (e.g. supply ripple coupling with the load current).  The thesis
    states only the direction (§2.3, App. B, §5.3), so a and P_s are assumptions.  a = 0: 1.

    Parameters
    ----------
    power : float or array_like
        Delivered electrical power P [W] (negative values count as 0).
    exponent : float
        Exponent a [-].
    power_scale : float
        P_s [W], > 0 (unless a = 0).
    power_ref : float
        P_ref [W].

    Returns
    -------
    numpy.ndarray
        σ(P)/σ_ref [-], same shape as ``power``.

    Raises
    ------
    NanoposError
        If ``exponent`` is non-zero and ``power_scale`` <= 0.
    """
    if exponent == 0:
        return np.ones_like(np.asarray(power, dtype=float))
    if not power_scale > 0:
        raise NanoposError(f"amplifier noise power scale must be > 0 [W], got {power_scale!r}")
    p = np.maximum(np.asarray(power, dtype=float), 0.0)
    return ((1.0 + p / power_scale) / (1.0 + power_ref / power_scale)) ** exponent


def expected_drive_power(signal_in, fs: float, response, resistance) -> np.ndarray:
    """Mean coil power [W] per channel of the current ``response(f) * signal_in``.

    ``signal_in`` (n,) or (n, ch); ``response(f)`` -> (nf, ch) complex: current per unit of
    the input (e.g. per metre of reference: the current the open-loop plant needs to follow it).
    Parseval on the FFT grid: mean(i^2) = sum_k w_k |I_k|^2 / N^2 (w = 1 at DC and Nyquist, 2 else).

    Parameters
    ----------
    signal_in : array_like
        Input record [unit], shape (n,) or (n, ch).
    fs : float
        Sample rate [Hz].
    response : callable
        ``response(f_hz) -> (nf, ch)`` complex current per unit of input [A/unit].
    resistance : float or array_like
        Coil resistance [Ω], scalar or per channel.

    Returns
    -------
    numpy.ndarray
        Mean power [W], shape (ch,).
    """
    x = np.asarray(signal_in, dtype=float)
    x2 = x[:, None] if x.ndim == 1 else x
    n = x2.shape[0]
    if n == 0:
        return np.zeros(x2.shape[1])
    f = np.fft.rfftfreq(n, 1.0 / fs)
    spec = np.abs(np.fft.rfft(x2, axis=0) * response(f)) ** 2
    w = np.full(f.size, 2.0)
    w[0] = 1.0
    if n % 2 == 0:
        w[-1] = 1.0
    return np.asarray(resistance, dtype=float) * (w @ spec) / n ** 2


# ---------------------------------------------------------------------------- sensor and thermal
def sensor_jitter(n: int, rms: float, rng: np.random.Generator, channels: int | None = None) -> np.ndarray:
    """White Gaussian encoder interpolation jitter [m], RMS ``rms`` (§3.3, Fig. 3.7).

    One-sided PSD 2 rms^2 / fs, flat to the Nyquist frequency (the jitter is 'mainly caused due
    to the electronic noise in the interpolation hardware', §3.3).

    Parameters
    ----------
    n : int
        Number of samples.
    rms : float
        RMS [m].
    rng : numpy.random.Generator
        Random generator.
    channels : int, optional
        Number of channels; None: a 1-D record.

    Returns
    -------
    numpy.ndarray
        Shape (n,) or (n, channels) [m].
    """
    shape = (n,) if channels is None else (n, int(channels))
    return rng.standard_normal(shape) * rms


def scale_expansion_drift(position, t, expansion: float, delta_t0: float, rate: float) -> np.ndarray:
    """Encoder reading error [m] of a scale warming at ``rate`` [K/s] from ``delta_t0`` [K].

    The reading is x / (1 + alpha dT(t)) (§2.3.2: 0.6 ppm/K, 60 nm over 10 mm for 10 K); the
    drift relative to the run's start, e(t) = x (1/(1 + alpha dT(t)) - 1/(1 + alpha dT0)) with
    dT(t) = dT0 + rate t, t [s] from the start of the run, position x [m] (n,) or (n, ch).

    Parameters
    ----------
    position : array_like
        Position x [m], shape (n,) or (n, ch).
    t : array_like
        Time from the start of the run [s], shape (n,).
    expansion : float
        Scale expansion coefficient α [1/K].
    delta_t0 : float
        Temperature offset at the start ΔT0 [K].
    rate : float
        Warming rate [K/s].

    Returns
    -------
    numpy.ndarray
        Reading error [m], shape of ``position``.
    """
    x = np.asarray(position, dtype=float)
    tt = np.asarray(t, dtype=float)
    tt = tt[:, None] if x.ndim == 2 else tt
    s0 = 1.0 / (1.0 + expansion * delta_t0)
    return x * (1.0 / (1.0 + expansion * (delta_t0 + rate * tt)) - s0)


@dataclass(frozen=True)
class DisturbanceModel:
    """The ``[disturbances]`` settings of a system that shape the twin's noise streams (SI).

    Attributes
    ----------
    floor_rms : float
        Floor-vibration output disturbance, RMS over 0..fs/2 [m] (``floor_vibration_rms``;
        default 0: off).
    floor_corner : float
        Floor-vibration PSD corner [Hz] (``floor_vibration_corner``; default 20).
    floor_highpass : float
        Floor-vibration PSD high-pass corner [Hz] (``floor_vibration_highpass``; default 1).
    floor_order : float
        Roll-off order m above the corner, PSD ~ f^-2m [-] (``floor_vibration_rolloff``;
        default 2).
    flicker_corner : float
        1/f corner f_k of the amplifier noise [Hz] (``amplifier_flicker_corner``; default 0:
        white).
    power_exponent : float
        Exponent a of the amplifier noise RMS vs delivered power [-]
        (``amplifier_noise_power_exponent``; default 0: power-independent).
    power_scale : float
        Power P_s at which the load-dependent amplifier noise equals the quiescent part [W]
        (``amplifier_noise_power_scale``; default 20).
    power_ref : float
        Electrical power at which the amplifier SNR was measured [W]
        (``amplifier_noise_power_ref``; default 0).
    drift_rate : float
        Temperature ramp of the encoder scale during a run [K/s] (``thermal_drift_rate``;
        default 0: none).
    """

    floor_rms: float = 0.0
    floor_corner: float = 20.0
    floor_highpass: float = 1.0
    floor_order: float = 2.0
    flicker_corner: float = 0.0
    power_exponent: float = 0.0
    power_scale: float = 20.0
    power_ref: float = 0.0
    drift_rate: float = 0.0

    @classmethod
    def from_section(cls, dist) -> "DisturbanceModel":
        """From a :class:`~nanopos.system.schema.Section` (``System.disturbances``).

        Parameters
        ----------
        dist : Section
            The ``[disturbances]`` section; missing keys take the defaults of the class.

        Returns
        -------
        DisturbanceModel
            The settings (SI: m, Hz, W, K/s).
        """
        g = dist.get
        return cls(g("floor_vibration_rms", 0.0), g("floor_vibration_corner", 20.0), g("floor_vibration_highpass", 1.0),
                   g("floor_vibration_rolloff", 2.0), g("amplifier_flicker_corner", 0.0),
                   g("amplifier_noise_power_exponent", 0.0), g("amplifier_noise_power_scale", 20.0),
                   g("amplifier_noise_power_ref", 0.0), g("thermal_drift_rate", 0.0))
