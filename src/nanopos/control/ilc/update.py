"""ILC update laws, vectorised over whole iterations (FFT or scipy filtering, no per-sample loop).

A law maps the recorded history of ILC inputs u_j [m] and errors e_j = y_d - y_j [m]
(lists, oldest first, newest last, at most ``memory`` entries) to the next ILC input::

    u_next = law.update(us, es)

Laws never keep hidden state: everything they need is in the history, so a run can be
resumed from its log (see :mod:`nanopos.control.ilc.runner`).  Arrays are (N,) for one
axis or (N, k) for k axes.

* :class:`ClassicalIlc` – u_{j+1} = Q[u_j + L e_j], Eq. (3.9);
* :class:`ThreeBufferIlc` – u_{j+1} = Q[u_{j-2} + L e_{j-2}], Eq. (3.13), filtering the
  middle of the stacked iterations j-3, j-2, j-1 as Appendix A does;
* :class:`ExcessZeroIlc` – u_{j+1} = Q[u_j + z^-m L(z) e_j(k+m)], Eq. (5.7);
* :class:`AveragingIlc` – the classical law fed with the averages of the last M inputs and
  errors (ILC input averaging, §3.6 / §1.7 item 4);
* :class:`NormOptimalIlc` – lifted norm-optimal ILC with input and rate (iteration-change)
  weights, diagonalised by the FFT for periodic operation; :func:`norm_optimal_matrices`
  gives the dense finite-trial form;
* :class:`PerAxisIlc` and :class:`CrossCoupledIlc` – MIMO: independent per-axis laws and
  cross-coupled ILC on the contour error (§5.5, [142]).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

import numpy as np
import scipy.fft as sfft
import scipy.signal as sps

from nanopos.control.ilc.analysis import response
from nanopos.control.ilc.filters import BOUNDARIES, IlcFilter, shift, unity_q
from nanopos.errors import NanoposError, require


def _finite(a: np.ndarray) -> bool:
    s = a.sum()                       # one pass; only a non-finite sum needs the exact check
    return bool(np.isfinite(s)) or bool(np.all(np.isfinite(a)))


def _check_history(us: Sequence, es: Sequence, need: int = 1) -> tuple[list, list]:
    if len(us) != len(es):
        raise NanoposError(f"history lengths differ: {len(us)} inputs, {len(es)} errors")
    if len(us) < need:
        raise NanoposError(f"the update needs at least {need} recorded iteration(s), got {len(us)}")
    us = [np.asarray(u, dtype=float) for u in us]
    es = [np.asarray(e, dtype=float) for e in es]
    shape = us[-1].shape
    for a in us + es:
        if a.shape != shape:
            raise NanoposError(f"all recorded iterations must have shape {shape}, got {a.shape}")
        if not _finite(a):
            raise NanoposError("recorded iteration contains NaN or infinite samples")
    return us, es


class _FftCache:
    """Cache of filter responses at rfft bins, keyed by the iteration length."""

    def __init__(self):
        self._c: dict[tuple, np.ndarray] = {}

    def get(self, key: tuple, fn) -> np.ndarray:
        if key not in self._c:
            self._c[key] = fn()
        return self._c[key]


@dataclass
class ClassicalIlc:
    """u_{j+1} = Q[u_j + L e_j] (Eq. 3.9).

    ``boundary="periodic"`` (default) applies L and Q as exact circular operators by FFT
    (continuous periodic operation); ``"pad"`` filters a finite trial with scipy padding.

    Parameters
    ----------
    L : IlcFilter
        Learning filter L(z).
    Q : IlcFilter, optional
        Robustness filter Q(z); default Q = 1 (:func:`~nanopos.control.ilc.filters.unity_q`).
    boundary : str, optional
        ``'periodic'`` or ``'pad'``.
    memory : int, optional
        Recorded iterations the law needs (history length passed to :meth:`update`).

    Raises
    ------
    NanoposError
        If ``boundary`` is unknown or L and Q have different sample rates.
    """

    L: IlcFilter
    Q: IlcFilter = field(default_factory=unity_q)
    boundary: str = "periodic"
    memory: int = 1

    def __post_init__(self):
        require(self.boundary in BOUNDARIES, f"boundary must be one of {', '.join(BOUNDARIES)}")
        require(abs(self.L.fs - self.Q.fs) < 1e-9 * self.L.fs, "L and Q must share one sample rate")
        self._cache = _FftCache()

    @property
    def fs(self) -> float:
        """Sample rate [Hz] (that of L)."""
        return self.L.fs

    def _responses(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        return self._cache.get(("ql", n), lambda: (self.Q.rfft_response(n),
                                                    self.Q.rfft_response(n) * self.L.rfft_response(n)))

    def step(self, u: np.ndarray, e: np.ndarray) -> np.ndarray:
        """One update from one iteration's (u, e).

        Parameters
        ----------
        u : numpy.ndarray
            ILC input of the iteration [m], (N,) or (N, k).
        e : numpy.ndarray
            Error of the iteration [m], shape of ``u``.

        Returns
        -------
        numpy.ndarray
            The updated input Q[u + L e], shape of ``u``, in the unit of ``u`` [m].
        """
        if self.boundary == "periodic":
            n = u.shape[0]
            hq, hql = self._responses(n)
            if u.ndim == 2:
                hq, hql = hq[:, None], hql[:, None]
            return sfft.irfft(hq * sfft.rfft(u, axis=0) + hql * sfft.rfft(e, axis=0), n=n, axis=0)
        return self.Q.apply(u + self.L.apply(e, "pad"), "pad")

    def update(self, us: Sequence, es: Sequence) -> np.ndarray:
        """Next input Q[u_j + L e_j] from the newest recorded iteration.

        Parameters
        ----------
        us : sequence of array_like
            Recorded ILC inputs u [m], oldest first, each (N,) or (N, k).
        es : sequence of array_like
            Recorded errors e = y_d - y [m], same length and shapes as ``us``.

        Returns
        -------
        numpy.ndarray
            The next ILC input u_{j+1} [m], shape of the newest record.

        Raises
        ------
        NanoposError
            If the histories differ in length, are empty, differ in shape or hold non-finite
            samples.
        """
        us, es = _check_history(us, es)
        return self.step(us[-1], es[-1])


@dataclass
class ThreeBufferIlc:
    """u_{j+1} = Q[u_{j-2} + L e_{j-2}] (Eq. 3.13) with Appendix A's non-causal filtering.

    The learning signal x_i = u_i + L e_i is formed on the stack of the three buffered
    iterations [j-3, j-2, j-1] (the lead as a circular shift of the stack, as the
    ``circshift`` of Appendix A), the stack is filtered forward-backward by Q and its middle
    third is kept; iterations not yet recorded count as zeros (Appendix A's buffers start
    at zero).  The newest iteration j is not used, which is what leaves a whole iteration
    for the computation.  Read literally, u_{j+1} depends only on iteration j-2: three
    interleaved learning sequences, each converging at the rate of Eq. (3.9).

    Parameters
    ----------
    L : IlcFilter
        Learning filter L(z).
    Q : IlcFilter, optional
        Robustness filter Q(z); default Q = 1 (:func:`~nanopos.control.ilc.filters.unity_q`).
    memory : int, optional
        Recorded iterations the law needs (history length passed to :meth:`update`).
    """

    L: IlcFilter
    Q: IlcFilter = field(default_factory=unity_q)
    memory: int = 4

    @property
    def fs(self) -> float:
        """Sample rate [Hz] (that of L)."""
        return self.L.fs

    def update(self, us: Sequence, es: Sequence) -> np.ndarray:
        """Next input from the middle of the filtered stack [j-3, j-2, j-1].

        Parameters
        ----------
        us : sequence of array_like
            Recorded ILC inputs u [m], oldest first, each (N,) or (N, k).
        es : sequence of array_like
            Recorded errors e = y_d - y [m], same length and shapes as ``us``.

        Returns
        -------
        numpy.ndarray
            The next ILC input u_{j+1} [m], shape of the newest record.

        Raises
        ------
        NanoposError
            If the histories differ in length, are empty, differ in shape or hold non-finite
            samples.
        """
        us, es = _check_history(us, es)
        zero = np.zeros_like(us[-1])
        # index from the newest (j): j-3, j-2, j-1
        def x(back: int) -> np.ndarray:
            if len(us) > back:
                return us[-1 - back], es[-1 - back]
            return zero, zero
        parts = [x(3), x(2), x(1)]
        n = zero.shape[0]
        u_stack = np.concatenate([p[0] for p in parts], axis=0)
        e_stack = np.concatenate([p[1] for p in parts], axis=0)
        # L on the stack: causal part by lfilter, lead by circular shift of the stack
        le = np.roll(self.L._causal(e_stack), -self.L.lead, axis=0)
        v = self.Q._causal(u_stack + le)
        return v[n:2 * n]


@dataclass
class ExcessZeroIlc:
    """u_{j+1} = Q[u_j + z^-m L(z) e_j(k+m)] (Eq. 5.7): causal filtering of the advanced error.

    ``L`` with ``lead`` = m excess zeros; e is advanced by m samples (periodic wrap or
    edge hold) and filtered by the causal z^-m·L.  For periodic iterations the causal
    filter is run over three periods and the last is kept (steady state); the result equals
    :class:`ClassicalIlc` to the decay of L's transient.

    Parameters
    ----------
    L : IlcFilter
        Learning filter L(z).
    Q : IlcFilter, optional
        Robustness filter Q(z); default Q = 1 (:func:`~nanopos.control.ilc.filters.unity_q`).
    boundary : str, optional
        ``'periodic'`` or ``'pad'``.
    memory : int, optional
        Recorded iterations the law needs (history length passed to :meth:`update`).
    """

    L: IlcFilter
    Q: IlcFilter = field(default_factory=unity_q)
    boundary: str = "periodic"
    memory: int = 1

    @property
    def fs(self) -> float:
        """Sample rate [Hz] (that of L)."""
        return self.L.fs

    def update(self, us: Sequence, es: Sequence) -> np.ndarray:
        """Next input Q[u_j + z^-m L e_j(k+m)] from the newest recorded iteration.

        Parameters
        ----------
        us : sequence of array_like
            Recorded ILC inputs u [m], oldest first, each (N,) or (N, k).
        es : sequence of array_like
            Recorded errors e = y_d - y [m], same length and shapes as ``us``.

        Returns
        -------
        numpy.ndarray
            The next ILC input u_{j+1} [m], shape of the newest record.

        Raises
        ------
        NanoposError
            If the histories differ in length, are empty, differ in shape or hold non-finite
            samples.
        """
        us, es = _check_history(us, es)
        u, e = us[-1], es[-1]
        m = self.L.lead
        n = e.shape[0]
        e_adv = shift(e, m, self.boundary)
        if self.boundary == "periodic":
            stack = np.concatenate([e_adv, e_adv, e_adv], axis=0)
            sos = self.L.sos
            le = (self.L.gain * stack if sos is None else sps.sosfilt(sos, stack, axis=0))[2 * n:]
        else:
            causal = IlcFilter(self.L.zeros, self.L.poles, self.L.gain, 0, False, self.L.fs)
            le = causal._causal(e_adv)
        return self.Q.apply(u + le, self.boundary)


@dataclass
class AveragingIlc:
    """ILC input averaging: the base law applied to the means of the last M inputs and errors.

    u_{j+1} = Q[ū_j + L ē_j], ū_j = (1/M)·Σ_{i<M} u_{j-i}, ē_j likewise.  The fixed point is
    that of the base law, the random (non-repeating) part of e enters the update with
    1/sqrt(M) of its RMS, and the iteration dynamics stay stable whenever
    max|Q(1-LT)| < 1 (the characteristic roots of z^M = (a/M)·Σ z^i lie inside |z| < 1).

    Parameters
    ----------
    base : ClassicalIlc
        The law applied to the averages.
    window : int, optional
        Averaging window M [iterations], >= 1.

    Raises
    ------
    NanoposError
        If ``window`` < 1.
    """

    base: ClassicalIlc
    window: int = 4

    def __post_init__(self):
        require(int(self.window) >= 1, f"averaging window must be >= 1 iteration, got {self.window}")

    @property
    def memory(self) -> int:
        """Recorded iterations the law needs: the averaging window."""
        return int(self.window)

    @property
    def fs(self) -> float:
        """Sample rate [Hz] (that of the base law)."""
        return self.base.fs

    def update(self, us: Sequence, es: Sequence) -> np.ndarray:
        """Next input from the means of the last ``window`` inputs and errors.

        Parameters
        ----------
        us : sequence of array_like
            Recorded ILC inputs u [m], oldest first, each (N,) or (N, k).
        es : sequence of array_like
            Recorded errors e = y_d - y [m], same length and shapes as ``us``.

        Returns
        -------
        numpy.ndarray
            The next ILC input u_{j+1} [m], shape of the newest record.

        Raises
        ------
        NanoposError
            If the histories differ in length, are empty, differ in shape or hold non-finite
            samples.
        """
        us, es = _check_history(us, es)
        k = min(len(us), int(self.window))
        return self.base.step(np.mean(us[-k:], axis=0), np.mean(es[-k:], axis=0))


@dataclass
class NormOptimalIlc:
    """Norm-optimal ILC for periodic operation (lifted system diagonalised by the FFT).

    Minimises, each iteration, J = ||e_{j+1}||² + s·||u_{j+1}||² + r·||u_{j+1} - u_j||²
    with e_{j+1} = e_j - G(u_{j+1} - u_j), G the (circulant) lifted closed loop T(z):

        u_{j+1} = (GᵀG + sI + rI)^-1 [(GᵀG + rI) u_j + Gᵀ e_j]

    which is diagonal in the Fourier basis: U⁺ = ((|G|²+r)U + conj(G)E)/(|G|²+s+r).
    ``input_weight`` s [-] trades converged error for input size (s = 0: zero error),
    ``rate_weight`` r [-] slows learning and adds robustness.  Always monotone for exact G.

    Parameters
    ----------
    T : control.LTI or IlcFilter or callable
        Closed loop T(z), anything :func:`~nanopos.control.ilc.analysis.response` evaluates.
    fs : float, optional
        Sample rate [Hz].
    input_weight : float, optional
        Input weight s [-], >= 0.
    rate_weight : float, optional
        Rate weight r [-], >= 0.
    memory : int, optional
        Recorded iterations the law needs.

    Raises
    ------
    NanoposError
        If a weight is negative or both are 0.
    """

    T: object
    fs: float = 10_000.0
    input_weight: float = 0.0
    rate_weight: float = 0.1
    memory: int = 1

    def __post_init__(self):
        require(self.input_weight >= 0 and self.rate_weight >= 0, "norm-optimal weights must be >= 0")
        require(self.input_weight + self.rate_weight > 0, "norm-optimal: input and rate weight cannot both be 0")
        self._cache = _FftCache()

    def _g(self, n: int) -> np.ndarray:
        return self._cache.get(("g", n), lambda: response(self.T, np.fft.rfftfreq(n, 1.0 / self.fs)))

    def update(self, us: Sequence, es: Sequence) -> np.ndarray:
        """Next input ((|G|²+r)U + conj(G)E)/(|G|²+s+r) from the newest recorded iteration.

        Parameters
        ----------
        us : sequence of array_like
            Recorded ILC inputs u [m], oldest first, each (N,) or (N, k).
        es : sequence of array_like
            Recorded errors e = y_d - y [m], same length and shapes as ``us``.

        Returns
        -------
        numpy.ndarray
            The next ILC input u_{j+1} [m], shape of the newest record.

        Raises
        ------
        NanoposError
            If the histories differ in length, are empty, differ in shape or hold non-finite
            samples.
        """
        us, es = _check_history(us, es)
        u, e = us[-1], es[-1]
        n = u.shape[0]
        g = self._g(n)
        g2 = np.abs(g) ** 2
        s, r = self.input_weight, self.rate_weight
        a, b = (g2 + r) / (g2 + s + r), np.conj(g) / (g2 + s + r)
        if u.ndim == 2:
            a, b = a[:, None], b[:, None]
        return np.fft.irfft(a * np.fft.rfft(u, axis=0) + b * np.fft.rfft(e, axis=0), n=n, axis=0)


def lifted_matrix(op, n: int, structure: str = "auto") -> np.ndarray:
    """Dense N×N matrix of a linear operator on iterations.

    ``op``: an :class:`IlcFilter` (periodic application) or a callable x -> y.
    ``structure``: ``"circulant"`` for a shift-invariant periodic operator (built by
    :func:`scipy.linalg.circulant` from its response to a unit impulse at sample 0),
    ``"toeplitz"`` for a causal LTI operator on a trial from rest (lower-triangular
    :func:`scipy.linalg.toeplitz` of the impulse response), ``"general"`` for any linear
    operator (one response per unit vector), ``"auto"``: circulant for an :class:`IlcFilter`,
    general for a callable (nothing is assumed about a callable).

    Parameters
    ----------
    op : IlcFilter or callable
        The operator.
    n : int
        Samples per iteration N, 1 to 4096.
    structure : str, optional
        ``'auto'``, ``'circulant'``, ``'toeplitz'`` or ``'general'``.

    Returns
    -------
    numpy.ndarray
        The (N, N) matrix.

    Raises
    ------
    NanoposError
        If ``n`` is outside 1..4096 or ``structure`` is unknown.
    """
    from scipy.linalg import circulant, toeplitz

    require(1 <= n <= 4096, f"lifted matrices are for small N (<= 4096), got {n}")
    require(structure in ("auto", "circulant", "toeplitz", "general"),
            f"structure must be auto, circulant, toeplitz or general, got '{structure}'")
    f = (lambda x: op.apply(x, "periodic")) if isinstance(op, IlcFilter) else op
    if structure == "auto":
        structure = "circulant" if isinstance(op, IlcFilter) else "general"
    if structure == "general":
        eye = np.eye(n)
        return np.column_stack([f(eye[:, k]) for k in range(n)])
    h = np.asarray(f(np.eye(n)[:, 0]), dtype=float)
    return circulant(h) if structure == "circulant" else toeplitz(h, np.zeros(n))


def norm_optimal_matrices(G: np.ndarray, input_weight: float = 0.0, rate_weight: float = 0.1,
                          error_weight: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Dense lifted norm-optimal gains (Lu, Le) with u_{j+1} = Lu·u_j + Le·e_j for a finite trial.

    ``G``: N×N lifted plant (lower-triangular Toeplitz of T's impulse response for a trial
    that starts at rest, circulant for periodic operation).  Weights as in
    :class:`NormOptimalIlc`, plus ``error_weight`` on ||e||².

    Parameters
    ----------
    G : numpy.ndarray
        Square (N, N) lifted plant.
    input_weight : float, optional
        Input weight s [-].
    rate_weight : float, optional
        Rate weight r [-].
    error_weight : float, optional
        Error weight [-].

    Returns
    -------
    Lu : numpy.ndarray
        (N, N) gain on the input u_j.
    Le : numpy.ndarray
        (N, N) gain on the error e_j.

    Raises
    ------
    NanoposError
        If ``G`` is not a square matrix.
    """
    G = np.asarray(G, dtype=float)
    require(G.ndim == 2 and G.shape[0] == G.shape[1], "G must be a square matrix")
    n = G.shape[0]
    H = error_weight * G.T @ G
    M = H + (input_weight + rate_weight) * np.eye(n)
    Lu = np.linalg.solve(M, H + rate_weight * np.eye(n))
    Le = np.linalg.solve(M, error_weight * G.T)
    return Lu, Le


