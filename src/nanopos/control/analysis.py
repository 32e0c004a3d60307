"""Loop analysis of SISO feedback loops (Chapter III §3.3, Chapter V §5.2).

All functions take python-control LTI objects (continuous, discrete or frequency
response data) and return plain numbers or arrays; frequencies are in hertz at this API's
edge because that is how the thesis quotes them (names end in ``_hz``), angles in degrees
(``_deg``), gains in dB (``_db``).

Margins are defined as python-control's ``stability_margins`` and MATLAB's ``allmargin``
define them: every gain and phase crossover is listed, the reported gain margin is the one
nearest to instability (smallest magnitude in dB) and the upper (gain increase) and lower (gain
reduction) margins are given separately; the real-axis points ω = 0 and ω → ∞ (the
Nyquist frequency for discrete loops) are checked exactly; a margin without a crossing
is inf.  Crossings are found on a logarithmic grid that adapts to the loop's poles and
zeros (:func:`default_grid`) and refined with Brent's method, so lightly damped
pole/zero pairs (which produce several crossings) are all found.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import control
import numpy as np
import scipy.linalg
from scipy.optimize import brentq, minimize_scalar

from nanopos.errors import NanoposError

DEFAULT_F_MIN_HZ = 1e-2  # grid span for systems with no nonzero pole or zero to place it by
DEFAULT_F_MAX_HZ = 5e3
POINTS_PER_DECADE = 5000
MIN_GRID_POINTS = 4000
MAX_GRID_POINTS = 200_000
_POLE_AT_DC = 1e6  # |L(0)| this far above |L| at 1e-4 of the slowest pole/zero: a pole at the origin


# --------------------------------------------------------------------------- basics
def _is_frd(sys) -> bool:
    return isinstance(sys, control.FrequencyResponseData)


def _check_siso(sys, name: str = "system") -> None:
    if not isinstance(sys, control.LTI):
        raise NanoposError(f"{name} must be a python-control LTI system, got {type(sys).__name__}")
    if sys.ninputs != 1 or sys.noutputs != 1:
        raise NanoposError(f"{name} must be SISO, got {sys.noutputs}x{sys.ninputs}")


def nyquist_hz(sys) -> float | None:
    """Nyquist frequency 1/(2·dt) [Hz] of a discrete system, None for a continuous one.

    Parameters
    ----------
    sys : control.LTI
        The system (frequency response data count as continuous).

    Returns
    -------
    float or None
        Nyquist frequency [Hz], or None.
    """
    if not _is_frd(sys) and control.isdtime(sys, strict=True):
        return 0.5 / float(sys.dt)
    return None


def _ss_response(sys, x: np.ndarray) -> np.ndarray:
    """C(xI - A)^-1 B + D at the points ``x`` (batched LAPACK solves, in chunks)."""
    A, B = np.asarray(sys.A, float), np.asarray(sys.B, float)
    C, D = np.asarray(sys.C, float), float(np.asarray(sys.D)[0, 0])
    n = A.shape[0]
    out = np.empty(x.size, complex)
    chunk = max(1, 2**21 // (n * n))
    for i in range(0, x.size, chunk):
        xs = x[i:i + chunk]
        try:
            sol = np.linalg.solve(xs[:, None, None] * np.eye(n) - A, np.broadcast_to(B, (xs.size, n, 1)))
            out[i:i + chunk] = (C @ sol)[:, 0, 0] + D
        except np.linalg.LinAlgError:  # a point on a pole: let python-control return inf there
            with np.errstate(all="ignore"):
                out[i:i + chunk] = np.asarray(sys(xs, warn_infinite=False), complex).reshape(-1)
    return out


def freqresp(sys, f_hz) -> np.ndarray:
    """Complex frequency response of a SISO system at ``f_hz`` [Hz].

    Parameters
    ----------
    sys : control.LTI
        Continuous (evaluated at s = j2πf), discrete (z = exp(j2πf·dt)) or frequency
        response data (interpolated if it was made with ``smooth=True``).
    f_hz : float or array_like
        Frequencies [Hz].

    Returns
    -------
    numpy.ndarray
        Complex response, same shape as ``f_hz``; inf at a pole.
    """
    f = np.asarray(f_hz, dtype=float)
    w = (2 * np.pi * f).reshape(-1)
    if _is_frd(sys):
        return np.asarray(sys(1j * w), dtype=complex).reshape(f.shape)
    x = np.exp(1j * w * sys.dt) if control.isdtime(sys, strict=True) else 1j * w
    if isinstance(sys, control.StateSpace) and sys.nstates > 1:
        return _ss_response(sys, x).reshape(f.shape)
    with np.errstate(all="ignore"):
        return np.asarray(sys(x, warn_infinite=False), dtype=complex).reshape(f.shape)


def _dc_value(sys) -> complex:
    """sys at ω = 0 (s = 0 or z = 1); complex inf for a pole at the origin.

    A realisation of an integrator may leave a pole at 1e-15 instead of 0: a DC value far
    above the response well below the slowest pole or zero is read as such a pole.
    """
    feats = _pz_frequencies_hz(sys)
    f_low = feats.min() * 1e-4 if feats.size else 1e-9
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore")
        v, ref = (complex(x) for x in freqresp(sys, np.array([0.0, f_low])))
    if not np.isfinite(v) or (np.isfinite(ref) and abs(v) > _POLE_AT_DC * abs(ref)):
        return complex(np.inf)
    return v


def _high_frequency_value(sys) -> complex:
    """lim sys(s) for s → ∞ of a continuous system (D of a state space)."""
    if isinstance(sys, control.StateSpace):
        return complex(np.asarray(sys.D)[0, 0])
    num = np.trim_zeros(np.atleast_1d(np.asarray(sys.num[0][0], float)), "f")
    den = np.trim_zeros(np.atleast_1d(np.asarray(sys.den[0][0], float)), "f")
    if num.size == 0 or num.size < den.size:
        return 0j
    return complex(num[0] / den[0]) if num.size == den.size else complex(np.inf)


# --------------------------------------------------------------------------- frequency grid
def _pz_frequencies_hz(sys) -> np.ndarray:
    """Nonzero |pole| and |zero| frequencies [Hz]; discrete ones of s = ln(z)/dt."""
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore")
        roots = np.concatenate([np.atleast_1d(sys.poles()), np.atleast_1d(sys.zeros())]).astype(complex)
    roots = roots[np.isfinite(roots)]
    if control.isdtime(sys, strict=True):
        roots = np.log(roots[np.abs(roots) > 1e-12]) / sys.dt
    mag = np.abs(roots) / (2 * np.pi)
    return mag[mag > 1e-9 * mag.max()] if mag.size else mag


def _flat_crossing_log_f(sys, f_end: float, direction: int, m_end: float, m_far: float) -> float | None:
    """log10 f of a 0 dB crossing beyond f_end where |sys| levels off to a limit near 0 dB.

    The limit is |sys(0)| (direction -1) or |sys(∞)| (+1); the log-deviation from it
    decays like a power of f, estimated from f_end and a decade further out.
    """
    lim = abs(_dc_value(sys) if direction < 0 else _high_frequency_value(sys))
    if not (np.isfinite(lim) and lim > 0 and lim != 1.0):
        return None
    d_end, d_far, d_x = np.log10(m_end / lim), np.log10(m_far / lim), -np.log10(lim)
    if not (d_end * d_far > 0 and d_end * d_x > 0 and abs(d_far) < abs(d_end) and abs(d_x) < abs(d_end)):
        return None
    decades = np.log10(abs(d_end) / abs(d_x)) / np.log10(abs(d_end) / abs(d_far))
    return float(np.log10(f_end) + direction * decades)


def _extend_to_crossover(sys, f_end: float, direction: int) -> float:
    """Move a grid end outwards (direction -1: down, +1: up) past an asymptotic 0 dB crossing.

    Beyond the last pole/zero |L| follows f^k (or levels off to its DC / high-frequency
    gain); if it reaches 0 dB further out, the end is moved to a decade beyond that crossing.
    """
    f_far = f_end * 10.0**direction
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore")
        m_end, m_far = np.abs(freqresp(sys, np.array([f_end, f_far])))
        if not (np.isfinite(m_end) and np.isfinite(m_far) and m_end > 0 and m_far > 0):
            return f_end
        slope = (np.log10(m_far) - np.log10(m_end)) * direction  # |L| ∝ f^slope
        if abs(slope) >= 0.5:
            log_fx = np.log10(f_far) - np.log10(m_far) / slope
        elif direction < 0 or nyquist_hz(sys) is None:
            log_fx = _flat_crossing_log_f(sys, f_end, direction, m_end, m_far)
        else:
            log_fx = None
    if log_fx is None or direction * (log_fx - np.log10(f_end)) <= 0:
        return f_end
    return float(10.0 ** (log_fx + direction))


def frequency_span_hz(sys) -> tuple[float, float]:
    """Span (f_lo, f_hi) [Hz] of :func:`default_grid` for ``sys``.

    From a decade below the smallest nonzero |pole| or |zero| to a decade above the
    largest (discrete systems: of s = ln(z)/dt, and up to the Nyquist frequency), widened
    where the asymptotes of |sys| reach 0 dB outside it (integrators, high gain).  Systems
    without a nonzero pole or zero start from DEFAULT_F_MIN_HZ..DEFAULT_F_MAX_HZ; frequency
    response data use their own frequencies.

    Parameters
    ----------
    sys : control.LTI
        SISO system: continuous, discrete or frequency response data.

    Returns
    -------
    f_lo : float
        Lower end [Hz].
    f_hi : float
        Upper end [Hz].
    """
    if _is_frd(sys):
        w = np.asarray(sys.omega, float)
        return float(w.min() / (2 * np.pi)), float(w.max() / (2 * np.pi))
    feats = _pz_frequencies_hz(sys)
    lo, hi = (feats.min() / 10, feats.max() * 10) if feats.size else (DEFAULT_F_MIN_HZ, DEFAULT_F_MAX_HZ)
    nyq = nyquist_hz(sys)
    if nyq is not None:
        hi = nyq
        lo = min(lo, nyq / 1e3)
    else:
        hi = _extend_to_crossover(sys, hi, +1)
    lo = _extend_to_crossover(sys, lo, -1)
    return float(lo), float(hi)


def default_grid(sys=None, n: int | None = None, f_min_hz: float | None = None,
                 f_max_hz: float | None = None) -> np.ndarray:
    """Logarithmic frequency grid [Hz] for ``sys``.

    Parameters
    ----------
    sys : control.LTI, optional
        System the grid adapts to (see :func:`frequency_span_hz`); None gives
        DEFAULT_F_MIN_HZ..DEFAULT_F_MAX_HZ.  For discrete systems the grid stops just
        below the Nyquist frequency (which the margin functions evaluate exactly).
    n : int, optional
        Number of points; default POINTS_PER_DECADE per decade (MIN_GRID_POINTS to
        MAX_GRID_POINTS).
    f_min_hz, f_max_hz : float, optional
        Override the span's ends.

    Returns
    -------
    numpy.ndarray
        Increasing frequencies [Hz]; for frequency response data without overrides,
        the data's own frequencies.
    """
    if sys is not None and _is_frd(sys) and f_min_hz is None and f_max_hz is None and n is None:
        return np.sort(np.asarray(sys.omega, float)) / (2 * np.pi)
    lo, hi = (DEFAULT_F_MIN_HZ, DEFAULT_F_MAX_HZ) if sys is None else frequency_span_hz(sys)
    lo = lo if f_min_hz is None else float(f_min_hz)
    hi = hi if f_max_hz is None else float(f_max_hz)
    nyq = None if sys is None else nyquist_hz(sys)
    if nyq is not None:
        hi = min(hi, nyq * (1 - 1e-6))
    if not (0 < lo < hi):
        raise NanoposError(f"need 0 < f_min < f_max for a frequency grid, got {lo} Hz, {hi} Hz")
    if n is None:
        n = int(np.clip(POINTS_PER_DECADE * np.log10(hi / lo), MIN_GRID_POINTS, MAX_GRID_POINTS))
    return np.logspace(np.log10(lo), np.log10(hi), int(n))


def _grid(sys, f_hz) -> np.ndarray:
    return default_grid(sys) if f_hz is None else np.asarray(f_hz, float)


def _refine(fun, f_grid: np.ndarray, brackets) -> np.ndarray:
    """Refine the sign change of ``fun`` in each bracket (f_grid[a], f_grid[b]) (Brent, in log f)."""
    out = []
    for a, b in brackets:
        la, lb = np.log(f_grid[a]), np.log(f_grid[b])
        try:
            out.append(np.exp(brentq(lambda lf: fun(np.exp(lf)), la, lb, xtol=1e-12)))
        except ValueError:
            out.append(np.sqrt(f_grid[a] * f_grid[b]))
    return np.array(out, dtype=float)


def _sign_changes(v: np.ndarray, direction: str = "both") -> list[tuple[int, int]]:
    """Brackets (a, b) of grid indices across which ``v`` changes sign.

    "both": between consecutive nonzero values of opposite sign (exact zeros, e.g. a
    response that stays on the real axis, are skipped); "up" / "down": from < 0 to >= 0 /
    from > 0 to <= 0 between neighbours.
    """
    s = np.sign(v)
    if direction == "both":
        nz = np.flatnonzero(s)
        k = np.where(s[nz[:-1]] * s[nz[1:]] < 0)[0]
        return list(zip(nz[k].tolist(), nz[k + 1].tolist()))
    if direction == "up":
        idx = np.where((s[:-1] < 0) & (s[1:] >= 0))[0]
    elif direction == "down":
        idx = np.where((s[:-1] > 0) & (s[1:] <= 0))[0]
    else:
        raise NanoposError(f"direction must be 'up', 'down' or 'both', got {direction!r}")
    return [(int(i), int(i) + 1) for i in idx]


def level_crossings_hz(sys, level_db: float, f_hz: np.ndarray | None = None,
                       direction: str = "both") -> np.ndarray:
    """Frequencies [Hz] where |sys| crosses ``level_db``.

    Parameters
    ----------
    sys : control.LTI
        SISO system (continuous, discrete or frequency response data).
    level_db : float
        Level [dB].
    f_hz : array_like, optional
        Search grid [Hz]; default :func:`default_grid`.  Grid crossings are refined with
        Brent's method.
    direction : {"both", "up", "down"}
        "up" (from below), "down" (from above) or "both".

    Returns
    -------
    numpy.ndarray
        Crossing frequencies [Hz], increasing.

    Raises
    ------
    NanoposError
        If ``sys`` is not a SISO python-control LTI system.
    """
    _check_siso(sys)
    f = _grid(sys, f_hz)
    with np.errstate(divide="ignore"):
        v = 20 * np.log10(np.abs(freqresp(sys, f))) - level_db
    idx = _sign_changes(np.where(np.abs(v) < 1e-9, 0.0, v), direction)  # |sys| on the level to rounding
    return _refine(lambda x: 20 * np.log10(abs(freqresp(sys, x))) - level_db, f, idx)


def _real_axis_candidates_hz(L) -> np.ndarray:
    """Frequencies [Hz] where a continuous rational L may be real: the positive real roots of
    Im(num(jω) · conj(den(jω))) (python-control's method), as *candidates* only.

    A loop whose phase hugs -180° beyond its last pole or zero (a zero nearly cancelling a
    pole pair) crosses it far outside the grid span; these roots put grid points there.  The
    expanded polynomials are ill-conditioned for high orders, so nothing is taken from them
    but where to look (each candidate is bracketed and refined on the response itself).
    """
    if _is_frd(L) or control.isdtime(L, strict=True):
        return np.zeros(0)
    try:
        tf = control.tf(L)
        num, den = np.ravel(tf.num[0][0]).astype(float), np.ravel(tf.den[0][0]).astype(float)
    except Exception:  # noqa: BLE001 - a system python-control cannot convert: no candidates
        return np.zeros(0)
    if num.size + den.size > 40:
        return np.zeros(0)
    j = np.array([1.0, 1j, -1.0, -1j])

    def on_jw(c):          # coefficients of c(jω) as a polynomial in ω (highest power first)
        n = c.size - 1
        return c * j[np.arange(n, -1, -1) % 4]

    prod = np.polymul(on_jw(num), np.conj(on_jw(den)))
    r = np.roots(np.imag(prod)) if np.any(np.imag(prod)) else np.zeros(0)
    w = np.real(r[(np.abs(np.imag(r)) <= 1e-6 * np.abs(r)) & (np.real(r) > 0)])
    return np.sort(w[np.isfinite(w)]) / (2 * np.pi)


def _with_real_axis_candidates(L, f: np.ndarray) -> np.ndarray:
    """The grid ``f`` [Hz] with a bracket (x(1 ± 1e-3)) around each candidate outside its span."""
    c = _real_axis_candidates_hz(L)
    c = c[(c > 0) & ((c < f[0]) | (c > f[-1]))]
    if not c.size:
        return f
    return np.unique(np.concatenate([f, c * (1 - 1e-3), c, c * (1 + 1e-3)]))


def real_axis_crossings(L, f_hz: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Frequencies [Hz] where L(jω) is real, and the real values there.

    Like python-control's ``phase_crossover_frequencies``: the grid crossings of the real
    axis (phase 0° or -180°) followed by ω = 0 (value inf for a pole at the origin).
    Passages through a pole on the imaginary axis are not crossings and are dropped.

    Parameters
    ----------
    L : control.LTI
        SISO loop transfer function.
    f_hz : array_like, optional
        Search grid [Hz]; default :func:`default_grid` with the candidate real-axis points
        added.

    Returns
    -------
    f_hz : numpy.ndarray
        Crossing frequencies [Hz] (for a model, 0 appended last).
    values : numpy.ndarray
        Real value of L at each (dimensionless loop gain; inf for a pole at the origin).

    Raises
    ------
    NanoposError
        If ``L`` is not a SISO python-control LTI system.
    """
    _check_siso(L, "L")
    f = _grid(L, f_hz)
    if f_hz is None:
        f = _with_real_axis_candidates(L, f)
    h = freqresp(L, f)
    im = np.where(np.abs(np.imag(h)) <= 1e-12 * np.abs(h), 0.0, np.imag(h))  # on the axis to rounding
    fx = _refine(lambda x: np.imag(freqresp(L, x)), f, _sign_changes(im))
    vals = freqresp(L, fx)
    keep = np.isfinite(vals) & (np.abs(np.imag(vals)) <= 1e-6 * np.abs(vals))
    fx, re = fx[keep], np.real(vals[keep])
    if not _is_frd(L):
        dc = _dc_value(L)
        fx, re = np.append(fx, 0.0), np.append(re, np.real(dc) if np.isfinite(dc) else np.inf)
    return fx, re


# --------------------------------------------------------------------------- margins
@dataclass(frozen=True)
class LoopMargins:
    """Classical stability margins of a loop transfer function L (unity negative feedback).

    Attributes
    ----------
    gain_margin_db : float
        The gain margin nearest to instability, -20·log10|L| of smallest magnitude over all
        phase crossovers (python-control's ``stability_margins``); inf if there is none.
        Negative when the loop goes unstable if its gain is *reduced* by that much.
    phase_crossover_hz : float
        Where ``gain_margin_db`` occurs [Hz] (0 for ω = 0, inf for ω → ∞); nan if none.
    phase_margin_deg : float
        Signed margin 180° + ∠L (wrapped to ±180°) of smallest magnitude over all gain
        crossovers (python-control's convention); inf if |L| never crosses 0 dB.
    gain_crossover_hz : float
        Where ``phase_margin_deg`` occurs [Hz]; nan if none.
    gain_crossovers_hz, phase_margins_deg : tuple of float
        All gain crossovers and the phase margin at each.
    phase_crossovers_hz, gain_margins_db : tuple of float
        All phase crossovers (∠L = -180° mod 360°, ω = 0 and ω → ∞ / Nyquist included)
        and the gain margin at each, in increasing frequency.
    upper_gain_margin_db, upper_phase_crossover_hz : float
        Smallest positive gain margin (gain increase to instability) and where; inf, nan
        if none.
    lower_gain_margin_db, lower_phase_crossover_hz : float
        Negative gain margin nearest to 0 dB (gain reduction to instability) and where;
        -inf, nan if none.
    stability_margin, stability_margin_hz : float
        Smallest local minimum of |1 + L| over 0 < ω < ∞ and where (python-control's
        ``sm``; inf, nan if |1 + L| has no interior minimum; see :func:`peak_sensitivity`
        for max |S| over the grid).
    closed_loop_stable : bool or None
        From the closed-loop poles (:func:`is_closed_loop_stable`); None for
        frequency response data.
    """

    gain_margin_db: float
    phase_crossover_hz: float
    phase_margin_deg: float
    gain_crossover_hz: float
    gain_crossovers_hz: tuple[float, ...] = field(default=())
    phase_margins_deg: tuple[float, ...] = field(default=())
    phase_crossovers_hz: tuple[float, ...] = field(default=())
    gain_margins_db: tuple[float, ...] = field(default=())
    upper_gain_margin_db: float = float("inf")
    upper_phase_crossover_hz: float = float("nan")
    lower_gain_margin_db: float = float("-inf")
    lower_phase_crossover_hz: float = float("nan")
    stability_margin: float = float("inf")
    stability_margin_hz: float = float("nan")
    closed_loop_stable: bool | None = None


def _phase_margin_at(h: complex) -> float:
    """Signed phase margin at a gain crossover: 180° + ∠h wrapped to (-180°, 180°]."""
    pm = np.degrees(np.angle(h)) + 180.0
    return float((pm + 180.0) % 360.0 - 180.0) if pm > 180.0 else float(pm)


def gain_crossovers_hz(L, f_hz: np.ndarray | None = None) -> np.ndarray:
    """All frequencies [Hz] where |L| = 1 (0 dB).

    Parameters
    ----------
    L : control.LTI
        SISO loop transfer function.
    f_hz : array_like, optional
        Search grid [Hz]; default :func:`default_grid`.

    Returns
    -------
    numpy.ndarray
        Gain crossover frequencies [Hz], increasing.
    """
    return level_crossings_hz(L, 0.0, f_hz)


def _negative_real(v: complex) -> bool:
    return bool(np.isfinite(v) and v != 0 and np.real(v) < 0 and abs(np.imag(v)) <= 1e-9 * abs(v))


def phase_crossovers_hz(L, f_hz: np.ndarray | None = None) -> np.ndarray:
    """All frequencies [Hz] where ∠L = -180° (mod 360°), i.e. L is real and negative.

    In increasing frequency, including ω = 0 (a negative DC gain) and ω → ∞ (inf; a
    negative high-frequency gain of a biproper loop) or, for a discrete loop, the Nyquist
    frequency, where L is real by symmetry.

    Parameters
    ----------
    L : control.LTI
        SISO loop transfer function.
    f_hz : array_like, optional
        Search grid [Hz]; default :func:`default_grid`.

    Returns
    -------
    numpy.ndarray
        Phase crossover frequencies [Hz] (0 for ω = 0, inf for ω → ∞).
    """
    fx, re = real_axis_crossings(L, f_hz)
    keep = fx > 0
    fx = list(fx[keep][re[keep] < 0])
    if not _is_frd(L):
        if _negative_real(_dc_value(L)):
            fx.insert(0, 0.0)
        nyq = nyquist_hz(L)
        end = _high_frequency_value(L) if nyq is None else complex(freqresp(L, nyq))
        if _negative_real(end):
            fx.append(np.inf if nyq is None else nyq)
    return np.array(fx, dtype=float)


def _gain_margins_db(L, fp: np.ndarray) -> np.ndarray:
    """-20·log10|L| at the phase crossovers ``fp`` (ω = inf: the high-frequency gain)."""
    out = []
    for x in fp:
        h = _high_frequency_value(L) if np.isinf(x) else (_dc_value(L) if x == 0 else complex(freqresp(L, x)))
        with np.errstate(divide="ignore"):
            out.append(float(-20 * np.log10(abs(h))) + 0.0)  # + 0.0: no -0 dB
    return np.array(out, dtype=float)


def _pick_gain_margins(gms: np.ndarray, fp: np.ndarray) -> tuple[tuple[float, float], ...]:
    """(nearest, upper, lower) gain margins [dB] with their phase crossovers [Hz]."""
    nan, inf = float("nan"), float("inf")
    finite = np.isfinite(gms)
    nearest = (inf, nan)
    if finite.any():
        i = int(np.argmin(np.where(finite, np.abs(gms), inf)))
        nearest = (float(gms[i]), float(fp[i]))
    pos, neg = finite & (gms >= 0), finite & (gms < 0)
    upper = (float(gms[pos].min()), float(fp[pos][np.argmin(gms[pos])])) if pos.any() else (inf, nan)
    lower = (float(gms[neg].max()), float(fp[neg][np.argmax(gms[neg])])) if neg.any() else (-inf, nan)
    return nearest, upper, lower


def _stability_margin(L, f: np.ndarray) -> tuple[float, float]:
    """Smallest interior local minimum of |1 + L| and its frequency [Hz] (inf, nan if none)."""
    d = np.abs(1 + freqresp(L, f))
    dq = np.round(d / np.max(d[np.isfinite(d)], initial=1.0), 12)  # rounding noise is no minimum
    idx = np.where((dq[1:-1] < dq[:-2]) & (dq[1:-1] <= dq[2:]))[0] + 1
    cands = []
    for i in idx:
        r = minimize_scalar(lambda lf: abs(1 + complex(freqresp(L, np.exp(lf)))),
                            bounds=(np.log(f[i - 1]), np.log(f[i + 1])), method="bounded",
                            options={"xatol": 1e-10})
        cands.append((float(r.fun), float(np.exp(r.x))))
    nyq = nyquist_hz(L)
    if nyq is not None and len(d) > 1 and d[-1] < d[-2]:  # |1 + L| is symmetric about Nyquist
        cands.append((float(abs(1 + complex(freqresp(L, nyq)))), nyq))
    return min(cands) if cands else (float("inf"), float("nan"))


def loop_margins(L, f_hz: np.ndarray | None = None) -> LoopMargins:
    """Gain, phase and stability margins of a loop, as python-control and MATLAB define them.

    Parameters
    ----------
    L : control.LTI
        SISO loop transfer function: continuous, discrete or frequency response data
        (the latter interpolated as python-control does, ``smooth=True``).
    f_hz : array_like, optional
        Search grid [Hz]; default :func:`default_grid`.  ω = 0 and ω → ∞ (Nyquist) are
        always checked exactly.

    Returns
    -------
    LoopMargins
        All crossings and the margins picked from them (see :class:`LoopMargins`).
    """
    _check_siso(L, "L")
    if _is_frd(L) and getattr(L, "ifunc", None) is None:
        L = control.FrequencyResponseData(L, smooth=True)
    f = _grid(L, f_hz)
    if f_hz is None:
        f = _with_real_axis_candidates(L, f)
    wc = gain_crossovers_hz(L, f)
    pms = np.array([_phase_margin_at(complex(freqresp(L, x))) for x in wc])
    if len(pms):
        i = int(np.argmin(np.abs(pms)))
        pm, fc = float(pms[i]), float(wc[i])
    else:
        pm, fc = float("inf"), float("nan")
    wp = phase_crossovers_hz(L, f)
    gms = _gain_margins_db(L, wp)
    (gm, fp), (gmu, fpu), (gml, fpl) = _pick_gain_margins(gms, wp)
    sm, fsm = _stability_margin(L, f)
    stable = None if _is_frd(L) else is_closed_loop_stable(L)
    return LoopMargins(gm, fp, pm, fc, tuple(float(x) for x in wc), tuple(float(x) for x in pms),
                       tuple(float(x) for x in wp), tuple(float(x) for x in gms), gmu, fpu, gml, fpl,
                       sm, fsm, stable)


def disk_margin(L, f_hz: np.ndarray | None = None, skew: float = 0.0) -> dict[str, float]:
    """Disk margin α and its disk-based gain [dB] and phase [deg] margins.

    Parameters
    ----------
    L : control.LTI
        SISO loop transfer function.
    f_hz : array_like, optional
        Frequencies [Hz] searched for the worst case; default a 20000-point
        :func:`default_grid`.
    skew : float
        Disk skew σ: α = 1/max_ω |S + (σ - 1)/2|, so σ = 0 (balanced) gives
        α = 2/max_ω |S - T| and σ = 1 gives 1/max_ω |S|.

    Returns
    -------
    dict
        ``alpha`` (python-control's ``disk_margins`` DM), ``gain_margin_db`` (its DGM,
        which python-control already returns in dB: the smaller of the gain increase and
        decrease the disk guarantees), ``phase_margin_deg`` (DPM) and ``gain_range_db``,
        the (decrease, increase) pair of gain changes in dB that the disk tolerates.
    """
    _check_siso(L, "L")
    f = default_grid(L, 20000) if f_hz is None else np.asarray(f_hz, float)
    dm, dgm, dpm = control.disk_margins(L, 2 * np.pi * f, skew=skew)
    a = float(dm)
    with np.errstate(divide="ignore", invalid="ignore"):
        g_min = (1 - 0.5 * a * (1 - skew)) / (1 + 0.5 * a * (1 + skew))
        g_max = (1 + 0.5 * a * (1 - skew)) / (1 - 0.5 * a * (1 + skew))
        lo = float(20 * np.log10(g_min)) if g_min > 0 else float("-inf")
        hi = float(20 * np.log10(g_max)) if g_max > 0 else float("inf")
    return {"alpha": a, "gain_margin_db": float(dgm), "phase_margin_deg": float(dpm), "gain_range_db": (lo, hi)}


# --------------------------------------------------------------------------- realisation
def _split_roots(roots: np.ndarray) -> tuple[list[complex], list[float]]:
    """(one root of each complex-conjugate pair, the real roots) of a real polynomial."""
    tol = 1e-9 * np.maximum(np.abs(roots), 1e-300)
    cplx = [complex(r) for r, t in zip(roots, tol) if r.imag > t]
    real = [float(r.real) for r, t in zip(roots, tol) if abs(r.imag) <= t]
    return cplx, real


def _poly(roots) -> np.ndarray:
    """Real monic polynomial with ``roots`` (a complex entry stands for its conjugate pair too)."""
    out = np.array([1.0])
    for r in roots:
        fac = [1.0, -2 * r.real, abs(r) ** 2] if isinstance(r, complex) else [1.0, -r]
        out = np.polymul(out, fac)
    return out


def _order(section: dict) -> int:
    return sum(2 if isinstance(p, complex) else 1 for p in section["p"])


def _log_distance(section: dict, root) -> float:
    return abs(np.log(abs(section["p"][0]) + 1e-300) - np.log(abs(root) + 1e-300))


def _sections(zeros: np.ndarray, poles: np.ndarray) -> list[dict]:
    """Group poles into first/second-order sections and give each the zeros nearest it.

    Complex zero pairs go to an empty second-order section (two real first-order
    sections are merged if none is left), real zeros to any section with room; a proper
    system always has room.
    """
    pc, pr = _split_roots(poles)
    zc, zr = _split_roots(zeros)
    secs = [{"p": [p], "z": [], "nz": 0} for p in pc + sorted(pr)]
    for z in zc:
        free = [s for s in secs if _order(s) == 2 and s["nz"] == 0]
        if not free:
            singles = sorted((s for s in secs if _order(s) == 1 and s["nz"] == 0),
                             key=lambda s: _log_distance(s, z))
            a, b = singles[0], singles[1]
            secs.remove(b)
            a["p"].append(b["p"][0])
            free = [a]
        s = min(free, key=lambda s: _log_distance(s, z))
        s["z"].append(z)
        s["nz"] += 2
    for z in zr:
        s = min((s for s in secs if _order(s) - s["nz"] >= 1), key=lambda s: _log_distance(s, z))
        s["z"].append(z)
        s["nz"] += 1
    return secs


def _balance(sys):
    """Diagonal similarity scaling of [A B; C D] (powers of 2, LAPACK gebal): same response."""
    n = sys.nstates
    if n == 0:
        return sys
    A, B, C, D = (np.asarray(m, float) for m in (sys.A, sys.B, sys.C, sys.D))
    M = np.block([[A, B], [C, np.zeros_like(D)]])
    _, (scale, _) = scipy.linalg.matrix_balance(M, permute=False, separate=True)
    t = scale[:n] / scale[n]
    return control.ss(A * (1 / t)[:, None] * t[None, :], B / t[:, None], C * t[None, :], D, sys.dt)


def conditioned_ss(sys):
    """Well-conditioned state-space realisation of a SISO system, for sampling and poles.

    A TransferFunction is factored into its poles and zeros and realised as a cascade of
    first- and second-order sections (each pole pair with its nearest zeros), instead of
    the companion form of the multiplied-out polynomials; the result, or a given state
    space, is then diagonally balanced.  The frequency response is unchanged.

    Parameters
    ----------
    sys : control.TransferFunction or control.StateSpace
        Proper SISO system, continuous or discrete.

    Returns
    -------
    control.StateSpace
        The balanced realisation, same frequency response and sample time as ``sys``.
    """
    _check_siso(sys)
    if not isinstance(sys, control.TransferFunction):
        return _balance(control.ss(sys))
    dt = sys.dt
    num = np.trim_zeros(np.atleast_1d(np.asarray(sys.num[0][0], float)), "f")
    den = np.trim_zeros(np.atleast_1d(np.asarray(sys.den[0][0], float)), "f")
    if num.size > den.size:
        raise NanoposError(f"cannot realise an improper transfer function (numerator order {num.size - 1} > "
                           f"denominator order {den.size - 1})")
    k = float(num[0] / den[0]) if num.size else 0.0
    if den.size == 1 or k == 0.0:
        return control.ss(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), [[k]], dt)
    out = None
    for s in sorted(_sections(np.roots(num), np.roots(den)), key=lambda s: abs(s["p"][0])):
        sec = control.ss(control.tf(_poly(s["z"]), _poly(s["p"]), dt))
        out = sec if out is None else out * sec
    out = control.ss(out.A, out.B, k * out.C, k * out.D, dt)
    return _balance(out)


