"""SNR and THD of a sampled sine, as Appendix B defines them.

* SNR (Appendix B, footnote 1): RMS amplitude of the signal over the RMS amplitude of the
  noise *which is not harmonic distortion* -> the fundamental, DC and all harmonics are
  excluded from the noise.
* THD (footnote 2): root-sum-of-squares of all harmonic components that can be
  distinguished from the noise floor, over the RMS of the fundamental; Appendix B counts
  the harmonics up to 50 Hz (``fmax``); for THD the noise floor is taken from the bins
  outside the DC, fundamental and counted-harmonic lobes.

Both are computed from a Blackman-Harris windowed periodogram: the power of a line is the
sum over its main lobe (+-``lobe`` bins), which is exact for the window's equivalent noise
bandwidth; the noise floor under a line is the mean power of the noise bins.  Results are in dB (20 log10 of amplitude ratios).
"""

from __future__ import annotations

import numpy as np
from scipy import signal

from nanopos.errors import NanoposError

_LOBE_BINS = 4  # Blackman-Harris 4-term main lobe half-width is 4 bins


def _check(x, fs: float, f0: float) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    if x.ndim != 1 or x.size < 64:
        raise NanoposError(f"need a 1-D record of at least 64 samples, got shape {x.shape}")
    if not np.all(np.isfinite(x)):
        raise NanoposError("record contains NaN or infinite samples")
    if not (fs > 0 and 0 < f0 < fs / 2):
        raise NanoposError(f"need fs > 0 and 0 < f0 < fs/2, got fs={fs!r} Hz, f0={f0!r} Hz")
    if x.size / fs * f0 < 10:
        raise NanoposError(f"record too short: {x.size / fs:.3g} s holds fewer than 10 periods of {f0:g} Hz "
                           "(needed to separate the harmonics' window lobes)")
    return x


def _spectrum(x: np.ndarray, fs: float):
    f, p = signal.periodogram(x, fs=fs, window="blackmanharris", detrend=False, scaling="density")
    return f, p * (f[1] - f[0])  # power per bin [unit^2]: a line summed over its lobe = its mean square


def _line_mask(f: np.ndarray, fc: float, df: float) -> np.ndarray:
    return np.abs(f - fc) <= _LOBE_BINS * df + 1e-9 * df


def _analyse(x, fs, f0, fmax):
    x = _check(x, fs, f0)
    f, p = _spectrum(x - np.mean(x), fs)
    df = f[1] - f[0]
    excluded = f <= _LOBE_BINS * df  # DC
    fund = _line_mask(f, f0, df)
    excluded |= fund
    harm_masks = []
    n = 2
    while n * f0 < fs / 2 - _LOBE_BINS * df and n * f0 <= fmax:
        m = _line_mask(f, n * f0, df)
        excluded |= m
        harm_masks.append((n, m))
        n += 1
    noise_bins = ~excluded
    if np.count_nonzero(noise_bins) < 8:
        raise NanoposError("record too short to separate the noise floor from the harmonics")
    # mean noise power per bin (the window's ENBW is included in the bin powers)
    floor = float(np.mean(p[noise_bins]))
    return f, p, df, fund, harm_masks, noise_bins, floor, excluded


def harmonic_amplitudes(x, fs: float, f0: float, fmax: float = 50.0) -> dict[int, float]:
    """RMS amplitude of the fundamental (key 1) and of harmonics 2..fmax/f0 [unit of x].

    The noise floor (mean noise-bin power times the lobe width) is subtracted from each line.

    Parameters
    ----------
    x : array_like, shape (N,)
        Sampled record, N >= 64, at least 10 periods of ``f0``.
    fs : float
        Sample rate [Hz].
    f0 : float
        Fundamental frequency [Hz], 0 < f0 < fs/2.
    fmax : float
        Highest harmonic frequency counted [Hz] (default 50).

    Returns
    -------
    dict of int to float
        RMS amplitude [unit of ``x``] per harmonic number (1: the fundamental).

    Raises
    ------
    NanoposError
        If the record is too short, not 1-D, not finite, or ``f0``/``fs`` are out of range.
    """
    f, p, df, fund, harms, noise_bins, floor, _ = _analyse(x, fs, f0, fmax)
    out = {1: float(np.sqrt(max(p[fund].sum() - floor * fund.sum(), 0.0)))}
    for n, m in harms:
        out[n] = float(np.sqrt(max(p[m].sum() - floor * m.sum(), 0.0)))
    return out