@dataclass
class PerAxisIlc:
    """Independent SISO laws per axis on (N, k) arrays (§5.3: identical ILCs along X and Y).

    Parameters
    ----------
    laws : sequence
        One update law per axis (column).
    """

    laws: Sequence

    @property
    def memory(self) -> int:
        """Recorded iterations the laws need: the largest ``memory`` of the axis laws."""
        return max(int(getattr(l, "memory", 1)) for l in self.laws)

    @property
    def fs(self) -> float:
        """Sample rate [Hz] (that of the first axis law)."""
        return self.laws[0].fs

    def update(self, us: Sequence, es: Sequence) -> np.ndarray:
        """Next input of each axis from its own law.

        Parameters
        ----------
        us : sequence of array_like
            Recorded ILC inputs u [m], oldest first, each (N,) or (N, k).
        es : sequence of array_like
            Recorded errors e = y_d - y [m], same length and shapes as ``us``.

        Returns
        -------
        numpy.ndarray
            The next ILC input u_{j+1} [m], shape of the newest record.

        Raises
        ------
        NanoposError
            If the histories differ in length, are empty, differ in shape or hold non-finite
            samples, or the records are not (N, k) with k the number of laws.
        """
        us, es = _check_history(us, es)
        require(us[-1].ndim == 2 and us[-1].shape[1] == len(self.laws),
                f"per-axis ILC expects (N, {len(self.laws)}) arrays, got {us[-1].shape}")
        cols = []
        for k, law in enumerate(self.laws):
            m = int(getattr(law, "memory", 1))
            cols.append(law.update([u[:, k] for u in us[-m:]], [e[:, k] for e in es[-m:]]))
        return np.column_stack(cols)