# --------------------------------------------------------------------------- closed loop
def sensitivity(L):
    """S = 1/(1+L), Eq. (3.5).

    Parameters
    ----------
    L : control.LTI
        SISO loop transfer function.

    Returns
    -------
    control.LTI
        S (dimensionless).

    Raises
    ------
    NanoposError
        If ``L`` is not a SISO python-control LTI system.
    """
    _check_siso(L, "L")
    return control.feedback(1, L)


def complementary_sensitivity(L):
    """T = L/(1+L), Eq. (3.3).

    Parameters
    ----------
    L : control.LTI
        SISO loop transfer function.

    Returns
    -------
    control.LTI
        T (dimensionless).

    Raises
    ------
    NanoposError
        If ``L`` is not a SISO python-control LTI system.
    """
    _check_siso(L, "L")
    return control.feedback(L, 1)


def input_disturbance_tf(G, C):
    """T_di = G/(1+GC), Eq. (5.4): input (actuator) disturbance to position.

    Parameters
    ----------
    G : control.LTI
        Plant, actuator input to position.
    C : control.LTI
        Feedback controller, position error to actuator input.

    Returns
    -------
    control.LTI
        T_di, in the units of G (position per unit of actuator input).
    """
    return control.feedback(G, C)


def output_disturbance_tf(G, C):
    """T_do = 1/(1+GC), Eq. (5.5): output disturbance to position (= S).

    Parameters
    ----------
    G : control.LTI
        Plant, actuator input to position.
    C : control.LTI
        Feedback controller, position error to actuator input.

    Returns
    -------
    control.LTI
        T_do (dimensionless).
    """
    return control.feedback(1, G * C)


