"""Metrics of simulated (or measured) records; array in, number out, SI units.

RMS / peak error [m], PSD [unit^2/Hz] (Welch), contour error of a circle [m], THD of an
output (Appendix B definition, :func:`nanopos.electronics.distortion.thd_db`), power [W].
"""

from __future__ import annotations

import numpy as np
from scipy import signal

from nanopos.electronics.distortion import thd_db as _thd_db
from nanopos.errors import NanoposError


def rms(x) -> float:
    """Root mean square of ``x`` [unit of x] (mean included).

    Parameters
    ----------
    x : array_like
        Samples [any unit].

    Returns
    -------
    float
        RMS [unit of x].
    """
    x = np.asarray(x, float)
    return float(np.sqrt(np.mean(x ** 2)))


def rms_ac(x) -> float:
    """RMS about the mean (standard deviation) [unit of x].

    Parameters
    ----------
    x : array_like
        Samples [any unit].

    Returns
    -------
    float
        Standard deviation [unit of x].
    """
    return float(np.std(np.asarray(x, float)))


def peak(x) -> float:
    """Largest absolute value [unit of x].

    Parameters
    ----------
    x : array_like
        Samples [any unit].

    Returns
    -------
    float
        max |x| [unit of x].
    """
    return float(np.max(np.abs(np.asarray(x, float))))


def peak_to_peak(x) -> float:
    """max - min [unit of x].

    Parameters
    ----------
    x : array_like
        Samples [any unit].

    Returns
    -------
    float
        max(x) - min(x) [unit of x].
    """
    x = np.asarray(x, float)
    return float(x.max() - x.min())


def psd(x, fs: float, nperseg: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """One-sided Welch PSD: frequencies [Hz], density [unit^2/Hz] (Hann, 50 % overlap).

    Parameters
    ----------
    x : array_like
        1-D record of at least 16 samples [unit].
    fs : float
        Sample rate [Hz].
    nperseg : int or None, optional
        Segment length [samples]; default min(len(x), int(fs)) (1 Hz resolution), never more
        than len(x).

    Returns
    -------
    f : numpy.ndarray
        Frequencies [Hz].
    pxx : numpy.ndarray
        Power spectral density [unit^2/Hz].

    Raises
    ------
    NanoposError
        If ``x`` is not 1-D or has fewer than 16 samples.
    """
    x = np.asarray(x, float)
    if x.ndim != 1 or x.size < 16:
        raise NanoposError(f"PSD needs a 1-D record of at least 16 samples, got shape {x.shape}")
    n = min(x.size, nperseg or min(x.size, int(fs)))
    return signal.welch(x, fs=fs, nperseg=n)


def contour_error(xy, center=(0.0, 0.0), radius: float | None = None) -> np.ndarray:
    """Radial deviation [m] of points ``xy`` (N, 2) [m] from the circle (center, radius).

    radius None: the commanded radius must be supplied by the caller; with None the mean
    radius is used (a best-fit circle about ``center``).

    Parameters
    ----------
    xy : array_like
        Positions (N, 2) [m].
    center : tuple of float, optional
        Circle centre (x, y) [m].
    radius : float or None, optional
        Circle radius [m]; None: the mean radius about ``center``.

    Returns
    -------
    numpy.ndarray
        Radial deviation (N,) [m], positive outside the circle.

    Raises
    ------
    NanoposError
        If ``xy`` is not (N, 2).
    """
    xy = np.asarray(xy, float)
    if xy.ndim != 2 or xy.shape[1] != 2:
        raise NanoposError(f"contour error needs (N, 2) positions, got shape {xy.shape}")
    r = np.hypot(xy[:, 0] - center[0], xy[:, 1] - center[1])
    return r - (np.mean(r) if radius is None else radius)


def path_contour_error(xy, path, upsample: int = 8) -> np.ndarray:
    """Signed distance [m] of points ``xy`` (M, 2) [m] to the nearest point of a closed path (N, 2) [m].

    The path (one periodic lap, e.g. an ILC reference) is refined by periodic FFT interpolation
    (``upsample`` times; 1: as given) and taken as a closed polyline; each point is projected on
    the segments next to its nearest vertices.  The sign is that of the right-hand normal of
    the direction of travel (positive outside a counter-clockwise loop), so on a
    counter-clockwise circle this is :func:`contour_error` with the commanded radius.

    Parameters
    ----------
    xy : array_like
        Points (M, 2) [m].
    path : array_like
        Closed path (N, 2) [m], N >= 3, one lap.
    upsample : int, optional
        FFT refinement factor of the path (1: as given).

    Returns
    -------
    numpy.ndarray
        Signed distance (M,) [m].

    Raises
    ------
    NanoposError
        If ``xy`` is not (M, 2) or ``path`` is not (N, 2) with N >= 3.
    """
    from scipy.signal import resample
    from scipy.spatial import cKDTree

    xy, p = np.asarray(xy, float), np.asarray(path, float)
    if xy.ndim != 2 or xy.shape[1] != 2 or p.ndim != 2 or p.shape[1] != 2 or p.shape[0] < 3:
        raise NanoposError(f"path contour error needs (M, 2) points and an (N >= 3, 2) path, got {xy.shape}, {p.shape}")
    if int(upsample) > 1:
        p = resample(p, p.shape[0] * int(upsample), axis=0)
    q = np.roll(p, -1, axis=0) - p                                   # segment i: p[i] -> p[i+1]
    k = min(4, p.shape[0])
    _, idx = cKDTree(p).query(xy, k=k)
    seg = np.concatenate([idx, (idx - 1) % p.shape[0]], axis=1)      # segments starting or ending at them
    a, d = p[seg], q[seg]                                            # (M, 2k, 2)
    w = xy[:, None, :] - a
    t = np.clip(np.sum(w * d, axis=2) / np.maximum(np.sum(d * d, axis=2), 1e-300), 0.0, 1.0)
    r = w - t[..., None] * d
    dist = np.linalg.norm(r, axis=2)
    j = np.argmin(dist, axis=1)
    rows = np.arange(xy.shape[0])
    dj, rj = d[rows, j], r[rows, j]
    side = np.sign(dj[:, 1] * rj[:, 0] - dj[:, 0] * rj[:, 1])        # right of the direction of travel: +
    return side * dist[rows, j]


def output_thd_db(y, fs: float, f0: float, fmax: float = 50.0) -> float:
    """THD [dB] of an output record at fundamental ``f0`` [Hz], harmonics up to ``fmax``.

    Parameters
    ----------
    y : array_like
        Output record [any unit].
    fs : float
        Sample rate [Hz].
    f0 : float
        Fundamental frequency [Hz].
    fmax : float, optional
        Highest harmonic frequency considered [Hz], >= 2·f0.

    Returns
    -------
    float
        THD [dB] (see :func:`nanopos.electronics.distortion.thd_db`); -inf if no harmonic
        rises above the noise floor.

    Raises
    ------
    NanoposError
        If ``fmax`` < 2·f0 or there is no fundamental above the noise floor.
    """
    return _thd_db(y, fs, f0, fmax)


def energy(power, fs: float) -> float:
    """Energy [J] of a power record [W] sampled at ``fs`` [Hz].

    Parameters
    ----------
    power : array_like
        Power samples [W].
    fs : float
        Sample rate [Hz].

    Returns
    -------
    float
        Energy sum(power)/fs [J].
    """
    return float(np.sum(np.asarray(power, float)) / fs)
