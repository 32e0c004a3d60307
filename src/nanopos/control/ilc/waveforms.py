"""Command waveforms for the ILC experiments: sine, circle, and the band-limited triangle of §3.5.2.

The band-limited triangle ("perfectly linear (constant velocity) region within ±2 mm while
minimizing the power content beyond the first three harmonics", §3.5.2, [108]) is designed
here as a least-squares problem on the samples of one period:

* the signal is odd and half- and quarter-wave symmetric (like a triangle), so only odd
  sine harmonics appear; one quarter period determines it;
* on the linear region |x| <= ``linear_range`` the samples are fixed to x = v·t;
* the remaining samples of the quarter (and, optionally, the peak x(T/4) = amplitude) are
  chosen to minimise the power of the periodic signal beyond harmonic ``keep_harmonics``
  (3), i.e. ||(I - P₃)x||² with P₃ the projection on harmonics 0..3.

With the speed v given, the peak follows from the design; with the peak given, the speed
is found by minimising the same cost over v (:func:`band_limited_triangle`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import sparse
from scipy.optimize import minimize_scalar

from nanopos.errors import require


def sine(amplitude: float, frequency_hz: float, n_samples: int, fs: float = 10_000.0, phase: float = 0.0) -> np.ndarray:
    """One period (or ``n_samples``) of A·sin(2πft + φ) [same unit as ``amplitude``].

    Parameters
    ----------
    amplitude : float
        Amplitude A [any unit, e.g. m].
    frequency_hz : float
        Frequency f [Hz], > 0.
    n_samples : int
        Number of samples, >= 2.
    fs : float, optional
        Sample rate [Hz], > 0.
    phase : float, optional
        Phase φ [rad].

    Returns
    -------
    numpy.ndarray
        ``n_samples`` samples [unit of ``amplitude``].

    Raises
    ------
    NanoposError
        If ``frequency_hz`` or ``fs`` is not positive or ``n_samples`` < 2.
    """
    require(frequency_hz > 0 and fs > 0 and n_samples >= 2, "sine: frequency, fs must be > 0 and n >= 2")
    t = np.arange(int(n_samples)) / fs
    return amplitude * np.sin(2 * np.pi * frequency_hz * t + phase)


def samples_per_period(frequency_hz: float, fs: float = 10_000.0) -> int:
    """Whole number of samples in one period; refuses frequencies that do not divide fs.

    Parameters
    ----------
    frequency_hz : float
        Frequency [Hz].
    fs : float, optional
        Sample rate [Hz].

    Returns
    -------
    int
        fs / frequency_hz.

    Raises
    ------
    NanoposError
        If fs / frequency_hz is not a whole number.
    """
    n = fs / frequency_hz
    require(abs(n - round(n)) < 1e-9 * n, f"{frequency_hz} Hz does not give a whole number of samples at {fs} Hz")
    return int(round(n))


def circle(diameter: float, frequency_hz: float, fs: float = 10_000.0, periods: int = 1) -> np.ndarray:
    """(N, 2) counter-clockwise circle of ``diameter`` [m] centred at 0: x = R cos, y = R sin (§5.4).

    Parameters
    ----------
    diameter : float
        Diameter 2R [m], > 0.
    frequency_hz : float
        Frequency [Hz]; fs / frequency_hz must be whole.
    fs : float, optional
        Sample rate [Hz].
    periods : int, optional
        Number of laps.

    Returns
    -------
    numpy.ndarray
        Positions (N, 2) [m], N = periods·fs/frequency_hz.

    Raises
    ------
    NanoposError
        If ``diameter`` is not positive or the period is not a whole number of samples.
    """
    require(diameter > 0, f"circle diameter must be positive, got {diameter}")
    n = samples_per_period(frequency_hz, fs) * int(periods)
    t = np.arange(n) / fs
    w = 2 * np.pi * frequency_hz
    r = 0.5 * diameter
    return np.column_stack([r * np.cos(w * t), r * np.sin(w * t)])


@dataclass(frozen=True)
class Triangle:
    """A designed band-limited triangle: one period of samples and its figures of merit.

    Attributes
    ----------
    x : numpy.ndarray
        One period [m].
    fs : float
        Sample rate [Hz].
    frequency_hz : float
        Frequency [Hz].
    speed : float
        Slope in the linear region [m/s].
    linear_range : float
        Half-width of the linear region [m].
    peak : float
        max |x| [m].
    high_harmonic_fraction : float
        Power beyond the kept harmonics / total power [-].
    """

    x: np.ndarray                 # one period [m]
    fs: float                     # [Hz]
    frequency_hz: float
    speed: float                  # slope in the linear region [m/s]
    linear_range: float           # half-width of the linear region [m]
    peak: float                   # max |x| [m]
    high_harmonic_fraction: float  # power beyond the kept harmonics / total power [-]

    def harmonic_amplitudes(self, n: int = 15) -> np.ndarray:
        """Amplitudes [m] of harmonics 0..n-1 of the period.

        Parameters
        ----------
        n : int, optional
            Number of harmonics.

        Returns
        -------
        numpy.ndarray
            Amplitudes [m] (harmonic 0: the mean).
        """
        X = np.fft.rfft(self.x) / len(self.x) * 2
        X[0] /= 2
        return np.abs(X[:n])


def _quarter_to_period(q: np.ndarray, n: int) -> np.ndarray:
    """Full period from the quarter q[0..n/4] of an odd, half/quarter-wave symmetric signal."""
    n4 = n // 4
    half = np.empty(n // 2)
    half[: n4 + 1] = q
    half[n4 + 1:] = q[1: n // 2 - n4][::-1]
    return np.concatenate([half, -half])


def _low_projector_basis(n: int, keep: int) -> np.ndarray:
    k = np.arange(n)
    cols = [np.ones(n)]
    for h in range(1, keep + 1):
        cols += [np.cos(2 * np.pi * h * k / n), np.sin(2 * np.pi * h * k / n)]
    Qb, _ = np.linalg.qr(np.column_stack(cols))
    return Qb


def _images(i: int, n: int) -> list[tuple[int, float]]:
    """Period indices (and signs) that quarter sample i maps to under the triangle symmetries."""
    h = n // 2
    idx = {i: 1.0, h - i: 1.0, (h + i) % n: -1.0, (n - i) % n: -1.0}
    return list(idx.items())


def _design(speed: float, linear_range: float, frequency_hz: float, fs: float, keep: int,
            amplitude: float | None, weight_order: int = 2) -> tuple[np.ndarray, float]:
    """Least-squares design for a given slope; returns (one period, power fraction beyond ``keep``).

    Minimises the power beyond harmonic ``keep`` of the ``weight_order``-th periodic difference
    of x (0: position, as literally stated; 1: velocity; 2: acceleration - the default, which
    keeps x and its slope continuous where the linear region ends).  The reported fraction is
    always that of the position.
    """
    n = samples_per_period(frequency_hz, fs)
    require(n % 4 == 0, "the period must hold a multiple of 4 samples")
    n4 = n // 4
    t = np.arange(n4 + 1) / fs
    lin = speed * t <= linear_range * (1 + 1e-12)
    require(lin.sum() >= 2 and not lin[-1], "the linear region must end before the quarter period")
    fixed = lin.copy()
    q0 = np.where(lin, speed * t, 0.0)
    if amplitude is not None:
        fixed[-1] = True
        q0[-1] = amplitude
    free = np.nonzero(~fixed)[0]
    base = _quarter_to_period(q0, n)
    rows, cidx, vals = [], [], []
    for j, i in enumerate(free):
        for a, sgn in _images(int(i), n):
            rows.append(a)
            cidx.append(j)
            vals.append(sgn)
    cols = sparse.csc_matrix((vals, (rows, cidx)), shape=(n, free.size))
    Qb = _low_projector_basis(n, keep)                 # n × m orthonormal (harmonics 0..keep)
    # periodic difference operator D (circulant, sparse) applied weight_order times
    D = sparse.identity(n, format="csr")
    shift1 = sparse.csr_matrix((np.ones(n), (np.arange(n), (np.arange(n) - 1) % n)), shape=(n, n))
    d1 = sparse.identity(n, format="csr") - shift1     # (D x)[k] = x[k] - x[k-1]
    for _ in range(int(weight_order)):
        D = d1 @ D
    # (I-P) commutes with the circulant D; A = (I-P)·D·cols, b = -(I-P)·D·base; normal equations
    K = (D.T @ D).tocsr()
    Qd = D.T @ Qb                                       # so that Qbᵀ D cols = Qdᵀ cols
    Mc = (cols.T @ Qd).T
    Db = D @ base
    Mb = Qb.T @ Db
    AtA = (cols.T @ K @ cols).toarray() - Mc.T @ Mc
    Atb = -(cols.T @ (D.T @ Db) - Mc.T @ Mb)
    z = np.linalg.solve(AtA, Atb)
    q = q0.copy()
    q[free] = z
    x = _quarter_to_period(q, n)
    hp = x - Qb @ (Qb.T @ x)
    return x, float(np.sum(hp ** 2) / np.sum(x ** 2))


def band_limited_triangle(frequency_hz: float = 2.0, linear_range: float = 2e-3, speed: float | None = None,
                          amplitude: float | None = 4e-3, fs: float = 10_000.0, keep_harmonics: int = 3,
                          weight_order: int = 2) -> Triangle:
    """Design the band-limited triangle of §3.5.2 (SI: ``linear_range``, ``amplitude`` [m], ``speed`` [m/s]).

    Give ``speed`` (and optionally ``amplitude``) to fix the slope, or only ``amplitude``
    to find the slope that minimises the power beyond ``keep_harmonics`` for that peak.
    ``weight_order`` (default 2) weights harmonic k by k^(2·order) in the cost: the literal
    unweighted cost (0) admits micrometre jumps where the linear region ends.

    Parameters
    ----------
    frequency_hz : float, optional
        Frequency [Hz]; the period must hold a multiple of 4 samples.
    linear_range : float, optional
        Half-width of the linear region [m], > 0.
    speed : float or None, optional
        Slope in the linear region [m/s]; None: found from ``amplitude``.
    amplitude : float or None, optional
        Peak [m], > ``linear_range``; None: follows from ``speed``.
    fs : float, optional
        Sample rate [Hz].
    keep_harmonics : int, optional
        Highest harmonic kept (the cost is the power beyond it).
    weight_order : int, optional
        Order of the periodic difference the cost weights (0: position, 1: velocity, 2:
        acceleration).

    Returns
    -------
    Triangle
        One period [m] and its figures of merit.

    Raises
    ------
    NanoposError
        If ``linear_range`` is not positive, neither ``speed`` nor ``amplitude`` is given,
        ``amplitude`` <= ``linear_range``, the speed is too low for the linear region or the
        linear region does not end before the quarter period, no design stays within the
        amplitude, or the period is not a whole multiple of 4 samples.
    """
    require(linear_range > 0, "linear range must be positive (metres)")
    require(speed is not None or amplitude is not None, "give the speed, the amplitude, or both")
    if amplitude is not None:
        require(amplitude > linear_range, "amplitude must exceed the linear range")
    quarter = 0.25 / frequency_hz
    v_min = linear_range / quarter * 1.02
    if speed is None:
        # slope minimising the power beyond the kept harmonics, among designs whose peak
        # does not exceed the amplitude (the peak is imposed at T/4)
        def cost(v: float) -> float:
            x, frac = _design(v, linear_range, frequency_hz, fs, keep_harmonics, amplitude, weight_order)
            return frac if np.max(np.abs(x)) <= amplitude * (1 + 1e-9) else 1e6 + np.max(np.abs(x)) / amplitude
        grid = np.linspace(v_min, 2 * np.pi * frequency_hz * amplitude * 1.5, 17)
        costs = np.array([cost(v) for v in grid])
        require(bool(np.any(costs < 1e6)), "no band-limited triangle stays within the amplitude")
        i = int(np.argmin(costs))
        lo, hi = grid[max(i - 1, 0)], grid[min(i + 1, grid.size - 1)]
        res = minimize_scalar(cost, bounds=(lo, hi), method="bounded", options={"xatol": 1e-6})
        speed = float(res.x) if np.isfinite(res.fun) and res.fun <= costs[i] else float(grid[i])
    require(speed >= v_min, f"speed must exceed {v_min:.4g} m/s for a linear region of ±{linear_range} m")
    x, frac = _design(speed, linear_range, frequency_hz, fs, keep_harmonics, amplitude, weight_order)
    return Triangle(x, fs, frequency_hz, float(speed), float(linear_range), float(np.max(np.abs(x))), frac)


def linear_region_speed(x: np.ndarray, fs: float, linear_range: float) -> float:
    """Slope [m/s] of a least-squares line through the samples with |x| <= linear_range on the rising edge.

    Parameters
    ----------
    x : numpy.ndarray
        One period [m].
    fs : float
        Sample rate [Hz].
    linear_range : float
        Half-width of the linear region [m].

    Returns
    -------
    float
        Slope [m/s].

    Raises
    ------
    NanoposError
        If fewer than 3 samples lie in the rising linear region.
    """
    x = np.asarray(x, float)
    v = np.gradient(x) * fs
    sel = (np.abs(x) <= linear_range) & (v > 0)
    require(sel.sum() >= 3, "no rising linear region found")
    # the rising region around t = 0 may wrap: use the contiguous block containing index 0
    idx = np.nonzero(sel)[0]
    block = idx[idx < x.size // 2]
    tt = block / fs
    return float(np.polyfit(tt, x[block], 1)[0])


def _whole_period(length: float, speed: float, fs: float) -> tuple[int, float]:
    """(samples per period, path speed [m/s] rounded so that one lap is a whole number of samples)."""
    require(length > 0 and speed > 0 and fs > 0, "path length, speed and fs must be positive")
    n = max(8, int(round(length / speed * fs)))
    return n, length * fs / n


def rounded_square(side: float, corner_radius: float, speed: float, fs: float = 10_000.0) -> np.ndarray:
    """(N, 2) one lap [m] of a counter-clockwise square with rounded corners, centred at 0, at constant speed.

    ``side`` [m]: outer side length; ``corner_radius`` ρ [m] (0 < ρ <= side/2; ρ = side/2 is a
    circle); ``speed`` [m/s]: path speed, rounded so that the lap (4(side - 2ρ) + 2πρ) is a whole
    number of samples.  Velocity is continuous (constant magnitude, tangent direction), the
    acceleration is bounded (v²/ρ on the arcs, 0 on the straights) and the path is periodic.
    Starts at the middle of the right side, (side/2, 0), heading +Y.

    Parameters
    ----------
    side : float
        Outer side length [m], > 0.
    corner_radius : float
        Corner radius ρ [m], 0 < ρ <= side/2.
    speed : float
        Path speed [m/s], > 0 (rounded).
    fs : float, optional
        Sample rate [Hz].

    Returns
    -------
    numpy.ndarray
        One lap (N, 2) [m], N >= 8.

    Raises
    ------
    NanoposError
        If ``side``, ``corner_radius``, ``speed`` or ``fs`` is out of range.
    """
    require(side > 0 and 0 < corner_radius <= side / 2, "need side > 0 and 0 < corner_radius <= side/2")
    h, rho = 0.5 * side, float(corner_radius)
    straight = side - 2 * rho
    seg = np.array([straight, 0.5 * np.pi * rho] * 4)
    n, v = _whole_period(float(seg.sum()), speed, fs)
    s = (np.arange(n) * v / fs + 0.5 * straight) % seg.sum()      # arc length from the bottom of the right side
    ends = np.cumsum(seg)
    i = np.searchsorted(ends, s, side="right")
    local = s - np.concatenate([[0.0], ends])[i]
    k = i // 2                                                   # side / corner number 0..3 (right, top, left, bottom)
    ang = 0.5 * np.pi * k                                        # heading of side k is ang + π/2
    on_arc = (i % 2) == 1
    theta = ang + np.where(on_arc, local / rho, 0.0)             # arc: angle of the corner's radius vector
    c = np.column_stack([np.cos(ang), np.sin(ang)])              # outward normal of side k
    t = np.column_stack([-np.sin(ang), np.cos(ang)])             # its direction of travel
    p_line = (h * c) + (local - 0.5 * straight)[:, None] * t
    centre = (h - rho) * (c + t)
    p_arc = centre + rho * np.column_stack([np.cos(theta), np.sin(theta)])
    return np.where(on_arc[:, None], p_arc, p_line)


def figure_eight(width: float, tip_radius: float, speed: float, fs: float = 10_000.0) -> np.ndarray:
    """(N, 2) one lap [m] of a figure-eight x = a sin θ, y = b sin 2θ (a = width/2), centred at 0.

    ``tip_radius`` [m]: radius of curvature at the two tips (x = ±a), b = sqrt(ρ a)/2 (so
    ρ = 4b²/a); ``speed`` [m/s]: the largest path speed (at the crossing, ω·sqrt(a² + 4b²)),
    rounded so that the lap is a whole number of samples.  Smooth (all derivatives
    continuous) and periodic; starts at the crossing (0, 0).

    Parameters
    ----------
    width : float
        Width 2a [m], > 0.
    tip_radius : float
        Radius of curvature at the tips ρ [m], 0 < ρ < width/2.
    speed : float
        Largest path speed [m/s], > 0 (rounded).
    fs : float, optional
        Sample rate [Hz].

    Returns
    -------
    numpy.ndarray
        One lap (N, 2) [m], N >= 8.

    Raises
    ------
    NanoposError
        If ``width``, ``tip_radius``, ``speed`` or ``fs`` is out of range.
    """
    require(width > 0 and tip_radius > 0, "figure-eight width and tip radius must be positive")
    a = 0.5 * width
    b = 0.5 * np.sqrt(tip_radius * a)
    require(tip_radius < a, "figure-eight tip radius must be below half the width")
    n, v = _whole_period(2 * np.pi * np.hypot(a, 2 * b), speed, fs)   # period from the peak speed
    th = 2 * np.pi * np.arange(n) / n
    return np.column_stack([a * np.sin(th), b * np.sin(2 * th)])