def closed_loop_poles(L) -> np.ndarray:
    """Poles of the unity negative-feedback loop around L (of :func:`conditioned_ss` of L).

    Parameters
    ----------
    L : control.LTI
        SISO loop model (continuous or discrete; not frequency response data).

    Returns
    -------
    numpy.ndarray
        Complex poles ([rad/s] for a continuous loop, z-plane for a discrete one).

    Raises
    ------
    NanoposError
        If ``L`` is not a SISO LTI model, is frequency response data, or the loop is not
        well posed (1 + L(∞) = 0).
    """
    _check_siso(L, "L")
    if _is_frd(L):
        raise NanoposError("closed-loop poles need a model of L, not frequency response data")
    Ls = conditioned_ss(L)
    if abs(1 + float(np.asarray(Ls.D)[0, 0])) < 1e-12:
        raise NanoposError("the loop is not well posed: 1 + L(∞) = 0 (no closed-loop system)")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return np.asarray(control.feedback(Ls, 1).poles(), complex)


def is_closed_loop_stable(L) -> bool:
    """True if the unity-feedback loop around L is well posed and internally stable (closed-loop poles).

    Parameters
    ----------
    L : control.LTI
        SISO loop model.

    Returns
    -------
    bool
        Closed-loop stability (False for an ill-posed loop).

    Raises
    ------
    NanoposError
        If ``L`` is frequency response data (no model to take poles of).
    """
    try:
        poles = closed_loop_poles(L)
    except NanoposError:
        if _is_frd(L):
            raise
        return False
    if control.isdtime(L, strict=True):
        return bool(np.all(np.abs(poles) < 1))
    return bool(np.all(np.real(poles) < 0))