def path_normals(reference: np.ndarray) -> np.ndarray:
    """Unit normals (N, 2) of a closed planar reference path (N, 2) [m], by periodic differences.

    The normal is the tangent rotated by -90°, i.e. it points outward for a
    counter-clockwise circle, so n·e is the radial (contour) error.

    Parameters
    ----------
    reference : numpy.ndarray
        Closed reference path (N, 2) [m], N >= 3.

    Returns
    -------
    numpy.ndarray
        Unit normals (N, 2) [-].

    Raises
    ------
    NanoposError
        If ``reference`` is not (N, 2) with N >= 3 or has stationary points.
    """
    r = np.asarray(reference, dtype=float)
    require(r.ndim == 2 and r.shape[1] == 2 and r.shape[0] >= 3, "reference must be an (N, 2) array, N >= 3")
    t = (np.roll(r, -1, axis=0) - np.roll(r, 1, axis=0))
    norm = np.linalg.norm(t, axis=1, keepdims=True)
    require(bool(np.all(norm > 0)), "reference path has stationary points; contour normals are undefined")
    t = t / norm
    return np.column_stack([t[:, 1], -t[:, 0]])


def contour_error(reference: np.ndarray, error: np.ndarray) -> np.ndarray:
    """Contour error ε = n·e [m] (component of the tracking error normal to the path).

    Parameters
    ----------
    reference : numpy.ndarray
        Closed reference path (N, 2) [m].
    error : numpy.ndarray
        Tracking error (N, 2) [m].

    Returns
    -------
    numpy.ndarray
        Contour error (N,) [m].

    Raises
    ------
    NanoposError
        If the shapes differ or the path is invalid (see :func:`path_normals`).
    """
    n = path_normals(reference)
    e = np.asarray(error, float)
    require(e.shape == n.shape, f"error must have the reference's shape {n.shape}, got {e.shape}")
    return np.sum(n * e, axis=1)