def snr_db(x, fs: float, f0: float) -> float:
    """Signal-to-noise ratio [dB] of a sine of frequency ``f0`` [Hz] sampled at ``fs`` [Hz].

    Appendix B footnote 1: 20 log10(RMS of the fundamental / RMS of the noise that is not
    harmonic distortion).  The noise power is the mean noise bin power times the number
    of bins of the whole band (DC, fundamental and harmonic lobes replaced by the mean).

    Parameters
    ----------
    x : array_like, shape (N,)
        Sampled record, N >= 64, at least 10 periods of ``f0``.
    fs : float
        Sample rate [Hz].
    f0 : float
        Frequency of the sine [Hz], 0 < f0 < fs/2.

    Returns
    -------
    float
        SNR [dB].

    Raises
    ------
    NanoposError
        If the record is invalid or has no component at ``f0`` above the noise floor.
    """
    f, p, df, fund, _, noise_bins, floor, _ = _analyse(x, fs, f0, fs / 2)
    sig = p[fund].sum() - floor * fund.sum()
    noise = floor * p.size
    if sig <= 0:
        raise NanoposError(f"no component at {f0:g} Hz above the noise floor")
    return float(10 * np.log10(sig / noise))


def thd_db(x, fs: float, f0: float, fmax: float = 50.0, min_excess_db: float = 6.0) -> float:
    """Total harmonic distortion [dB] of a sine of ``f0`` [Hz], harmonics up to ``fmax`` [Hz].

    Appendix B footnote 2: 20 log10(sqrt(sum of the squared RMS amplitudes of the harmonics
    that can be distinguished from the noise floor) / RMS of the fundamental).  A harmonic
    counts when its lobe power exceeds the noise power in the same bins by ``min_excess_db``;
    the noise power is subtracted from the counted ones.  Returns -inf if none counts.

    Parameters
    ----------
    x : array_like, shape (N,)
        Sampled record, N >= 64, at least 10 periods of ``f0``.
    fs : float
        Sample rate [Hz].
    f0 : float
        Frequency of the fundamental [Hz], 0 < f0 < fs/2.
    fmax : float
        Highest harmonic frequency counted [Hz], >= 2 f0 (default 50).
    min_excess_db : float
        Margin [dB] by which a harmonic's lobe power must exceed the noise power to count
        (default 6).

    Returns
    -------
    float
        THD [dB]; -inf if no harmonic counts.

    Raises
    ------
    NanoposError
        If ``fmax`` < 2 f0, the record is invalid, or there is no component at ``f0``.
    """
    if not fmax >= 2 * f0:
        raise NanoposError(f"fmax must be at least the 2nd harmonic ({2 * f0:g} Hz), got {fmax!r}")
    f, p, df, fund, harms, noise_bins, floor, _ = _analyse(x, fs, f0, fmax)
    sig = p[fund].sum() - floor * fund.sum()
    if sig <= 0:
        raise NanoposError(f"no component at {f0:g} Hz above the noise floor")
    thresh = 10 ** (min_excess_db / 10)
    hp = 0.0
    for _, m in harms:
        line = p[m].sum()
        noise = floor * m.sum()
        if line > thresh * noise:
            hp += line - noise
    if hp <= 0:
        return float("-inf")
    return float(10 * np.log10(hp / sig))
