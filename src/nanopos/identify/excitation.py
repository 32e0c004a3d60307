"""Excitation signals for broadband identification (§3.2.1, §4.2).

The thesis excites the amplifier with a 1-1000 Hz chirp whose amplitude keeps the stage
within 10 um (§3.2.1).  This module builds such signals:

* :func:`chirp_signal` - linear or logarithmic sweep, optionally with an amplitude that
  follows the instantaneous frequency (``amplitude`` may be a callable of f [Hz]);
* :func:`amplitude_schedule` - the amplitude [V] per frequency that keeps the response of a
  nominal plant below a displacement bound [m], limited by the actuator range [V];
* :func:`schroeder_multisine` - periodic multisine on exact FFT lines with Schroeder
  (low crest factor) or random phases;
* :func:`repeat_periods` - periodic repetition for averaging and transient removal;
* :func:`scale_to_bound` - rescale a signal after a pilot run so that the measured
  displacement stays within the bound (linear-response assumption).

All times in s, frequencies in Hz, amplitudes in the unit of the signal (V for an
amplifier command).
"""

from __future__ import annotations

from typing import Callable

import numpy as np
from scipy import signal

from nanopos.errors import NanoposError

ArrayLike = np.ndarray | float


def _check_band(f_min: float, f_max: float, fs: float) -> None:
    if not (np.isfinite(fs) and fs > 0):
        raise NanoposError(f"sample rate must be a positive number of Hz, got {fs!r}")
    if not (np.isfinite(f_min) and np.isfinite(f_max) and 0 < f_min < f_max):
        raise NanoposError(f"frequency band must satisfy 0 < f_min < f_max, got [{f_min}, {f_max}] Hz")
    if f_max >= fs / 2:
        raise NanoposError(f"f_max = {f_max} Hz must be below the Nyquist frequency {fs / 2} Hz")


def chirp_instantaneous_frequency(t: np.ndarray, f_min: float, f_max: float, duration: float,
                                  method: str = "linear") -> np.ndarray:
    """Instantaneous frequency [Hz] of a sweep from ``f_min`` to ``f_max`` over ``duration`` [s].

    ``method`` is ``"linear"`` (f = f0 + (f1-f0) t/T) or ``"logarithmic"`` (f = f0 (f1/f0)^(t/T)).

    Parameters
    ----------
    t : numpy.ndarray
        Time since the start of the sweep [s].
    f_min : float
        Start frequency f0 [Hz].
    f_max : float
        End frequency f1 [Hz].
    duration : float
        Sweep length T [s].
    method : {"linear", "logarithmic"}
        Sweep law.

    Returns
    -------
    numpy.ndarray
        Instantaneous frequency [Hz], same shape as ``t``.

    Raises
    ------
    NanoposError
        If ``method`` is neither "linear" nor "logarithmic".
    """
    t = np.asarray(t, dtype=float)
    if method == "linear":
        return f_min + (f_max - f_min) * t / duration
    if method == "logarithmic":
        return f_min * (f_max / f_min) ** (t / duration)
    raise NanoposError(f"chirp method must be 'linear' or 'logarithmic', got '{method}'")