def radial_error(reference_center, measured: np.ndarray, radius: float) -> np.ndarray:
    """Radial deviation |p - c| - R [m] of measured points (N, 2) from a circle (centre, radius).

    Parameters
    ----------
    reference_center : array_like
        Circle centre (2,) [m].
    measured : numpy.ndarray
        Measured points (N, 2) [m].
    radius : float
        Circle radius R [m].

    Returns
    -------
    numpy.ndarray
        Radial deviation (N,) [m].
    """
    p = np.asarray(measured, float) - np.asarray(reference_center, float)[None, :]
    return np.linalg.norm(p, axis=1) - float(radius)


@dataclass
class CrossCoupledIlc:
    """Cross-coupled ILC (CCILC): per-axis learning plus learning on the contour error.

    u_{j+1,a} = Q_a[u_{j,a} + L_a e_{j,a} + λ_c·L_a(n_a ε_j)],   ε_j = n·e_j,

    with n the unit normal of the reference path (so the contour error is fed back along
    the normal, as in Barton & Alleyne's CCILC [142]).  ``contour_gain`` λ_c = 0 reduces
    to independent per-axis ILC.

    Parameters
    ----------
    laws : sequence of ClassicalIlc
        The X and Y laws (exactly two).
    reference : numpy.ndarray
        Closed reference path (N, 2) [m].
    contour_gain : float, optional
        Contour gain λ_c [-], >= 0.
    memory : int, optional
        Recorded iterations the law needs.

    Raises
    ------
    NanoposError
        If there are not two laws, ``contour_gain`` < 0, or the path is invalid (see
        :func:`path_normals`).
    """

    laws: Sequence[ClassicalIlc]
    reference: np.ndarray
    contour_gain: float = 0.5
    memory: int = 1

    def __post_init__(self):
        require(len(self.laws) == 2, "CCILC needs exactly two axis laws (X, Y)")
        require(self.contour_gain >= 0, "contour gain must be >= 0")
        self._n = path_normals(self.reference)

    @property
    def fs(self) -> float:
        """Sample rate [Hz] (that of the first axis law)."""
        return self.laws[0].fs

    def update(self, us: Sequence, es: Sequence) -> np.ndarray:
        """Next (N, 2) input from the newest iteration with the contour error fed back.

        Parameters
        ----------
        us : sequence of array_like
            Recorded ILC inputs u [m], oldest first, each (N,) or (N, k).
        es : sequence of array_like
            Recorded errors e = y_d - y [m], same length and shapes as ``us``.

        Returns
        -------
        numpy.ndarray
            The next ILC input u_{j+1} [m], shape of the newest record.

        Raises
        ------
        NanoposError
            If the histories differ in length, are empty, differ in shape or hold non-finite
            samples, or the records are not shaped like the reference.
        """
        us, es = _check_history(us, es)
        u, e = us[-1], es[-1]
        require(u.shape == self._n.shape, f"CCILC expects arrays shaped like the reference {self._n.shape}")
        eps = np.sum(self._n * e, axis=1)
        e_eff = e + self.contour_gain * self._n * eps[:, None]
        return np.column_stack([law.step(u[:, k], e_eff[:, k]) for k, law in enumerate(self.laws)])