def gain_at_db(sys, f_hz: float) -> float:
    """|sys(j2πf)| in dB.

    Parameters
    ----------
    sys : control.LTI
        SISO system.
    f_hz : float
        Frequency [Hz].

    Returns
    -------
    float
        Gain [dB].
    """
    return float(20 * np.log10(abs(freqresp(sys, f_hz))))


def phase_at_deg(sys, f_hz: float) -> float:
    """∠sys(j2πf) in degrees, wrapped to (-180, 180].

    Parameters
    ----------
    sys : control.LTI
        SISO system.
    f_hz : float
        Frequency [Hz].

    Returns
    -------
    float
        Phase [deg].
    """
    return float(np.degrees(np.angle(freqresp(sys, f_hz))))


def peak_sensitivity(L, f_hz: np.ndarray | None = None) -> tuple[float, float]:
    """(max |S| in dB, frequency [Hz] where it occurs) over the grid.

    Parameters
    ----------
    L : control.LTI
        SISO loop transfer function; S = 1/(1+L).
    f_hz : array_like, optional
        Grid [Hz]; default :func:`default_grid`.

    Returns
    -------
    peak_db : float
        max |S| over the grid [dB].
    f_peak_hz : float
        Where it occurs [Hz].
    """
    f = _grid(L, f_hz)
    s = np.abs(1 / (1 + freqresp(L, f)))
    i = int(np.argmax(s))
    return float(20 * np.log10(s[i])), float(f[i])


