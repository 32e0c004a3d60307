"""Frequency-response estimation from input/output records (§3.2.1, §4.2).

The thesis obtains the open-loop frequency response "using Fourier analysis of the
collected input and output signals" (§3.2.1).  Implemented here:

* :func:`h1_estimate`, :func:`h2_estimate` - Welch-averaged cross/auto spectra,
  H1 = S_uy / S_uu (unbiased under output noise), H2 = S_yy / S_yu (unbiased under input
  noise), with the coherence gamma^2 = |S_uy|^2 / (S_uu S_yy);
* :func:`periodic_estimate` - for periodic excitation (multisine, repeated chirp): the
  spectra of the steady-state periods are averaged, H = mean(Y)/mean(U), and the noise
  variance of H per line is estimated from the period-to-period scatter (Pintelon &
  Schoukens, *System Identification*, §2.4);
* :func:`three_point_estimate` - closed-loop identification from the reference: the
  plant is S_ry / S_ru (r -> y divided by r -> u), unbiased even though u and the noise are
  correlated through the loop; :func:`indirect_plant` recovers P from the measured
  complementary sensitivity T and a known controller C (P = T / (C (1 - T))).

An estimate is an :class:`FRF`: frequencies [Hz], complex response (output unit per input
unit, e.g. m/V), and optionally coherence and variance; ``to_frd()`` gives a
``control.FrequencyResponseData``.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from scipy import signal

from nanopos.errors import NanoposError


@dataclass(frozen=True)
class FRF:
    """A measured frequency response.

    Attributes
    ----------
    f_hz : ndarray, shape (F,)
        Frequencies in Hz.
    response : ndarray of complex, shape (F,)
        Complex H(j 2 pi f) in output unit / input unit (e.g. m/V).
    coherence : ndarray, shape (F,), or None
        Magnitude-squared coherence (0..1), or None.
    variance : ndarray, shape (F,), or None
        Variance of the complex estimate in (output unit / input unit)^2, or None.
    method : str
        How it was estimated (e.g. ``"H1"``).
    """

    f_hz: np.ndarray
    response: np.ndarray
    coherence: np.ndarray | None = None
    variance: np.ndarray | None = None
    method: str = ""

    @property
    def omega(self) -> np.ndarray:
        """Angular frequencies [rad/s]."""
        return 2 * np.pi * self.f_hz

    def band(self, f_min: float | None = None, f_max: float | None = None) -> "FRF":
        """The part of the response with ``f_min <= f <= f_max`` [Hz].

        Parameters
        ----------
        f_min : float, optional
            Lowest frequency kept [Hz]; None: no lower limit.
        f_max : float, optional
            Highest frequency kept [Hz]; None: no upper limit.

        Returns
        -------
        FRF
            The band (coherence and variance cut alike).

        Raises
        ------
        NanoposError
            If no frequency point lies in the band.
        """
        lo = -np.inf if f_min is None else f_min
        hi = np.inf if f_max is None else f_max
        m = (self.f_hz >= lo) & (self.f_hz <= hi)
        if not np.any(m):
            raise NanoposError(f"no frequency point in [{f_min}, {f_max}] Hz "
                               f"(data covers {self.f_hz.min():g}-{self.f_hz.max():g} Hz)")
        return replace(self, f_hz=self.f_hz[m], response=self.response[m],
                       coherence=None if self.coherence is None else self.coherence[m],
                       variance=None if self.variance is None else self.variance[m])

    def to_frd(self):
        """The estimate as a :class:`control.FrequencyResponseData` (omega in rad/s).

        Returns
        -------
        control.FrequencyResponseData
            The response at 2π·f_hz [rad/s].
        """
        import control

        return control.frd(self.response, self.omega)


def _check_records(u: np.ndarray, y: np.ndarray, fs: float) -> tuple[np.ndarray, np.ndarray]:
    u = np.asarray(u, dtype=float)
    y = np.asarray(y, dtype=float)
    if u.ndim != 1 or y.ndim != 1:
        raise NanoposError(f"input and output must be 1-D records, got shapes {u.shape} and {y.shape}")
    if u.size != y.size:
        raise NanoposError(f"input and output must have the same length, got {u.size} and {y.size} samples")
    if not (np.all(np.isfinite(u)) and np.all(np.isfinite(y))):
        raise NanoposError("input/output records contain NaN or infinite samples")
    if not (np.isfinite(fs) and fs > 0):
        raise NanoposError(f"sample rate must be a positive number of Hz, got {fs!r}")
    if np.ptp(u) == 0:
        raise NanoposError("the input record is constant; it does not excite the system")
    return u, y


def _spectra(u, y, fs, nperseg, noverlap, window, detrend):
    n = u.size
    nperseg = min(int(nperseg), n) if nperseg else min(n, int(2 ** np.floor(np.log2(max(n // 8, 16)))))
    if nperseg < 8:
        raise NanoposError(f"Welch segment of {nperseg} samples is too short; need at least 8")
    kw = dict(fs=fs, window=window, nperseg=nperseg, noverlap=noverlap, detrend=detrend)
    f, suu = signal.welch(u, **kw)
    _, syy = signal.welch(y, **kw)
    _, suy = signal.csd(u, y, **kw)  # scipy: E[conj(U) Y]
    return f, suu, syy, suy


def h1_estimate(u: np.ndarray, y: np.ndarray, fs: float, nperseg: int | None = None,
                noverlap: int | None = None, window: str = "hann", detrend: str | bool = "constant") -> FRF:
    """H1 estimate S_uy/S_uu with Welch averaging and coherence (Bendat & Piersol §9.2).

    u : input record (e.g. amplifier command [V]); y : output record (e.g. position [m]);
    fs : sample rate [Hz]; nperseg : Welch segment length (default: about n/8, a power of 2).
    Returns an :class:`FRF` on the Welch grid 0..fs/2 (the DC line is dropped).

    Parameters
    ----------
    u : numpy.ndarray
        Input record, 1-D (e.g. amplifier command [V]).
    y : numpy.ndarray
        Output record, same length (e.g. position [m]).
    fs : float
        Sample rate [Hz].
    nperseg : int, optional
        Welch segment length [samples] (default: about n/8, a power of 2; at least 8).
    noverlap : int, optional
        Overlap of the segments [samples] (default: scipy's, half a segment).
    window : str
        Window of the segments.
    detrend : str or bool
        Detrending of each segment (scipy.signal.welch).

    Returns
    -------
    FRF
        f_hz [Hz], response [unit of y / unit of u] and coherence [-].

    Raises
    ------
    NanoposError
        If the records are not 1-D, differ in length, are not finite or the input is
        constant, ``fs`` is not positive, or a Welch segment would be shorter than 8 samples.
    """
    u, y = _check_records(u, y, fs)
    f, suu, syy, suy = _spectra(u, y, fs, nperseg, noverlap, window, detrend)
    with np.errstate(divide="ignore", invalid="ignore"):
        h = suy / suu
        coh = np.abs(suy) ** 2 / (suu * syy)
    keep = f > 0
    return FRF(f[keep], h[keep], np.clip(np.nan_to_num(coh[keep]), 0, 1), None, "H1 (Welch)")


def h2_estimate(u: np.ndarray, y: np.ndarray, fs: float, nperseg: int | None = None,
                noverlap: int | None = None, window: str = "hann", detrend: str | bool = "constant") -> FRF:
    """H2 estimate S_yy/S_yu with Welch averaging (unbiased for input-side noise).

    Parameters
    ----------
    u : numpy.ndarray
        Input record, 1-D (e.g. amplifier command [V]).
    y : numpy.ndarray
        Output record, same length (e.g. position [m]).
    fs : float
        Sample rate [Hz].
    nperseg : int, optional
        Welch segment length [samples] (default: about n/8, a power of 2; at least 8).
    noverlap : int, optional
        Overlap of the segments [samples] (default: scipy's, half a segment).
    window : str
        Window of the segments.
    detrend : str or bool
        Detrending of each segment (scipy.signal.welch).

    Returns
    -------
    FRF
        f_hz [Hz] (DC dropped), response [unit of y / unit of u] and coherence [-].

    Raises
    ------
    NanoposError
        If the records are not 1-D, differ in length, are not finite or the input is
        constant, ``fs`` is not positive, or a Welch segment would be shorter than 8 samples.
    """
    u, y = _check_records(u, y, fs)
    f, suu, syy, suy = _spectra(u, y, fs, nperseg, noverlap, window, detrend)
    with np.errstate(divide="ignore", invalid="ignore"):
        h = syy / np.conj(suy)
        coh = np.abs(suy) ** 2 / (suu * syy)
    keep = f > 0
    return FRF(f[keep], h[keep], np.clip(np.nan_to_num(coh[keep]), 0, 1), None, "H2 (Welch)")


def period_spectra(x: np.ndarray, n_period: int, n_skip: int = 1) -> np.ndarray:
    """FFT of each steady-state period: array (P, n_period//2+1), skipping ``n_skip`` periods.

    Trailing samples that do not fill a period are ignored.

    Parameters
    ----------
    x : numpy.ndarray
        Record, 1-D (any unit).
    n_period : int
        Period [samples].
    n_skip : int
        Leading (transient) periods to skip.

    Returns
    -------
    numpy.ndarray
        Complex spectra [unit of x], shape (P, n_period//2 + 1).

    Raises
    ------
    NanoposError
        If ``n_skip`` is not a non-negative integer or no period is left after it.
    """
    x = np.asarray(x, dtype=float)
    if int(n_skip) != n_skip or n_skip < 0:
        raise NanoposError(f"periods to skip must be a non-negative integer, got {n_skip!r}")
    p = x.size // n_period - n_skip
    if p < 1:
        raise NanoposError(f"record of {x.size} samples holds {x.size // n_period} periods of {n_period}; "
                           f"need more than n_skip = {n_skip}")
    frames = x[n_skip * n_period:(n_skip + p) * n_period].reshape(p, n_period)
    return np.fft.rfft(frames, axis=1)


def periodic_estimate(u: np.ndarray, y: np.ndarray, fs: float, n_period: int, n_skip: int = 1,
                      lines: np.ndarray | None = None) -> FRF:
    """FRF of a periodically excited system with noise variance per line.

    H(k) = Ybar(k)/Ubar(k) with the averages over the P steady-state periods; the variance
    of H is var(H) = |H|^2 / P * (s2_Y/|Y|^2 + s2_U/|U|^2 - 2 Re(s2_YU/(Y conj U)))
    (first-order propagation, Pintelon & Schoukens 2012, Eq. 2-29), with s2 the sample
    (co)variances over periods.  ``lines`` selects the excited FFT bins (default: all bins
    where |Ubar| exceeds 1e-6 of its maximum).  ``coherence`` carries an SNR-based
    coherence |H|^2/(|H|^2 + P var(H)) so that it reads like the Welch coherence.

    Parameters
    ----------
    u : numpy.ndarray
        Input record, 1-D (e.g. amplifier command [V]).
    y : numpy.ndarray
        Output record, same length (e.g. position [m]).
    fs : float
        Sample rate [Hz].
    n_period : int
        Excitation period [samples], >= 4.
    n_skip : int
        Leading (transient) periods to skip.
    lines : numpy.ndarray, optional
        FFT bin indices to estimate at.

    Returns
    -------
    FRF
        f_hz [Hz], response [unit of y / unit of u]; variance [(unit of y / unit of u)²] and
        coherence [-] when at least two periods are averaged, else None.

    Raises
    ------
    NanoposError
        If the records are invalid, the period is shorter than 4 samples, or the record holds
        too few periods.
    """
    u, y = _check_records(u, y, fs)
    n_period = int(n_period)
    if n_period < 4:
        raise NanoposError(f"period must have at least 4 samples, got {n_period}")
    U = period_spectra(u, n_period, n_skip)
    Y = period_spectra(y, n_period, n_skip)
    P = U.shape[0]
    Um, Ym = U.mean(axis=0), Y.mean(axis=0)
    if lines is None:
        mag = np.abs(Um)
        lines = np.nonzero(mag > 1e-6 * mag[1:].max())[0]
        lines = lines[lines > 0]
    lines = np.asarray(lines, dtype=int)
    Um, Ym = Um[lines], Ym[lines]
    H = Ym / Um
    f = lines * fs / n_period
    if P >= 2:
        dU = U[:, lines] - Um
        dY = Y[:, lines] - Ym
        s2u = np.sum(np.abs(dU) ** 2, axis=0) / (P - 1)
        s2y = np.sum(np.abs(dY) ** 2, axis=0) / (P - 1)
        s2yu = np.sum(dY * np.conj(dU), axis=0) / (P - 1)
        var = np.abs(H) ** 2 / P * (s2y / np.abs(Ym) ** 2 + s2u / np.abs(Um) ** 2
                                     - 2 * np.real(s2yu / (Ym * np.conj(Um))))
        var = np.maximum(var, 0.0)
        coh = np.abs(H) ** 2 / (np.abs(H) ** 2 + P * var)
    else:
        var, coh = None, None
    return FRF(f, H, coh, var, f"periodic ({P} periods)")


def three_point_estimate(r: np.ndarray, u: np.ndarray, y: np.ndarray, fs: float,
                         n_period: int | None = None, n_skip: int = 1, nperseg: int | None = None) -> FRF:
    """Closed-loop plant estimate P = H_ry / H_ru from the reference r (three-point method).

    r : reference (external excitation) [m]; u : plant input [V]; y : plant output [m].
    With periodic r pass ``n_period`` (periodic estimator), else Welch cross-spectra with r
    are used.  Noise entering the loop is uncorrelated with r, so both ratios are unbiased.

    Parameters
    ----------
    r : numpy.ndarray
        Reference (external excitation) record [m], 1-D.
    u : numpy.ndarray
        Plant input record [V], same length.
    y : numpy.ndarray
        Plant output record [m], same length.
    fs : float
        Sample rate [Hz].
    n_period : int, optional
        Period [samples] of a periodic r; None: Welch estimates.
    n_skip : int
        Leading periods to skip (periodic case).
    nperseg : int, optional
        Welch segment length [samples] (Welch case).

    Returns
    -------
    FRF
        Plant estimate [m/V] with coherence (and variance, periodic case).

    Raises
    ------
    NanoposError
        If the records are not 1-D, differ in length, are not finite or the input is
        constant, ``fs`` is not positive, or a Welch segment would be shorter than 8 samples.
    """
    r, u = _check_records(r, u, fs)
    _, y = _check_records(r, y, fs)
    if n_period:
        hry = periodic_estimate(r, y, fs, n_period, n_skip)
        hru = periodic_estimate(r, u, fs, n_period, n_skip, lines=np.round(hry.f_hz * n_period / fs).astype(int))
        H = hry.response / hru.response
        var = None
        if hry.variance is not None and hru.variance is not None:
            var = np.abs(H) ** 2 * (hry.variance / np.abs(hry.response) ** 2
                                    + hru.variance / np.abs(hru.response) ** 2)
        coh = None if hry.coherence is None else hry.coherence * hru.coherence
        return FRF(hry.f_hz, H, coh, var, f"three-point periodic ({hry.method})")
    hry = h1_estimate(r, y, fs, nperseg)
    hru = h1_estimate(r, u, fs, nperseg)
    return FRF(hry.f_hz, hry.response / hru.response, hry.coherence * hru.coherence, None,
               "three-point (Welch)")


def indirect_plant(T: FRF, controller_response: np.ndarray) -> FRF:
    """Indirect closed-loop identification: P = T / (C (1 - T)).

    ``T`` is the measured complementary sensitivity r -> y of the loop u = C (r - y);
    ``controller_response`` is C(j 2 pi f) [V/m] at ``T.f_hz``.

    Parameters
    ----------
    T : FRF
        Measured complementary sensitivity [-].
    controller_response : numpy.ndarray
        C(j2πf) [V/m] at ``T.f_hz``, same shape as ``T.response``.

    Returns
    -------
    FRF
        Plant estimate [m/V] (coherence of T, no variance).

    Raises
    ------
    NanoposError
        If ``controller_response`` does not match ``T`` in shape.
    """
    C = np.asarray(controller_response, dtype=complex)
    if C.shape != T.response.shape:
        raise NanoposError(f"controller response has {C.size} points, T has {T.response.size}")
    H = T.response / (C * (1 - T.response))
    return FRF(T.f_hz, H, T.coherence, None, f"indirect ({T.method})")


def log_bin(frf: FRF, per_decade: int = 40) -> FRF:
    """Average a dense FRF into logarithmically spaced bins (inverse-variance weighted).

    Reduces noise and balances a fit over decades.  Bins with one point keep it; the bin
    frequency is the geometric mean of its members.

    Parameters
    ----------
    frf : FRF
        Dense estimate, f_hz [Hz] > 0.
    per_decade : int
        Bins per decade, >= 1.

    Returns
    -------
    FRF
        Binned estimate (same units; variance of the weighted mean where given).

    Raises
    ------
    NanoposError
        If ``per_decade`` < 1.
    """
    if per_decade < 1:
        raise NanoposError(f"per_decade must be at least 1, got {per_decade}")
    f = frf.f_hz
    lf = np.log10(f)
    edges = np.arange(np.floor(lf.min() * per_decade), np.ceil(lf.max() * per_decade) + 1) / per_decade
    idx = np.clip(np.searchsorted(edges, lf, side="right") - 1, 0, edges.size - 1)
    w = np.ones_like(f) if frf.variance is None else 1.0 / np.maximum(frf.variance, np.finfo(float).tiny)
    uniq, inv = np.unique(idx, return_inverse=True)
    sw = np.bincount(inv, w)
    h = (np.bincount(inv, w * frf.response.real) + 1j * np.bincount(inv, w * frf.response.imag)) / sw
    fb = 10 ** (np.bincount(inv, lf) / np.bincount(inv))
    var = None if frf.variance is None else 1.0 / sw
    coh = None if frf.coherence is None else np.bincount(inv, frf.coherence) / np.bincount(inv)
    return FRF(fb, h, coh, var, f"{frf.method}, log-binned {per_decade}/decade")


def detect_period(u, min_samples: int = 4, min_periods: int = 2, rtol: float = 1e-3) -> int | None:
    """Samples per period of a periodic record ``u``, or None where it is not periodic.

    Candidate periods are the peaks (above 0.9) of the normalised, unbiased autocorrelation
    of ``u`` about its mean (:func:`scipy.signal.correlate`, FFT method) at lags from
    ``min_samples`` to ``len(u) // min_periods``; the shortest candidate N for which the
    record repeats, ``||u[N:] - u[:-N]|| <= rtol ||u[:-N]||``, is returned.  A periodic
    excitation written by ``nanopos identify excite`` and recorded as the DAC command repeats
    to within its quantisation; a single chirp or noise has no such lag.

    Parameters
    ----------
    u : array_like
        The excitation record, 1-D (any unit).
    min_samples : int
        Shortest period considered [samples].
    min_periods : int
        Whole periods the record must hold [-].
    rtol : float
        Relative RMS mismatch allowed between the record and itself shifted by one period [-].

    Returns
    -------
    int or None
        The period [samples].
    """
    x = np.asarray(u, dtype=float).ravel()
    n = x.size
    max_lag = n // max(int(min_periods), 1)
    if n < 2 * min_samples or max_lag <= min_samples or not np.all(np.isfinite(x)):
        return None
    x = x - x.mean()
    energy = float(np.dot(x, x))
    if energy == 0.0:
        return None
    ac = signal.correlate(x, x, mode="full", method="fft")[n - 1:n + max_lag]
    lags = np.arange(ac.size)
    r = ac / (n - lags) / (energy / n)
    peaks, _ = signal.find_peaks(r, height=0.9)
    for k in peaks[peaks >= min_samples]:
        a, b = x[k:], x[:-k]
        if np.linalg.norm(a - b) <= rtol * np.linalg.norm(b):
            return int(k)
    return None
