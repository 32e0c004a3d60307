"""Continuous-time transfer-function fitting to frequency-response data (Eqs. 3.1, 5.2).

The thesis fits its plants with MATLAB's ``invfreqs`` [104].  Python has no equivalent
(scipy issue 4497), so this module provides one:

* :func:`fit_sk` - Levy's linearised least squares (Levy 1959) refined by
  Sanathanan-Koerner iterations (Sanathanan & Koerner 1963), with per-point weights,
  chosen numerator/denominator orders, stability enforcement by reflecting unstable poles
  into the left half plane (as ``invfreqs``/``polystab``), a fixed known delay
  exp(-s tau) or a fixed known factor such as the NMP pair (s - 7500)/(s + 7500) of
  Eq. (5.2), and an optional final Gauss-Newton (output-error) refinement like
  ``invfreqs(..., iter)``;
* :func:`fit_aaa` - second method: poles from scipy's AAA rational approximation
  (``scipy.interpolate.AAA``, Nakatsukasa-Sete-Trefethen 2018) applied to the
  conjugate-symmetric data, reflected stable, then the numerator of the chosen order by
  weighted linear least squares;
* :func:`fit_report` - relative error per frequency band;
* :func:`modal_table`, :func:`first_resonance_hz`, :func:`real_poles_hz` - read the
  physics (natural frequencies [Hz], damping ratios) off a fitted model.

Frequencies are in Hz at the interface, angular frequencies [rad/s] inside the models.
Fitting is done in the scaled variable sigma = s / omega0 (omega0 = highest fitted
angular frequency) to keep the Vandermonde columns well conditioned.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np

from nanopos.errors import NanoposError
from nanopos.identify.frf import FRF


@dataclass
class FitResult:
    """A fitted model ``tf(s) * exp(-s delay_s)`` (times the zero-order-hold droop
    sinc(f/hold_fs) in :meth:`response` when the data came through a DAC at ``hold_fs``).

    Attributes
    ----------
    tf : control.TransferFunction
        The fitted model in s (SI: output unit per input unit, e.g. m/V), including any fixed
        known factor.
    delay_s : float
        Fixed delay in s (not part of ``tf``).
    method : str
        Fitter used (e.g. ``"Levy + Sanathanan-Koerner"``, ``"AAA poles + LS numerator"``).
    orders : tuple of int
        (numerator, denominator) degree of ``tf``.
    iterations : int
        SK iterations run (1 for AAA).
    converged : bool
        Whether the SK iteration met its tolerance.
    cost : float
        Weighted squared error of the fit.
    reflected : int
        Number of unstable denominator roots reflected into the left half-plane (see
        :func:`reflect_unstable`).
    info : dict
        Extra data of the fitter, e.g. ``omega0_rad_s`` (frequency scaling [rad/s]),
        ``weights``, ``delay_scan``.
    hold_fs : float or None
        Rate in Hz of the zero-order hold (DAC) the data came through; None: no hold droop.
    """

    tf: object
    delay_s: float = 0.0
    method: str = ""
    orders: tuple[int, int] = (0, 0)
    iterations: int = 0
    converged: bool = True
    cost: float = float("nan")
    reflected: int = 0
    info: dict = field(default_factory=dict)
    hold_fs: float | None = None

    @property
    def num(self) -> np.ndarray:
        """Numerator coefficients in s (highest power first), SI."""
        return np.asarray(self.tf.num[0][0], dtype=float)

    @property
    def den(self) -> np.ndarray:
        """Denominator coefficients in s (highest power first, monic), SI."""
        return np.asarray(self.tf.den[0][0], dtype=float)

    def poles(self) -> np.ndarray:
        """Poles [rad/s].

        Returns
        -------
        numpy.ndarray
            Roots of the denominator [rad/s].
        """
        return np.roots(self.den)

    def zeros(self) -> np.ndarray:
        """Zeros [rad/s].

        Returns
        -------
        numpy.ndarray
            Roots of the numerator [rad/s].
        """
        return np.roots(self.num)

    def response(self, f_hz: np.ndarray) -> np.ndarray:
        """Complex response of the model (with delay and hold droop) at ``f_hz`` [Hz].

        Parameters
        ----------
        f_hz : numpy.ndarray
            Frequencies [Hz].

        Returns
        -------
        numpy.ndarray
            Complex response [output unit/input unit], same shape as ``f_hz``.
        """
        f = np.asarray(f_hz, dtype=float)
        s = 2j * np.pi * f
        h = np.polyval(self.num, s) / np.polyval(self.den, s) * np.exp(-s * self.delay_s)
        return h * zoh_droop(f, self.hold_fs)

    def dc_gain(self) -> float:
        """Static gain [output/input] (inf for a pole at the origin).

        Returns
        -------
        float
            tf(0) [output unit/input unit].
        """
        d = self.den[-1]
        return float(self.num[-1] / d) if d != 0 else float("inf")


# --------------------------------------------------------------------------- helpers


def nmp_pair(a_rad_s: float) -> tuple[np.ndarray, np.ndarray]:
    """The all-pass factor (s - a)/(s + a) of Eq. (5.2) (a = 7500 rad/s there) as (num, den).

    Parameters
    ----------
    a_rad_s : float
        Zero/pole frequency a [rad/s], > 0.

    Returns
    -------
    num : numpy.ndarray
        [1, -a], s-polynomial.
    den : numpy.ndarray
        [1, a], s-polynomial.

    Raises
    ------
    NanoposError
        If ``a_rad_s`` is not a positive number.
    """
    if not (np.isfinite(a_rad_s) and a_rad_s > 0):
        raise NanoposError(f"NMP pair frequency must be a positive number of rad/s, got {a_rad_s!r}")
    return np.array([1.0, -a_rad_s]), np.array([1.0, a_rad_s])


def reflect_unstable(poly: np.ndarray) -> tuple[np.ndarray, int]:
    """Reflect roots with positive real part into the LHP (like MATLAB ``polystab``, s-domain).

    Returns the new real polynomial with the same leading coefficient and how many roots
    were reflected.  Magnitude response of B/A is unchanged by the reflection.

    Parameters
    ----------
    poly : numpy.ndarray
        Real s-polynomial coefficients, highest power first.

    Returns
    -------
    poly : numpy.ndarray
        The reflected polynomial.
    reflected : int
        Number of roots reflected.
    """
    poly = np.asarray(poly, dtype=float)
    r = np.roots(poly)
    bad = r.real > 0
    if not np.any(bad):
        return poly, 0
    r = np.where(bad, -r.real + 1j * r.imag, r)
    return np.real(poly[0] * np.poly(r)), int(np.count_nonzero(bad))


def _weights(frf: FRF, weights) -> np.ndarray:
    H = frf.response
    if isinstance(weights, str) and weights == "auto":
        weights = "variance" if frf.variance is not None and np.all(frf.variance > 0) else "relative"
    if weights is None or (isinstance(weights, str) and weights == "relative"):
        w = 1.0 / np.maximum(np.abs(H) ** 2, np.finfo(float).tiny)
    elif isinstance(weights, str) and weights == "uniform":
        w = np.ones(H.size)
    elif isinstance(weights, str) and weights == "variance":
        if frf.variance is None:
            raise NanoposError("weights='variance' needs an FRF with a variance (use the periodic estimator)")
        w = 1.0 / np.maximum(frf.variance, np.finfo(float).tiny * np.abs(H) ** 2 + np.finfo(float).tiny)
    elif isinstance(weights, str) and weights == "coherence":
        if frf.coherence is None:
            raise NanoposError("weights='coherence' needs an FRF with a coherence")
        c = np.clip(frf.coherence, 0, 1 - 1e-12)
        w = c / (1 - c) / np.maximum(np.abs(H) ** 2, np.finfo(float).tiny)
    elif isinstance(weights, str):
        raise NanoposError(f"weights must be 'relative', 'uniform', 'variance', 'coherence' or an array; got '{weights}'")
    else:
        w = np.asarray(weights, dtype=float)
        if w.shape != H.shape or np.any(w < 0) or not np.all(np.isfinite(w)):
            raise NanoposError(f"weights must be {H.size} finite non-negative numbers")
    return w / np.max(w)


def zoh_droop(f_hz: np.ndarray, hold_fs: float | None) -> np.ndarray:
    """Magnitude droop sinc(f/fs) of a zero-order hold at ``hold_fs`` [Hz] (1 if None).

    A DAC holding each sample for T = 1/fs multiplies the response by
    exp(-j w T/2) sin(w T/2)/(w T/2); the half-sample delay is left to ``delay_s``, this is
    the real part of the factor (-1.6 % at 1 kHz for fs = 10 kHz).

    Parameters
    ----------
    f_hz : array_like
        Frequencies [Hz].
    hold_fs : float or None
        Hold rate [Hz]; None: no hold.

    Returns
    -------
    numpy.ndarray
        Droop factor [-], same shape as ``f_hz``.
    """
    f = np.asarray(f_hz, dtype=float)
    if hold_fs is None:
        return np.ones_like(f)
    return np.sinc(f / hold_fs)


# Highest model order accepted: beyond it the powers of s overflow / the least-squares
# problems lose all precision (double precision, even with frequency scaling).
MAX_ORDER = 30


def _prepare(frf: FRF, nb: int, na: int, known, delay_s: float, hold_fs: float | None = None):
    if not isinstance(frf, FRF):
        raise NanoposError("fit needs an FRF (see nanopos.identify.frf)")
    for name, v in (("numerator order", nb), ("denominator order", na)):
        if int(v) != v or v < 0:
            raise NanoposError(f"{name} must be a non-negative integer, got {v!r}")
    kn, kd = (np.array([1.0]), np.array([1.0])) if known is None else (
        np.atleast_1d(np.asarray(known[0], dtype=float)), np.atleast_1d(np.asarray(known[1], dtype=float)))
    if int(na) > MAX_ORDER:
        raise NanoposError(f"denominator order {na} is above {MAX_ORDER}: polynomials in s of such degree are "
                           "numerically meaningless; split the band or lower the order (Eq. 5.2 has 11)")
    nb_free, na_free = int(nb) - (kn.size - 1), int(na) - (kd.size - 1)
    if nb_free < 0 or na_free < 1:
        raise NanoposError(f"orders ({nb}/{na}) leave nothing to fit after the known factor "
                           f"of degree {kn.size - 1}/{kd.size - 1}")
    if nb_free > na_free:
        raise NanoposError(f"numerator order {nb} exceeds denominator order {na}: the model must be proper")
    if not np.isfinite(delay_s) or delay_s < 0:
        raise NanoposError(f"delay must be a non-negative number of seconds, got {delay_s!r}")
    H = np.asarray(frf.response, dtype=complex)
    f = np.asarray(frf.f_hz, dtype=float)
    if f.size < nb_free + na_free + 1:
        raise NanoposError(f"{f.size} frequency points cannot determine {nb_free + na_free + 1} coefficients")
    if not np.all(np.isfinite(H)) or np.any(f <= 0):
        raise NanoposError("FRF must have finite responses at positive frequencies")
    s = 2j * np.pi * f
    if hold_fs is not None and not (np.isfinite(hold_fs) and hold_fs > 2 * f.max()):
        raise NanoposError(f"hold_fs must be a sample rate above twice the highest frequency, got {hold_fs!r}")
    Hk = np.polyval(kn, s) / np.polyval(kd, s) * np.exp(-s * delay_s) * zoh_droop(f, hold_fs)
    return f, s, H / Hk, kn, kd, nb_free, na_free


def _assemble(b_sig, a_sig, w0, kn, kd, order_nb, order_na):
    """Unscale sigma-domain coefficients (ascending) to an s-domain TF times the known factor."""
    import control

    b = b_sig / w0 ** np.arange(b_sig.size)
    a = a_sig / w0 ** np.arange(a_sig.size)
    num = np.polymul(b[::-1], kn) / a[-1]
    den = np.polymul(a[::-1], kd) / a[-1]
    den_lead = den[0]
    return control.tf(num / den_lead, den / den_lead)


def _numerator_ls(sig, Hn, a_sig, nb, sw):
    """Weighted LS numerator (ascending, sigma-domain) for a fixed denominator."""
    A = np.polyval(a_sig[::-1], sig)
    M = (sig[:, None] ** np.arange(nb + 1)) / A[:, None] * sw[:, None]
    rhs = Hn * sw
    Mr = np.vstack([M.real, M.imag])
    rr = np.concatenate([rhs.real, rhs.imag])
    scale = np.linalg.norm(Mr, axis=0)
    scale[scale == 0] = 1
    x = np.linalg.lstsq(Mr / scale, rr, rcond=None)[0] / scale
    return x


def _cost(sig, Hn, b_sig, a_sig, w):
    e = np.polyval(b_sig[::-1], sig) / np.polyval(a_sig[::-1], sig) - Hn
    return float(np.sum(w * np.abs(e) ** 2))


# --------------------------------------------------------------------------- fitters


def fit_sk(frf: FRF, nb: int, na: int, weights="relative", max_iter: int = 50, tol: float = 1e-10,
           stable: bool = True, known: tuple[Sequence[float], Sequence[float]] | None = None,
           delay_s: float = 0.0, refine: bool = True,
           on_iteration: Callable[[int, float], None] | None = None, hold_fs: float | None = None,
           refine_delay: bool = False) -> FitResult:
    """invfreqs-equivalent fit of B(s)/A(s) (deg B = nb, deg A = na) to ``frf``.

    Levy's linearisation minimises sum_i w_i |B(s_i) - H_i A(s_i)|^2 (A monic); each
    Sanathanan-Koerner iteration divides the weights by |A_prev(s_i)|^2 so that the
    converged solution minimises the true (output) error sum_i w_i |B/A - H_i|^2 to first
    order.  With ``stable`` unstable roots of A are reflected each iteration.  ``known`` =
    (num, den) s-polynomials of a fixed factor (e.g. :func:`nmp_pair`), included in nb/na;
    ``delay_s`` [s] a fixed delay.  ``refine`` runs a final Gauss-Newton output-error
    minimisation (scipy.optimize.least_squares) from the SK solution; with ``refine_delay``
    the delay is a free parameter of that step (``delay_s`` is its start).  ``hold_fs`` [Hz]: the
    data were measured through a zero-order hold at this rate; its sinc droop is divided out
    (see :func:`zoh_droop`) so that ``tf`` is the continuous plant.

    ``weights``: 'relative' (1/|H|^2, default; errors are relative), 'uniform', 'variance'
    (1/var H, from :func:`~nanopos.identify.frf.periodic_estimate`: the maximum-likelihood
    weighting for output noise), 'auto' (variance if the FRF has one, else relative),
    'coherence', or an array.

    Parameters
    ----------
    frf : FRF
        Frequency response data: f_hz [Hz], response [output unit/input unit].
    nb : int
        Numerator degree (including the known factor's).
    na : int
        Denominator degree (including the known factor's).
    weights : str or array_like
        'relative', 'uniform', 'variance', 'auto', 'coherence' or one non-negative weight per
        frequency (see :func:`fit_sk`).
    max_iter : int
        Most SK iterations.
    tol : float
        Relative change of A below which the iteration has converged.
    stable : bool
        Reflect unstable poles into the left half plane.
    known : tuple of sequence of float, optional
        (num, den) s-polynomials of a fixed known factor (e.g. :func:`nmp_pair`), SI.
    delay_s : float
        Fixed pure delay [s], >= 0.
    refine : bool
        Run the final Gauss-Newton output-error step.
    on_iteration : callable, optional
        ``on_iteration(iteration, cost)`` called after each SK iteration.
    hold_fs : float, optional
        Rate [Hz] of the zero-order hold the data came through; its droop is divided out.
    refine_delay : bool
        Free the delay in the Gauss-Newton step.

    Returns
    -------
    FitResult
        The model (SI), delay [s], method, orders, iterations and weighted cost.

    Raises
    ------
    NanoposError
        If the orders are invalid or too high for the data, the model would be improper, the
        delay is negative, the weights or ``hold_fs`` are invalid, or the data are not finite.
    """
    f, s, Hn, kn, kd, nbf, naf = _prepare(frf, nb, na, known, delay_s, hold_fs)
    w = _weights(frf, weights)
    w0 = float(np.max(np.abs(s)))
    sig = s / w0
    sw = np.sqrt(w)
    Vb = sig[:, None] ** np.arange(nbf + 1)
    Va = -Hn[:, None] * sig[:, None] ** np.arange(naf)
    rhs0 = Hn * sig**naf
    a = np.zeros(naf + 1)
    a[-1] = 1.0
    A_prev = np.ones(sig.size, dtype=complex)
    converged, reflected, it = False, 0, 0
    ever_reflected = False
    b = np.zeros(nbf + 1)
    for it in range(1, max_iter + 1):
        wt = sw / np.abs(A_prev)
        M = np.hstack([Vb, Va]) * wt[:, None]
        rhs = rhs0 * wt
        Mr = np.vstack([M.real, M.imag])
        rr = np.concatenate([rhs.real, rhs.imag])
        scale = np.linalg.norm(Mr, axis=0)
        scale[scale == 0] = 1
        x = np.linalg.lstsq(Mr / scale, rr, rcond=None)[0] / scale
        b = x[: nbf + 1]
        a_new = np.concatenate([x[nbf + 1:], [1.0]])
        if stable:  # reflect unstable roots of A, keep B: |B/A| is unchanged (invfreqs/polystab)
            p, k = reflect_unstable(a_new[::-1])
            a_new = p[::-1] / p[0]
            reflected = k
            ever_reflected = ever_reflected or k > 0
        change = np.linalg.norm(a_new - a) / np.linalg.norm(a_new)
        a = a_new
        A_prev = np.polyval(a[::-1], sig)
        if on_iteration is not None:
            on_iteration(it, _cost(sig, Hn, b, a, w))
        if change < tol:
            converged = True
            break
    method = "Levy + Sanathanan-Koerner"
    cost = _cost(sig, Hn, b, a, w)
    if refine and not (stable and reflected):
        # (skipped when the SK solution needed reflection: the data are not those of a stable
        # model of this order, and the magnitude-preserving reflected fit is kept)
        b2, a2, c2, th = _gauss_newton(sig, Hn, b, a, w, stable, nbf, refine_delay)
        if c2 < cost:
            b, a, cost = b2, a2, c2
            delay_s = delay_s + th / w0
            method += " + Gauss-Newton" + (" (with delay)" if refine_delay else "")
    tf = _assemble(b, a, w0, kn, kd, nb, na)
    return FitResult(tf, delay_s, method, (int(nb), int(na)), it, converged, cost, reflected,
                     {"omega0_rad_s": w0, "weights": weights if isinstance(weights, str) else "array",
                      "reflected_during_iterations": ever_reflected}, hold_fs)


def _gauss_newton(sig, Hn, b, a, w, stable, nbf, refine_delay=False):
    """Output-error refinement of (b, a) (ascending, sigma-domain, a monic) and, with
    ``refine_delay``, of an extra delay theta = omega0 * d_tau.  Returns (b, a, cost, theta)."""
    from scipy.optimize import least_squares

    sw = np.sqrt(w)
    na = a.size - 1
    nd = 1 if refine_delay else 0

    def unpack(x):
        return x[: nbf + 1], np.concatenate([x[nbf + 1: nbf + 1 + na], [1.0]]), (x[-1] if nd else 0.0)

    def model(bb, aa, th):
        return np.polyval(bb[::-1], sig) / np.polyval(aa[::-1], sig) * np.exp(-sig * th)

    def resid(x):
        bb, aa, th = unpack(x)
        e = (model(bb, aa, th) - Hn) * sw
        return np.concatenate([e.real, e.imag])

    x0 = np.concatenate([b, a[:na], [0.0] * nd])
    try:
        sol = least_squares(resid, x0, method="lm", x_scale="jac", max_nfev=200 * x0.size,
                            xtol=1e-14, ftol=1e-14, gtol=1e-14)
    except Exception:  # pragma: no cover - numerical failure keeps the SK solution
        return b, a, np.inf, 0.0
    bb, aa, th = unpack(sol.x)
    if stable:
        p, k = reflect_unstable(aa[::-1])
        if k:
            aa = p[::-1] / p[0]
    cost = float(np.sum(w * np.abs(model(bb, aa, th) - Hn) ** 2))
    return bb, aa, cost, float(th)


def fit_aaa(frf: FRF, nb: int, na: int, weights="relative", stable: bool = True,
            known: tuple[Sequence[float], Sequence[float]] | None = None, delay_s: float = 0.0,
            hold_fs: float | None = None) -> FitResult:
    """Second fitter: AAA poles (scipy.interpolate.AAA) + weighted LS numerator.

    AAA is run on the conjugate-symmetric data {(j w, H), (-j w, conj H)} with
    ``max_terms = na_free + 1`` (giving na_free poles); the poles are made a real
    polynomial, reflected stable, and the numerator of degree nb is then the weighted
    linear least-squares solution for that denominator.  AAA places its poles by
    minimising the absolute (not relative) error greedily, so it suits data of moderate
    dynamic range best; see :func:`fit_sk` for the arguments.

    Parameters
    ----------
    frf : FRF
        Frequency response data: f_hz [Hz], response [output unit/input unit].
    nb : int
        Numerator degree (including the known factor's).
    na : int
        Denominator degree (including the known factor's).
    weights : str or array_like
        'relative', 'uniform', 'variance', 'auto', 'coherence' or one non-negative weight per
        frequency (see :func:`fit_sk`).
    stable : bool
        Reflect unstable poles into the left half plane.
    known : tuple of sequence of float, optional
        (num, den) s-polynomials of a fixed known factor (e.g. :func:`nmp_pair`), SI.
    delay_s : float
        Fixed pure delay [s], >= 0.
    hold_fs : float, optional
        Rate [Hz] of the zero-order hold the data came through; its droop is divided out.

    Returns
    -------
    FitResult
        The model (SI), delay [s] and weighted cost.

    Raises
    ------
    NanoposError
        As :func:`fit_sk`, if scipy has no AAA (< 1.15), or AAA returns another number of poles.
    """
    try:
        from scipy.interpolate import AAA
    except ImportError as exc:  # pragma: no cover - scipy < 1.15
        raise NanoposError("fit_aaa needs scipy >= 1.15 (scipy.interpolate.AAA)") from exc
    f, s, Hn, kn, kd, nbf, naf = _prepare(frf, nb, na, known, delay_s, hold_fs)
    w = _weights(frf, weights)
    w0 = float(np.max(np.abs(s)))
    sig = s / w0
    z = np.concatenate([sig, np.conj(sig)])
    vals = np.concatenate([Hn, np.conj(Hn)])
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        r = AAA(z, vals, rtol=0.0, max_terms=naf + 1, clean_up=False)
    poles = np.asarray(r.poles())
    if poles.size != naf:
        raise NanoposError(f"AAA returned {poles.size} poles, {naf} were asked for; lower the order")
    a = np.real(np.poly(poles))[::-1]  # ascending, monic
    a = a / a[-1]
    reflected = 0
    if stable:
        p, reflected = reflect_unstable(a[::-1])
        a = p[::-1] / p[0]
    sw = np.sqrt(w)
    b = _numerator_ls(sig, Hn, a, nbf, sw)
    cost = _cost(sig, Hn, b, a, w)
    tf = _assemble(b, a, w0, kn, kd, nb, na)
    return FitResult(tf, delay_s, "AAA poles + LS numerator", (int(nb), int(na)), 1, True, cost, reflected,
                     {"omega0_rad_s": w0, "weights": weights if isinstance(weights, str) else "array"}, hold_fs)


def fit_tf(frf: FRF, nb: int, na: int, method: str = "sk", **kw) -> FitResult:
    """Fit with ``method`` = 'sk' (:func:`fit_sk`), 'aaa' (:func:`fit_aaa`) or 'best'.

    'best' runs both and keeps the one with the lower weighted output error, recording the
    other's cost in ``info['other_cost']``.

    Parameters
    ----------
    frf : FRF
        Frequency response data: f_hz [Hz], response [output unit/input unit].
    nb : int
        Numerator degree (including the known factor's).
    na : int
        Denominator degree (including the known factor's).
    method : {"sk", "aaa", "best"}
        Fitter.
    **kw
        Keyword arguments of the fitter (``weights``, ``stable``, ``known``, ``delay_s`` [s],
        ``hold_fs`` [Hz], ...).

    Returns
    -------
    FitResult
        The fitted model.

    Raises
    ------
    NanoposError
        If the method is unknown, an argument is invalid (see :func:`fit_sk`), or the fit fails
        numerically.
    """
    try:
        return _fit_tf(frf, nb, na, method, **kw)
    except np.linalg.LinAlgError as exc:
        raise NanoposError(f"the {nb}/{na} fit failed numerically ({exc}); lower the orders or narrow "
                           "the frequency band") from None


def _fit_tf(frf: FRF, nb: int, na: int, method: str, **kw) -> FitResult:
    if method == "sk":
        return fit_sk(frf, nb, na, **kw)
    if method == "aaa":
        kw.pop("max_iter", None), kw.pop("tol", None), kw.pop("refine", None), kw.pop("on_iteration", None)
        return fit_aaa(frf, nb, na, **kw)
    if method == "best":
        r1 = fit_sk(frf, nb, na, **kw)
        kw2 = {k: v for k, v in kw.items() if k not in ("max_iter", "tol", "refine", "on_iteration")}
        try:
            r2 = fit_aaa(frf, nb, na, **kw2)
        except NanoposError:
            return r1
        best, other = (r1, r2) if r1.cost <= r2.cost else (r2, r1)
        best.info["other_method"] = other.method
        best.info["other_cost"] = other.cost
        return best
    raise NanoposError(f"fit method must be 'sk', 'aaa' or 'best', got '{method}'")


# --------------------------------------------------------------------------- quality and physics


def fit_report(frf: FRF, fit: FitResult, bands: Sequence[tuple[float, float]] | None = None) -> list[dict]:
    """Relative error |H_fit - H| / |H| per frequency band [Hz].

    A band is lo <= f < hi; the top band includes its upper edge; default: the decades
    covering the data.  Returns one dict per band with points, median and max relative error,
    RMS magnitude error [dB] and RMS phase error [deg]; bands without data are omitted.

    Parameters
    ----------
    frf : FRF
        Frequency response data: f_hz [Hz], response [output unit/input unit].
    fit : FitResult
        The fitted model.
    bands : sequence of (float, float), optional
        (lo, hi) bands [Hz].

    Returns
    -------
    list of dict
        ``band_hz`` [Hz], ``points``, ``median_rel_error`` [-], ``max_rel_error`` [-],
        ``rms_mag_error_db`` [dB] and ``rms_phase_error_deg`` [deg] per band.
    """
    H = frf.response
    Hf = fit.response(frf.f_hz)
    rel = np.abs(Hf - H) / np.abs(H)
    mag_db = 20 * np.log10(np.abs(Hf) / np.abs(H))
    ph = np.degrees(np.angle(Hf / H))
    out = []
    if bands is None:  # whole decades covering the data
        lo_d, hi_d = int(np.floor(np.log10(frf.f_hz.min()))), int(np.ceil(np.log10(frf.f_hz.max())))
        bands = [(10.0**k, 10.0 ** (k + 1)) for k in range(lo_d, max(hi_d, lo_d + 1))]
    bands = list(bands)
    top = max(hi for _, hi in bands)
    for lo, hi in bands:
        m = (frf.f_hz >= lo) & ((frf.f_hz < hi) | ((hi == top) & (frf.f_hz <= hi)))
        if not np.any(m):
            continue
        out.append({"band_hz": [float(lo), float(hi)], "points": int(np.count_nonzero(m)),
                    "median_rel_error": float(np.median(rel[m])), "max_rel_error": float(np.max(rel[m])),
                    "rms_mag_error_db": float(np.sqrt(np.mean(mag_db[m] ** 2))),
                    "rms_phase_error_deg": float(np.sqrt(np.mean(ph[m] ** 2)))})
    return out


def modal_table(roots: np.ndarray) -> list[dict]:
    """Natural frequency [Hz] and damping ratio of each real root / conjugate pair.

    One entry per real root (kind 'real', zeta = +-1) or per pair (kind 'complex', the
    root with positive imaginary part), sorted by frequency.

    Parameters
    ----------
    roots : numpy.ndarray
        Poles or zeros [rad/s].

    Returns
    -------
    list of dict
        ``kind``, ``f_hz`` [Hz], ``zeta`` [-] and ``root`` [rad/s] per entry.
    """
    out = []
    for r in np.asarray(roots, dtype=complex):
        wn = abs(r)
        if abs(r.imag) <= 1e-9 * max(wn, 1.0):
            out.append({"kind": "real", "f_hz": wn / (2 * np.pi), "zeta": float(-np.sign(r.real)) if wn else 1.0,
                        "root": complex(r.real, 0.0)})
        elif r.imag > 0:
            out.append({"kind": "complex", "f_hz": wn / (2 * np.pi), "zeta": float(-r.real / wn), "root": complex(r)})
    out.sort(key=lambda d: d["f_hz"])
    return out


def first_resonance_hz(fit: FitResult, f_min: float = 0.0) -> float:
    """Natural frequency [Hz] of the lowest complex pole pair above ``f_min`` [Hz].

    Parameters
    ----------
    fit : FitResult
        The fitted model.
    f_min : float
        Lowest frequency considered [Hz].

    Returns
    -------
    float
        Natural frequency [Hz].

    Raises
    ------
    NanoposError
        If the model has no complex pole pair at or above ``f_min``.
    """
    for m in modal_table(fit.poles()):
        if m["kind"] == "complex" and m["f_hz"] >= f_min:
            return float(m["f_hz"])
    raise NanoposError("the fitted model has no complex pole pair (no resonance)")


def real_poles_hz(fit: FitResult) -> np.ndarray:
    """Break frequencies [Hz] of the real poles, ascending.

    Parameters
    ----------
    fit : FitResult
        The fitted model.

    Returns
    -------
    numpy.ndarray
        Frequencies [Hz].
    """
    return np.array([m["f_hz"] for m in modal_table(fit.poles()) if m["kind"] == "real"])


def fit_with_delay_search(frf: FRF, nb: int, na: int, max_delay_s: float, n_grid: int = 11,
                          method: str = "sk", scan_points: int = 600, **kw) -> FitResult:
    """Fit with the pure delay [s] chosen in [0, max_delay_s] to minimise the weighted cost.

    A sampled rig lags its continuous model by at least half a sample (zero-order hold of
    the DAC, T/2 = 50 us at 10 kHz: 18 deg at 1 kHz) plus any computation delay; a
    low-order rational model cannot absorb that lag and would bend its poles to mimic it.
    The delay is scanned on ``n_grid`` points with SK fits (on a log-binned copy of the data
    when it has more than ``scan_points`` points, for speed), refined by bounded scalar
    minimisation around the best one; for ``method='sk'`` the final fit on the full data then
    frees the delay in its Gauss-Newton step.  ``info['delay_scan']`` holds the scan.

    Parameters
    ----------
    frf : FRF
        Frequency response data: f_hz [Hz], response [output unit/input unit].
    nb : int
        Numerator degree (including the known factor's).
    na : int
        Denominator degree (including the known factor's).
    max_delay_s : float
        Largest delay scanned [s], > 0.
    n_grid : int
        Number of scanned delays.
    method : {"sk", "aaa", "best"}
        Fitter (see :func:`fit_tf`).
    scan_points : int
        Largest number of data points used during the scan.
    **kw
        Keyword arguments of the fitter (``delay_s`` is ignored).

    Returns
    -------
    FitResult
        The fit at the chosen delay [s]; ``info['delay_scan']`` has the scanned delays [s]
        and costs.

    Raises
    ------
    NanoposError
        If ``max_delay_s`` is not positive, or the final fit fails (see :func:`fit_tf`).
    """
    from scipy.optimize import minimize_scalar

    from nanopos.identify.frf import log_bin

    if not (np.isfinite(max_delay_s) and max_delay_s > 0):
        raise NanoposError(f"max_delay_s must be a positive number of seconds, got {max_delay_s!r}")
    kw.pop("delay_s", None)
    scan_kw = dict(kw)
    if method in ("sk", "best"):
        scan_kw["refine"] = False  # the scan compares SK solutions; the final fit is refined
    scan = frf
    if frf.f_hz.size > scan_points:
        decades = np.log10(frf.f_hz.max() / frf.f_hz.min())
        scan = log_bin(frf, max(int(scan_points / max(decades, 1.0)), 10))
        if scan.f_hz.size < nb + na + 2:
            scan = frf

    def cost(d):
        try:
            return fit_tf(scan, nb, na, method=method, delay_s=float(d), **scan_kw).cost
        except NanoposError:
            return np.inf

    grid = np.linspace(0.0, max_delay_s, int(n_grid))
    costs = [cost(d) for d in grid]
    k = int(np.argmin(costs))
    lo, hi = grid[max(k - 1, 0)], grid[min(k + 1, grid.size - 1)]
    best_d = float(grid[k])
    if hi > lo:
        res = minimize_scalar(cost, bounds=(lo, hi), method="bounded", options={"xatol": 1e-3 * (hi - lo) + 1e-12})
        if res.fun <= costs[k]:
            best_d = float(res.x)
    if method == "sk" and kw.get("refine", True):
        out = fit_sk(frf, nb, na, delay_s=best_d, refine_delay=True, **kw)
        if out.delay_s < 0:  # a negative delay is not physical: keep the scanned one
            out = fit_sk(frf, nb, na, delay_s=best_d, **kw)
    else:
        out = fit_tf(frf, nb, na, method=method, delay_s=best_d, **kw)
    out.info["delay_scan"] = {"delay_s": grid.tolist(), "cost": [float(c) for c in costs],
                              "scan_points": int(scan.f_hz.size)}
    out.info["delay_estimated"] = True
    return out


# --------------------------------------------------------------------------- data-support warnings

#: Median coherence [-] below which a band's data are called noise-dominated.
MIN_COHERENCE = 0.5
#: Median relative error [-] of a band above which the fit is said to miss the data there.
MAX_MEDIAN_REL_ERROR = 0.3
#: Full turns [-] the data phase may turn beyond the fitted model's before it is called unresolved.
MAX_EXTRA_PHASE_TURNS = 1.0
#: Line spacings the half-power bandwidth 2 zeta f of a mode must span for its damping to be resolved.
RESOLUTION_LINES = 2.0


def _band_mask(f_hz: np.ndarray, band: Sequence[float], top: float) -> np.ndarray:
    lo, hi = band
    return (f_hz >= lo) & ((f_hz < hi) | ((hi == top) & (f_hz <= hi)))


def _coherence_warnings(frf: FRF, report: list[dict]) -> list[str]:
    """One line per band of ``report`` whose median coherence is below :data:`MIN_COHERENCE`."""
    if frf.coherence is None or not report:
        return []
    top = max(b["band_hz"][1] for b in report)
    out = []
    for b in report:
        m = _band_mask(frf.f_hz, b["band_hz"], top)
        if np.any(m) and (c := float(np.median(frf.coherence[m]))) < MIN_COHERENCE:
            out.append(f"median coherence {c:.2f} over {b['band_hz'][0]:g}-{b['band_hz'][1]:g} Hz "
                       f"(below {MIN_COHERENCE:g}): the output there is mostly noise; raise the excitation "
                       "in that band (amplitude schedule) or average more periods")
    return out


def _error_warnings(report: list[dict]) -> list[str]:
    """One line per band whose median relative error exceeds :data:`MAX_MEDIAN_REL_ERROR`."""
    return [f"the fit misses the data over {b['band_hz'][0]:g}-{b['band_hz'][1]:g} Hz (median relative "
            f"error {b['median_rel_error']:.3g} > {MAX_MEDIAN_REL_ERROR:g}): the data do not support the "
            "model there (noise) or the orders are too low; do not trust the model in that band"
            for b in report if b["median_rel_error"] > MAX_MEDIAN_REL_ERROR]


def phase_turns(f_hz: np.ndarray, response: np.ndarray) -> float:
    """Span of the unwrapped phase of ``response`` over ``f_hz`` [Hz], in full turns [-].

    Parameters
    ----------
    f_hz : numpy.ndarray
        Frequencies [Hz], ascending.
    response : numpy.ndarray
        Complex response at ``f_hz`` (any unit).

    Returns
    -------
    float
        (max - min) of the unwrapped phase / 2 pi [turns].
    """
    ph = np.unwrap(np.angle(np.asarray(response, dtype=complex)))
    return float(np.ptp(ph) / (2 * np.pi)) if ph.size else 0.0


def _phase_warnings(frf: FRF, fit: FitResult) -> list[str]:
    """A line when the data phase turns more than :data:`MAX_EXTRA_PHASE_TURNS` beyond the model's."""
    n_data = phase_turns(frf.f_hz, frf.response)
    n_fit = phase_turns(frf.f_hz, fit.response(frf.f_hz))
    if n_data - n_fit <= MAX_EXTRA_PHASE_TURNS:
        return []
    end = float(np.degrees(np.unwrap(np.angle(frf.response))[-1]))
    return [f"the data phase turns {n_data:.1f} times ({end:.0f} deg at {frf.f_hz[-1]:g} Hz), the fitted model "
            f"{n_fit:.1f} times: the phase is unresolved (noise or quantisation between adjacent lines, or a delay longer "
            "than the lines resolve); the fitted delay and high-frequency model are not supported by the data"]


def local_line_spacing_hz(f_hz: np.ndarray, f0_hz: float) -> float:
    """Spacing [Hz] of the frequency lines around ``f0_hz`` (the widest gap at or next to it).

    Parameters
    ----------
    f_hz : numpy.ndarray
        Frequency lines [Hz], ascending, at least two.
    f0_hz : float
        Frequency of interest [Hz].

    Returns
    -------
    float
        Line spacing [Hz] at ``f0_hz`` (fs/N for an N-sample period or segment at fs).
    """
    f = np.asarray(f_hz, dtype=float)
    gaps = np.diff(f)
    k = int(np.clip(np.searchsorted(f, f0_hz) - 1, 0, gaps.size - 1))   # the gap holding f0
    return float(np.max(gaps[max(k - 1, 0):k + 2]))


def _resolution_warnings(frf: FRF, fit: FitResult) -> list[str]:
    """A line per fitted pole pair in the data band whose half-power bandwidth 2 zeta f is below
    :data:`RESOLUTION_LINES` line spacings: its damping is not resolved by the data."""
    out = []
    if frf.f_hz.size < 2:
        return out
    for m in modal_table(fit.poles()):
        f0, z = m["f_hz"], m["zeta"]
        if m["kind"] != "complex" or not (0 < z < 1) or not frf.f_hz[0] <= f0 <= frf.f_hz[-1]:
            continue
        df = local_line_spacing_hz(frf.f_hz, f0)
        bw = 2 * z * f0
        if bw < RESOLUTION_LINES * df:
            period = RESOLUTION_LINES / bw
            out.append(f"the mode at {f0:.4g} Hz has a fitted half-power bandwidth 2*zeta*f = {bw:.3g} Hz, "
                       f"below {RESOLUTION_LINES:g} line spacings ({RESOLUTION_LINES:g} x {df:.3g} Hz): its "
                       f"damping (zeta = {z:.3g}) is not resolved; record a period >= "
                       f"{RESOLUTION_LINES:g}/(2*zeta*f) = {period:.3g} s (Welch: segment; line spacing 1/period)")
    return out


def fit_warnings(frf: FRF, fit: FitResult, report: list[dict] | None = None) -> list[str]:
    """Warnings, one line each, where the data do not support the fitted model.

    * low coherence: a band (of ``report``) whose median coherence is below :data:`MIN_COHERENCE`
      (only where the estimate has a coherence);
    * large error: a band whose median relative error exceeds :data:`MAX_MEDIAN_REL_ERROR`;
    * unresolved phase: the unwrapped data phase turns more than :data:`MAX_EXTRA_PHASE_TURNS`
      full turns beyond the fitted model's (noise, or a delay the line spacing does not resolve);
    * unresolved damping: a fitted pole pair in the band whose half-power bandwidth 2 zeta f is
      below :data:`RESOLUTION_LINES` line spacings (local spacing of ``frf``, fs/N for an N-sample
      period); the line names the period 2/(2 zeta f) [s] that resolves it.

    Parameters
    ----------
    frf : FRF
        The measured response the model is judged on (not log-binned).
    fit : FitResult
        The fitted model.
    report : list of dict, optional
        :func:`fit_report` of ``frf`` and ``fit`` (computed if None).

    Returns
    -------
    list of str
        The warnings (empty when the data support the fit).
    """
    report = fit_report(frf, fit) if report is None else report
    return (_coherence_warnings(frf, report) + _error_warnings(report) + _phase_warnings(frf, fit)
            + _resolution_warnings(frf, fit))