# --------------------------------------------------------------------------- bandwidths
def open_loop_bandwidth_hz(G, drop_db: float = -3.0) -> float:
    """First frequency [Hz] where |G| falls ``drop_db`` below its DC gain (§3.2.1).

    Parameters
    ----------
    G : control.LTI
        SISO system.
    drop_db : float
        Negative drop [dB] that defines the bandwidth.

    Returns
    -------
    float
        Bandwidth [Hz] (python-control's ``bandwidth`` in hertz).

    Raises
    ------
    NanoposError
        If ``G`` is not a SISO python-control LTI system.
    """
    _check_siso(G)
    return float(control.bandwidth(G, drop_db)) / (2 * np.pi)


def bandwidth_hz(sys, drop_db: float = -3.0, f_hz: np.ndarray | None = None) -> float:
    """First frequency [Hz] where |sys| falls ``drop_db`` below its DC gain.

    python-control's ``bandwidth`` in hertz, searched on the adaptive grid.

    Parameters
    ----------
    sys : control.LTI
        SISO system, continuous or discrete.
    drop_db : float
        Negative drop [dB] that defines the bandwidth.
    f_hz : array_like, optional
        Search grid [Hz]; default :func:`default_grid`.

    Returns
    -------
    float
        nan for an infinite DC gain, inf if |sys| never drops that far.
    """
    _check_siso(sys)
    if not (np.isscalar(drop_db) and drop_db < 0):
        raise NanoposError(f"drop_db must be a negative number of dB, got {drop_db!r}")
    dc = _dc_value(sys)
    if not np.isfinite(dc):
        return float("nan")
    if dc == 0:
        return float("inf")
    target = 20 * np.log10(abs(dc)) + drop_db
    fun = lambda x: 20 * np.log10(abs(freqresp(sys, x)) + 1e-300) - target  # noqa: E731
    f = _grid(sys, f_hz)
    below = np.nonzero(fun(f) < 0)[0]
    if not below.size:
        return float("inf")
    i = int(below[0])
    if i == 0:
        return float(brentq(fun, 0.0, f[0], xtol=1e-14 * f[0]))
    return float(_refine(fun, f, [(i - 1, i)])[0])