def _stream_filters(law):
    """(L, Q) of a law whose update is Q[u + L e] (classical or excess-zero), else None."""
    L, Q = getattr(law, "L", None), getattr(law, "Q", None)
    return (L, Q) if isinstance(L, IlcFilter) and isinstance(Q, IlcFilter) else None


@dataclass
class PeriodicStreamIlc:
    """Classical ILC for continuous periodic operation (``trial_mode="periodic"``).

    One period runs after another and the input changes at every period boundary, so a
    recorded period is not in periodic steady state: it holds the transients of the earlier
    input changes.  This law treats the records as one continuous stream and applies the
    learning law as the repetitive-control operator of the stream,

        u(t) = Q[u + L e](t - 2N)      (N samples per period),

    i.e. u_{j+1} is Q[u + L e] evaluated over period j - 1, with the ``past_periods``
    periods before it as the filters' past and period j as their (non-causal) future, all
    filtered circularly by FFT on the stacked periods.  No sample needs data that has not
    been recorded yet, so on the stream the error obeys exactly (to the filters' memory
    beyond ``past_periods`` periods) e(t) = Q(1 - LT)e(t - 2N) + (1 - Q)r: each period's
    error is max|Q(1 - LT)| (Eq. 3.10) times, at most, the error two periods earlier,
    transients included.  With a single recorded period (the first update, made from the
    steady state the warm-up reached) the base law's circular step is used.

    ``base``: a :class:`ClassicalIlc` or :class:`ExcessZeroIlc` (its L and Q are used), or
    a :class:`PerAxisIlc` of them; ``past_periods``: periods of past context [-].

    Parameters
    ----------
    base : ClassicalIlc or ExcessZeroIlc or PerAxisIlc
        Law of the form Q[u + L e] (or per-axis laws of that form).
    past_periods : int, optional
        Periods of past context [-], >= 1.

    Raises
    ------
    NanoposError
        If ``past_periods`` < 1 or a law is not of the form Q[u + L e].
    """

    base: object
    past_periods: int = 3

    def __post_init__(self):
        require(int(self.past_periods) >= 1, f"past_periods must be >= 1, got {self.past_periods}")
        laws = self.base.laws if isinstance(self.base, PerAxisIlc) else [self.base]
        filters = [_stream_filters(law) for law in laws]
        require(all(f is not None for f in filters),
                f"the periodic trial mode needs a law of the form Q[u + L e] (ClassicalIlc, ExcessZeroIlc or "
                f"PerAxisIlc of them), got {type(self.base).__name__}; use the settle or reset trial mode")
        self._filters = filters
        self._cache = _FftCache()

    @property
    def memory(self) -> int:
        """Recorded periods the law needs: ``past_periods`` + 2."""
        return int(self.past_periods) + 2

    @property
    def fs(self) -> float:
        """Sample rate [Hz] (that of the base law)."""
        return self.base.fs

    def _operators(self, m: int, k: int) -> tuple[np.ndarray, np.ndarray]:
        L, Q = self._filters[k]
        return self._cache.get((m, k), lambda: (Q.rfft_response(m), Q.rfft_response(m) * L.rfft_response(m)))

    def update(self, us: Sequence, es: Sequence) -> np.ndarray:
        """Next input: Q[u + L e] over period j - 1 of the stacked stream.

        Parameters
        ----------
        us : sequence of array_like
            Recorded ILC inputs u [m], oldest first, each (N,) or (N, k).
        es : sequence of array_like
            Recorded errors e = y_d - y [m], same length and shapes as ``us``.

        Returns
        -------
        numpy.ndarray
            The next ILC input u_{j+1} [m], shape of the newest record.

        Raises
        ------
        NanoposError
            If the histories differ in length, are empty, differ in shape or hold non-finite
            samples.
        """
        us, es = _check_history(us, es)
        if len(us) < 2:
            return self.base.update(us[-1:], es[-1:])
        p = int(self.past_periods)
        us, es = us[-(p + 2):], es[-(p + 2):]
        pad = p + 2 - len(us)            # not enough history yet: the oldest period stands for the earlier ones
        us, es = [us[0]] * pad + us, [es[0]] * pad + es
        n = us[-1].shape[0]
        u_stack, e_stack = np.concatenate(us, axis=0), np.concatenate(es, axis=0)
        m = u_stack.shape[0]
        U_, E_ = sfft.rfft(u_stack, axis=0), sfft.rfft(e_stack, axis=0)
        if u_stack.ndim == 1:
            hq, hql = self._operators(m, 0)
            x = sfft.irfft(hq * U_ + hql * E_, n=m, axis=0)
        else:
            cols = [self._operators(m, k if len(self._filters) > 1 else 0) for k in range(u_stack.shape[1])]
            hq = np.column_stack([c[0] for c in cols])
            hql = np.column_stack([c[1] for c in cols])
            x = sfft.irfft(hq * U_ + hql * E_, n=m, axis=0)
        return x[p * n:(p + 1) * n]