def chirp_signal(f_min: float, f_max: float, duration: float, fs: float,
                 amplitude: float | Callable[[np.ndarray], np.ndarray] = 1.0,
                 method: str = "linear", taper_s: float = 0.0,
                 phase_deg: float = -90.0) -> tuple[np.ndarray, np.ndarray]:
    """Swept sine ``u(t) = A(f(t)) cos(phi(t) + phase)`` (§3.2.1 uses 1-1000 Hz).

    Parameters
    ----------
    f_min, f_max : float
        Start and end frequency [Hz].
    duration : float
        Sweep length [s]; ``round(duration*fs)`` samples are returned.
    fs : float
        Sample rate [Hz].
    amplitude : float or callable
        Constant amplitude, or a function of the instantaneous frequency [Hz] returning the
        amplitude (amplitude scheduling, see :func:`amplitude_schedule`).
    method : {"linear", "logarithmic"}
        Sweep law.
    taper_s : float
        Length [s] of raised-cosine fade-in/out (0 for none).  A short taper keeps the
        repeated sweep continuous at the period boundary, where the truncated last cycle
        of the fast end would otherwise act as an impulse on the plant.
    phase_deg : float
        Start phase [deg]; the default -90 starts as a sine (no step at t = 0).

    Returns
    -------
    t, u : ndarray
        Time [s] and signal.
    """
    _check_band(f_min, f_max, fs)
    if method not in ("linear", "logarithmic"):
        raise NanoposError(f"chirp method must be 'linear' or 'logarithmic', got '{method}'")
    if not (np.isfinite(duration) and duration > 0):
        raise NanoposError(f"chirp duration must be a positive number of seconds, got {duration!r}")
    n = int(round(duration * fs))
    if n < 16:
        raise NanoposError(f"chirp of {duration} s at {fs} Hz has only {n} samples; need at least 16")
    t = np.arange(n) / fs
    T = n / fs
    u = signal.chirp(t, f0=f_min, t1=T, f1=f_max, method=method, phi=phase_deg)
    if callable(amplitude):
        a = np.asarray(amplitude(chirp_instantaneous_frequency(t, f_min, f_max, T, method)), dtype=float)
    else:
        a = np.full(n, float(amplitude))
    if not np.all(np.isfinite(a)) or np.any(a < 0):
        raise NanoposError("chirp amplitude must be finite and non-negative")
    u = a * u
    if taper_s > 0:
        m = min(int(round(taper_s * fs)), n // 2)
        w = 0.5 - 0.5 * np.cos(np.pi * np.arange(m) / m)
        u[:m] *= w
        u[n - m:] *= w[::-1]
    return t, u


def amplitude_schedule(gain_m_per_unit: Callable[[np.ndarray], np.ndarray], bound_m: float,
                       u_max: float, margin: float = 0.5, window_octaves: float = 0.5,
                       f_range: tuple[float, float] = (0.01, 1e5)) -> Callable[[np.ndarray], np.ndarray]:
    """Amplitude [V] per frequency keeping ``envelope(f) A(f) <= margin * bound_m``.

    ``gain_m_per_unit(f_hz)`` is the magnitude of a nominal (prior) model [m/V], e.g. the
    thesis' P(s).  The envelope is the running maximum of that magnitude over
    +-``window_octaves`` around f, so that a sharp anti-resonance (e.g. the 92 Hz zero pair
    of Eq. 3.1) does not ask for a large amplitude right next to a lightly damped resonance
    the sweep rings up.  The amplitude is clipped to ``u_max`` [V] (actuator/DAC range).
    A ``margin`` < 1 leaves room for the transient overshoot of a swept resonance.

    Parameters
    ----------
    gain_m_per_unit : callable
        ``gain_m_per_unit(f_hz)`` -> model magnitude [m/V] (complex values allowed: their
        magnitude is used).
    bound_m : float
        Displacement bound [m], > 0.
    u_max : float
        Largest amplitude [V], > 0.
    margin : float
        Fraction of the bound used, in (0, 1].
    window_octaves : float
        Half-width of the running maximum [octaves], >= 0.
    f_range : tuple of float
        (low, high) frequencies [Hz] on which the envelope is tabulated.

    Returns
    -------
    callable
        ``schedule(f_hz) -> amplitude [V]``, for :func:`chirp_signal`'s ``amplitude``.

    Raises
    ------
    NanoposError
        If ``bound_m`` or ``u_max`` is not positive and finite, ``margin`` not in (0, 1], or
        ``window_octaves`` negative.
    """
    if not (bound_m > 0 and np.isfinite(bound_m)):
        raise NanoposError(f"displacement bound must be a positive number of metres, got {bound_m!r}")
    if not (u_max > 0 and np.isfinite(u_max)):
        raise NanoposError(f"u_max must be a positive amplitude, got {u_max!r}")
    if not (0 < margin <= 1):
        raise NanoposError(f"margin must be in (0, 1], got {margin!r}")
    if not (window_octaves >= 0):
        raise NanoposError(f"window_octaves must be non-negative, got {window_octaves!r}")
    per_oct = 192
    grid = np.geomspace(f_range[0], f_range[1], int(np.log2(f_range[1] / f_range[0]) * per_oct) + 1)
    g = np.abs(np.asarray(gain_m_per_unit(grid), dtype=float))
    half = int(round(window_octaves * per_oct))
    if half:
        from scipy.ndimage import maximum_filter1d

        g = maximum_filter1d(g, size=2 * half + 1, mode="nearest")
    lg = np.log(grid)

    def schedule(f_hz: np.ndarray) -> np.ndarray:
        env = np.interp(np.log(np.asarray(f_hz, dtype=float)), lg, g)
        with np.errstate(divide="ignore"):
            a = np.where(env > 0, margin * bound_m / env, u_max)
        return np.minimum(a, u_max)

    return schedule


def scale_to_bound(u: np.ndarray, y_measured: np.ndarray, bound_m: float, fill: float = 0.9) -> tuple[np.ndarray, float]:
    """Rescale ``u`` after a pilot run so the peak displacement becomes ``fill * bound_m``.

    Assumes a linear response (the identification premise of §3.2.1).  The peak is taken
    about the mean of ``y_measured``.  Returns the scaled signal and the factor applied.

    Parameters
    ----------
    u : numpy.ndarray
        Pilot excitation [V].
    y_measured : numpy.ndarray
        Displacement measured in the pilot run [m].
    bound_m : float
        Displacement bound [m].
    fill : float
        Fraction of the bound the peak should reach [-].

    Returns
    -------
    u_scaled : numpy.ndarray
        Scaled excitation [V].
    factor : float
        Factor applied [-].

    Raises
    ------
    NanoposError
        If the pilot run shows no displacement.
    """
    y = np.asarray(y_measured, dtype=float)
    peak = float(np.max(np.abs(y - np.mean(y, axis=0)))) if y.size else 0.0
    if not peak > 0:
        raise NanoposError("pilot run gave no measurable displacement; increase the pilot amplitude")
    k = fill * bound_m / peak
    return np.asarray(u, dtype=float) * k, k


def multisine_lines(f_min: float, f_max: float, fs: float, n_period: int, grid: str = "linear",
                    n_lines: int | None = None) -> np.ndarray:
    """FFT bin indices k (f = k fs / n_period) of the excited lines.

    ``grid`` is ``"linear"`` (every bin in [f_min, f_max]), ``"log"`` (``n_lines``
    logarithmically spaced, distinct bins) or ``"odd"`` (odd bins only, leaving the even
    bins to detect nonlinear distortion).

    Parameters
    ----------
    f_min : float
        Lowest excited frequency [Hz].
    f_max : float
        Highest excited frequency [Hz].
    fs : float
        Sample rate [Hz].
    n_period : int
        Period [samples], >= 4.
    grid : {"linear", "log", "odd"}
        Line grid.
    n_lines : int, optional
        Number of lines for ``grid="log"`` (default 200; duplicates merged).

    Returns
    -------
    numpy.ndarray
        Bin indices (int), increasing.

    Raises
    ------
    NanoposError
        If the band is invalid for ``fs``, the period is too short, no bin lies in the band,
        or ``grid`` is unknown.
    """
    _check_band(f_min, f_max, fs)
    if n_period < 4:
        raise NanoposError(f"multisine period must have at least 4 samples, got {n_period}")
    df = fs / n_period
    k0 = max(1, int(np.ceil(f_min / df - 1e-9)))
    k1 = int(np.floor(f_max / df + 1e-9))
    if k1 < k0:
        raise NanoposError(f"no FFT line in [{f_min}, {f_max}] Hz with resolution {df:g} Hz; use a longer period")
    if grid == "linear":
        return np.arange(k0, k1 + 1)
    if grid == "odd":
        k = np.arange(k0, k1 + 1)
        return k[k % 2 == 1]
    if grid == "log":
        n = n_lines or 200
        k = np.unique(np.round(np.geomspace(k0, k1, n)).astype(int))
        return k
    raise NanoposError(f"multisine grid must be 'linear', 'log' or 'odd', got '{grid}'")


def schroeder_phases(amplitudes: np.ndarray) -> np.ndarray:
    """Schroeder phases [rad] for a low-crest-factor multisine with given line amplitudes.

    phi_k = -2 pi sum_{l<k} (k - l) p_l,  p_l = A_l^2 / sum A^2  (Schroeder, 1970); for equal
    amplitudes this is phi_k = -pi k (k - 1) / K.

    Parameters
    ----------
    amplitudes : numpy.ndarray
        Line amplitudes A_k (any unit).

    Returns
    -------
    numpy.ndarray
        Phases φ_k [rad], one per line.
    """
    a = np.asarray(amplitudes, dtype=float)
    p = a**2 / np.sum(a**2)
    k = np.arange(1, a.size + 1)
    # sum_{l<k} (k-l) p_l  = k*cumsum(p)[k-1] - cumsum(l p_l)[k-1], excluding l = k (which adds 0)
    cp = np.concatenate(([0.0], np.cumsum(p)[:-1]))
    clp = np.concatenate(([0.0], np.cumsum(k * p)[:-1]))
    return -2 * np.pi * (k * cp - clp)


def schroeder_multisine(lines: np.ndarray, n_period: int, amplitudes: ArrayLike = 1.0,
                        phases: str = "schroeder", seed: int | None = None,
                        rms: float | None = None) -> np.ndarray:
    """One period (``n_period`` samples) of a multisine on FFT bins ``lines``.

    u[n] = sum_k A_k cos(2 pi k n / N + phi_k); ``phases`` is ``"schroeder"`` or ``"random"``
    (uniform, from ``seed``).  If ``rms`` is given the signal is scaled to that RMS value.
    Because each line sits on an exact bin, the periodic FRF estimator has no leakage.

    Parameters
    ----------
    lines : numpy.ndarray
        FFT bins, strictly between 0 and n_period/2.
    n_period : int
        Period N [samples].
    amplitudes : float or array_like
        Line amplitudes A_k [unit of the signal, e.g. V], scalar or one per line.
    phases : {"schroeder", "random"}
        Phase choice.
    seed : int, optional
        Seed of the random phases.
    rms : float, optional
        RMS to scale the signal to [unit of the signal].

    Returns
    -------
    numpy.ndarray
        One period, shape (n_period,).

    Raises
    ------
    NanoposError
        If a line is out of range or ``phases`` is unknown.
    """
    lines = np.asarray(lines, dtype=int)
    if lines.size == 0 or np.any(lines <= 0) or np.any(lines >= n_period / 2):
        raise NanoposError("multisine lines must be FFT bins strictly between 0 and n_period/2")
    amp = np.broadcast_to(np.asarray(amplitudes, dtype=float), lines.shape).copy()
    if phases == "schroeder":
        phi = schroeder_phases(amp)
    elif phases == "random":
        phi = np.random.default_rng(seed).uniform(0, 2 * np.pi, lines.size)
    else:
        raise NanoposError(f"multisine phases must be 'schroeder' or 'random', got '{phases}'")
    spec = np.zeros(n_period // 2 + 1, dtype=complex)
    spec[lines] = amp * np.exp(1j * phi) * n_period / 2
    u = np.fft.irfft(spec, n_period)
    if rms is not None:
        u *= rms / np.sqrt(np.mean(u**2))
    return u


def crest_factor(u: np.ndarray) -> float:
    """Peak over RMS value of a signal (sqrt(2) for a sine).

    Parameters
    ----------
    u : numpy.ndarray
        Signal (any unit).

    Returns
    -------
    float
        Crest factor [-].
    """
    u = np.asarray(u, dtype=float)
    return float(np.max(np.abs(u)) / np.sqrt(np.mean(u**2)))


def repeat_periods(u_period: np.ndarray, n_periods: int) -> np.ndarray:
    """Concatenate ``n_periods`` copies of one period (along axis 0).

    Parameters
    ----------
    u_period : numpy.ndarray
        One period (any unit), samples along axis 0.
    n_periods : int
        Number of copies, >= 1.

    Returns
    -------
    numpy.ndarray
        The repeated signal, ``n_periods`` times as long along axis 0.

    Raises
    ------
    NanoposError
        If ``n_periods`` < 1.
    """
    if int(n_periods) < 1:
        raise NanoposError(f"number of periods must be at least 1, got {n_periods}")
    u = np.asarray(u_period)
    return np.concatenate([u] * int(n_periods), axis=0)


def dac_step_v(bits: int, range_v: float) -> float:
    """One step [V] of a ``bits``-bit DAC spanning +-``range_v``: 2 range / 2^bits.

    Parameters
    ----------
    bits : int
        DAC resolution [bit], >= 1.
    range_v : float
        Output range +- [V], > 0.

    Returns
    -------
    float
        The step [V] (305 uV for 16 bit over +-10 V).

    Raises
    ------
    NanoposError
        If ``bits`` is not a positive integer or ``range_v`` not a positive number.
    """
    if int(bits) != bits or bits < 1:
        raise NanoposError(f"DAC resolution must be a positive whole number of bits, got {bits!r}")
    if not (np.isfinite(range_v) and range_v > 0):
        raise NanoposError(f"DAC range must be a positive number of volts, got {range_v!r}")
    return 2.0 * float(range_v) / 2.0 ** int(bits)


def bands_below(amplitude: Callable[[np.ndarray], np.ndarray] | float, f_min: float, f_max: float,
                level: float, points_per_decade: int = 400) -> list[tuple[float, float, float]]:
    """Frequency bands [Hz] of ``f_min..f_max`` where a chirp amplitude is below ``level``.

    Parameters
    ----------
    amplitude : callable or float
        Constant amplitude, or ``amplitude(f_hz)`` (e.g. :func:`amplitude_schedule`), in the
        unit of ``level`` (V).
    f_min : float
        Lowest frequency [Hz], > 0.
    f_max : float
        Highest frequency [Hz], > ``f_min``.
    level : float
        Threshold, e.g. one DAC step (:func:`dac_step_v`) [V].
    points_per_decade : int
        Log-spaced frequencies per decade at which the amplitude is evaluated.

    Returns
    -------
    list of (float, float, float)
        (low [Hz], high [Hz], smallest amplitude in the band [V]) per band, ascending; empty
        when the amplitude stays at or above ``level``.
    """
    n = max(int(np.log10(f_max / f_min) * points_per_decade) + 1, 2)
    f = np.geomspace(f_min, f_max, n)
    a = np.asarray(amplitude(f), dtype=float) if callable(amplitude) else np.full(n, float(amplitude))
    low = a < level
    edges = np.flatnonzero(np.diff(np.concatenate([[0], low.astype(int), [0]])))
    return [(float(f[i]), float(f[j - 1]), float(np.min(a[i:j]))) for i, j in zip(edges[::2], edges[1::2])]


def dac_step_warning(amplitude: Callable[[np.ndarray], np.ndarray] | float, f_min: float, f_max: float,
                     bits: int, range_v: float, where: str = "", bound_m: float | None = None) -> str | None:
    """One-line warning when a chirp amplitude falls below one DAC step in ``f_min..f_max`` [Hz].

    Below one step the DAC output holds no trace of the excitation there (it is quantisation),
    so the FRF of that band is not measured.

    Parameters
    ----------
    amplitude : callable or float
        Constant amplitude [V] or ``amplitude(f_hz)`` [V].
    f_min : float
        Lowest frequency [Hz].
    f_max : float
        Highest frequency [Hz].
    bits : int
        DAC resolution [bit].
    range_v : float
        DAC range +- [V].
    where : str
        Where the DAC comes from (e.g. "system 'my-stage'"), for the message.
    bound_m : float, optional
        Displacement bound [m] the amplitude was scheduled for (the amplitude scales with it):
        the message names the bound that lifts the amplitude to one step; None: it names the
        amplitude [V].

    Returns
    -------
    str or None
        The warning, or None if the amplitude stays at or above one step.
    """
    step = dac_step_v(bits, range_v)
    bands = bands_below(amplitude, f_min, f_max, step)
    if not bands:
        return None
    lo, hi, a = min(bands, key=lambda b: b[2])
    fix = (f"raise the displacement bound to at least {bound_m * step / a * 1e6:.3g} um if the stage allows it "
           "(the scheduled amplitude scales with it)" if bound_m else f"raise the amplitude to at least {step:.3g} V")
    more = f" (and {len(bands) - 1} more band(s))" if len(bands) > 1 else ""
    return (f"the excitation amplitude falls to {a * 1e6:.3g} uV over {lo:.4g}-{hi:.4g} Hz{more}, below one DAC "
            f"step of {step * 1e6:.3g} uV ({int(bits)} bit over +-{range_v:g} V{', ' + where if where else ''}): "
            f"the input there is quantisation and the FRF of that band is not measured; {fix} or use a finer "
            "DAC (electronics.dac_bits, dac_range)")