def closed_loop_bandwidth_hz(L, drop_db: float = -3.0, f_hz: np.ndarray | None = None) -> float:
    """Closed-loop bandwidth [Hz]: first frequency where |T| = |L/(1+L)| falls ``drop_db`` below |T(0)|.

    Parameters
    ----------
    L : control.LTI
        SISO loop transfer function.
    drop_db : float
        Negative drop [dB] that defines the bandwidth.
    f_hz : array_like, optional
        Search grid [Hz]; default :func:`default_grid`.

    Returns
    -------
    float
        Bandwidth [Hz]; nan for an infinite DC gain of T, inf if |T| never drops that far.

    Raises
    ------
    NanoposError
        If ``drop_db`` is not a negative number.
    """
    return bandwidth_hz(complementary_sensitivity(L), drop_db, f_hz)


def sensitivity_bandwidth_hz(L, level_db: float = -3.0, f_hz: np.ndarray | None = None) -> float:
    """Sensitivity bandwidth: first frequency [Hz] where |S| crosses ``level_db`` from below (§3.3).

    This is the thesis' definition taken literally.  Lightly damped plant zeros put
    notches in |L| that can make |S| cross -3 dB early; see
    :func:`level_crossings_hz` for all crossings.

    Parameters
    ----------
    L : control.LTI
        SISO loop transfer function; S = 1/(1+L).
    level_db : float
        Level [dB].
    f_hz : array_like, optional
        Search grid [Hz]; default :func:`default_grid`.

    Returns
    -------
    float
        Sensitivity bandwidth [Hz].

    Raises
    ------
    NanoposError
        If |S| never crosses ``level_db`` from below in the grid.
    """
    x = level_crossings_hz(sensitivity(L), level_db, f_hz, direction="up")
    if not len(x):
        raise NanoposError(f"|S| never crosses {level_db} dB from below in the frequency grid")
    return float(x[0])


# --------------------------------------------------------------------------- sampling
def zoh_phase_loss_deg(f_hz, loop_rate_hz: float, delay_samples: float = 0.0):
    """Phase lag [deg] of a zero-order hold (half a sample) plus ``delay_samples`` of delay.

    φ = 360·f·(1/2 + d)/f_s.  With d = 0 this is the classic ZOH estimate.

    Parameters
    ----------
    f_hz : float or array_like
        Frequencies [Hz].
    loop_rate_hz : float
        Sample rate f_s [Hz].
    delay_samples : float
        Extra delay d [samples], >= 0.

    Returns
    -------
    numpy.ndarray
        Phase lag [deg], same shape as ``f_hz``.

    Raises
    ------
    NanoposError
        If ``loop_rate_hz`` <= 0 or ``delay_samples`` < 0.
    """
    if loop_rate_hz <= 0:
        raise NanoposError(f"loop rate must be positive, got {loop_rate_hz} Hz")
    if delay_samples < 0:
        raise NanoposError(f"delay must be >= 0 samples, got {delay_samples}")
    return 360.0 * np.asarray(f_hz, float) * (0.5 + delay_samples) / loop_rate_hz


def sampled_loop(P, C, loop_rate_hz: float, controller_method: str = "tustin", delay_samples: int = 0):
    """Discrete loop L(z) = P_zoh(z)·C_d(z)·z^-d at ``loop_rate_hz`` (P by ZOH, C by ``controller_method``).

    P and C are realised with :func:`conditioned_ss` (a balanced cascade of first- and
    second-order sections for a TransferFunction) before sampling: the companion form of
    multiplied-out polynomials with poles clustered near z = 1 is so ill-conditioned at a
    10 kHz rate that the Tustin transform's linear solves lose all accuracy (scipy
    ``LinAlgWarning``).  Returned as a balanced state space.

    Parameters
    ----------
    P : control.LTI
        Continuous SISO plant.
    C : control.LTI
        Continuous SISO controller.
    loop_rate_hz : float
        Sample rate [Hz].
    controller_method : str
        ``control.sample_system`` method for C ("tustin", "zoh", ...).
    delay_samples : int
        Loop delay d [samples].

    Returns
    -------
    control.StateSpace
        Discrete loop with dt = 1/``loop_rate_hz`` [s].

    Raises
    ------
    NanoposError
        If ``loop_rate_hz`` <= 0, or P or C cannot be realised (see :func:`conditioned_ss`).
    """
    if loop_rate_hz <= 0:
        raise NanoposError(f"loop rate must be positive, got {loop_rate_hz} Hz")
    dt = 1.0 / loop_rate_hz
    Pd = control.sample_system(conditioned_ss(P), dt, "zoh")
    Cd = control.sample_system(conditioned_ss(C), dt, controller_method)
    L = Pd * Cd
    if delay_samples:
        L = L * control.ss(control.tf([1], [1] + [0] * int(delay_samples), dt))
    return _balance(L)

# --------------------------------------------------------------------------- tracking
def sine_tracking_error_amplitude(T, f_hz: float, amplitude: float, F=None) -> float:
    """Steady-state error amplitude of a sine of ``amplitude`` through T (and pre-filter F).

    e = r - y, so |E| = A·|1 - T(jω)F(jω)| (F = 1 if None).  Same unit as ``amplitude``.

    Parameters
    ----------
    T : control.LTI
        Complementary sensitivity (reference to position).
    f_hz : float
        Sine frequency [Hz].
    amplitude : float
        Sine amplitude A (any unit, e.g. [m]).
    F : control.LTI, optional
        Reference pre-filter; None for F = 1.

    Returns
    -------
    float
        Error amplitude, in the unit of ``amplitude``.
    """
    h = freqresp(T, f_hz)
    if F is not None:
        h = h * freqresp(F, f_hz)
    return float(amplitude * abs(1 - h))


# --------------------------------------------------------------------------- waterbed
def waterbed_lower_bound(alpha: float, omega1: float, omega_c: float, epsilon: float, k: float) -> float:
    """Lower bound on sup_{ω∈(ω1,ωc)} ln|S(jω)|, Eq. (3.8).

    Given |S| ≤ α < 1 for ω ≤ ω1 (Eq. 3.6) and |T| < ε(ωc/ω)^(1+k) for ω > ωc (Eq. 3.7),
    sup ln|S| ≥ [ω1·ln(1/α) − 3εωc/(2k)] / (ωc − ω1).  Frequencies in any one unit.
    Returns the bound in nepers (natural log); multiply by 20/ln(10) for dB.

    Parameters
    ----------
    alpha : float
        Bound α on |S| below ω1, in (0, 1).
    omega1 : float
        Upper end ω1 of the low-frequency band (any frequency unit, the same as ``omega_c``).
    omega_c : float
        Start ωc of the high-frequency band, > ``omega1``.
    epsilon : float
        ε of Eq. (3.7), in (0, 1/2).
    k : float
        Roll-off exponent k > 0 of Eq. (3.7).

    Returns
    -------
    float
        Bound on sup ln|S| [Np].

    Raises
    ------
    NanoposError
        If any argument is outside its range.
    """
    if not (0 < alpha < 1):
        raise NanoposError(f"alpha must be in (0, 1), got {alpha}")
    if not (0 < omega1 < omega_c):
        raise NanoposError(f"need 0 < omega1 < omega_c, got omega1={omega1}, omega_c={omega_c}")
    if not (0 < epsilon < 0.5):
        raise NanoposError(f"epsilon must be in (0, 1/2), got {epsilon}")
    if k <= 0:
        raise NanoposError(f"k must be > 0, got {k}")
    return (omega1 * np.log(1 / alpha) - 3 * epsilon * omega_c / (2 * k)) / (omega_c - omega1)


@dataclass(frozen=True)
class WaterbedCheck:
    """Eq. (3.6)-(3.8) evaluated for a given loop.

    Attributes
    ----------
    alpha : float
        α = max |S| on (0, f1] [-].
    f1_hz : float
        Upper end f1 of the low-frequency band [Hz].
    fc_hz : float
        Start fc of the high-frequency band [Hz].
    epsilon : float
        ε, the smallest value with |T| ≤ ε(fc/f)^(1+k) for f > fc [-].
    k : float
        Roll-off exponent k of Eq. (3.7) [-].
    bound_db : float
        The lower bound of Eq. (3.8) on the peak of |S| on (f1, fc) [dB].
    actual_peak_db : float
        The actual peak of |S| on (f1, fc) [dB].
    """

    alpha: float
    f1_hz: float
    fc_hz: float
    epsilon: float
    k: float
    bound_db: float
    actual_peak_db: float


def waterbed_check(L, f1_hz: float, fc_hz: float, k: float, f_hz: np.ndarray | None = None) -> WaterbedCheck:
    """Evaluate the waterbed bound for loop L.

    α = max |S| on (0, f1]; ε = the smallest value with |T| ≤ ε(fc/f)^(1+k) for f > fc;
    the bound of Eq. (3.8) is compared with the actual peak of |S| on (f1, fc).
    Raises if ε ≥ 1/2 (Eq. 3.7's premise fails for this fc, k).

    Parameters
    ----------
    L : control.LTI
        SISO loop transfer function.
    f1_hz : float
        Upper end f1 of the low-frequency band [Hz].
    fc_hz : float
        Start fc of the high-frequency band [Hz].
    k : float
        Roll-off exponent k > 0 of Eq. (3.7).
    f_hz : array_like, optional
        Grid [Hz]; default :func:`default_grid`.

    Returns
    -------
    WaterbedCheck
        α, f1 [Hz], fc [Hz], ε, k, the bound [dB] and the actual peak of |S| on (f1, fc) [dB].

    Raises
    ------
    NanoposError
        If ε ≥ 1/2 or another premise of :func:`waterbed_lower_bound` fails.
    """
    f = default_grid(L) if f_hz is None else np.asarray(f_hz, float)
    S = np.abs(freqresp(sensitivity(L), f))
    T = np.abs(freqresp(complementary_sensitivity(L), f))
    lo, hi = f <= f1_hz, f > fc_hz
    mid = (~lo) & (~hi)
    alpha = float(S[lo].max())
    eps = float(np.max(T[hi] * (f[hi] / fc_hz) ** (1 + k)))
    bound = waterbed_lower_bound(alpha, f1_hz, fc_hz, eps, k)
    return WaterbedCheck(alpha, f1_hz, fc_hz, eps, k, float(bound * 20 / np.log(10)),
                         float(20 * np.log10(S[mid].max())))


# --------------------------------------------------------------------------- areas
def magnitude_area(sys, f_lo_hz: float, f_hi_hz: float, n: int = 20000) -> float:
    """Area under |sys(j2πf)| on a linear frequency axis between f_lo and f_hi [unit·Hz].

    Parameters
    ----------
    sys : control.LTI
        SISO system.
    f_lo_hz : float
        Lower end [Hz], > 0.
    f_hi_hz : float
        Upper end [Hz], > ``f_lo_hz``.
    n : int
        Number of (logarithmically spaced) integration points.

    Returns
    -------
    float
        ∫|sys| df [unit of sys · Hz] (trapezoid rule).

    Raises
    ------
    NanoposError
        If not 0 < ``f_lo_hz`` < ``f_hi_hz``.
    """
    if not (0 < f_lo_hz < f_hi_hz):
        raise NanoposError(f"need 0 < f_lo < f_hi, got {f_lo_hz}, {f_hi_hz}")
    f = np.logspace(np.log10(f_lo_hz), np.log10(f_hi_hz), n)
    from scipy.integrate import trapezoid

    return float(trapezoid(np.abs(freqresp(sys, f)), f))


def area_ratio(G, T_di, f_lo_hz: float = 1.0, f_hi_hz: float = 1000.0) -> float:
    """Ratio of the areas under |G| and |T_di| (§5.2, Fig. 5.6), linear frequency axis.

    Parameters
    ----------
    G : control.LTI
        Open-loop plant.
    T_di : control.LTI
        Input disturbance transfer function, Eq. (5.4).
    f_lo_hz : float
        Lower end of the band [Hz].
    f_hi_hz : float
        Upper end of the band [Hz].

    Returns
    -------
    float
        Area ratio (dimensionless).

    Raises
    ------
    NanoposError
        If not 0 < ``f_lo_hz`` < ``f_hi_hz``.
    """
    return magnitude_area(G, f_lo_hz, f_hi_hz) / magnitude_area(T_di, f_lo_hz, f_hi_hz)


def rms_gain_ratio(G, T_di, f_lo_hz: float = 1.0, f_hi_hz: float = 1000.0, n: int = 20000) -> float:
    """sqrt(∫|G|² df / ∫|T_di|² df): the RMS-noise ratio for white input noise in the band.

    Parameters
    ----------
    G : control.LTI
        Open-loop plant.
    T_di : control.LTI
        Input disturbance transfer function, Eq. (5.4).
    f_lo_hz : float
        Lower end of the band [Hz].
    f_hi_hz : float
        Upper end of the band [Hz].
    n : int
        Number of (logarithmically spaced) integration points.

    Returns
    -------
    float
        RMS gain ratio (dimensionless).
    """
    from scipy.integrate import trapezoid

    f = np.logspace(np.log10(f_lo_hz), np.log10(f_hi_hz), n)
    g = np.abs(freqresp(G, f)) ** 2
    t = np.abs(freqresp(T_di, f)) ** 2
    return float(np.sqrt(trapezoid(g, f) / trapezoid(t, f)))


# --------------------------------------------------------------------------- gain search
def reconciling_gain(metric, target: float, k_lo: float = 0.3, k_hi: float = 1.5, n: int = 241) -> float | None:
    """Loop-gain factor k (k_lo..k_hi) for which ``metric(k)`` equals ``target``, or None.

    Scans k on a grid and refines the first sign change with Brent's method.  Used to
    document which gain factor would reconcile a printed model with a reported number;
    never used to change a computed value.

    Parameters
    ----------
    metric : callable
        ``metric(k) -> float`` for a loop-gain factor k.
    target : float
        Value sought, in the unit of ``metric``.
    k_lo : float
        Lower end of the scanned gain factors.
    k_hi : float
        Upper end of the scanned gain factors.
    n : int
        Number of grid points.

    Returns
    -------
    float or None
        The first k with ``metric(k) == target``; None if there is no sign change.
    """
    ks = np.linspace(k_lo, k_hi, n)
    vals = np.array([metric(k) - target for k in ks])
    idx = np.where(np.sign(vals[:-1]) * np.sign(vals[1:]) < 0)[0]
    if not len(idx):
        return None
    i = idx[0]
    return float(brentq(lambda k: metric(k) - target, ks[i], ks[i + 1], xtol=1e-6))
