"""Gradient (adjoint) ILC and model-free ILC, SISO and MIMO, on whole trials without dense matrices.

Both laws take a steepest-descent step on J(u) = ½||e||² for the lifted trial map
e = y_d - G u (G: the closed loop T from the ILC input to the output, one trial)::

    u_{k+1} = Q[u_k + γ Gᵀ e_k]                                             (gradient ILC)

* :class:`GradientIlc` forms Gᵀ e from a model of the loop.  For a trial that starts at
  rest, G is the lower-triangular Toeplitz matrix of T's impulse response and its transpose
  is the same filter run backwards in time: ``Gᵀ e = J G J e`` with J the time reversal, i.e.
  filter the time-reversed error with the model and reverse the result
  (:meth:`LiftedModel.adjoint`, ``boundary="pad"``).  For periodic operation G is circulant
  and Gᵀ is the conjugate response applied by FFT (``boundary="periodic"``).  For a k×k
  loop (columns X, Y, ...), (Gᵀe)_b = Σ_a G_abᵀ e_a: the adjoint is the *transposed*
  transfer matrix run backwards, so the cross terms swap.
* :class:`ModelFreeIlc` measures Gᵀ e on the rig itself: the time-reversed error is played
  as an extra (unrecorded) trial from rest with zero reference, the measured response is
  time-reversed (Gᵀ e = J·(G·(J e))).  This holds for a **linear time-invariant rig started
  from zero state in every trial** (``trial_mode="reset"`` of :class:`~nanopos.control.ilc.runner.IlcRun`,
  which rests the rig, ``rig.rest()`` or ``rig.reset()``, before each trial); nonlinearity
  and noise on the rig enter the estimate.  A coupled k×k rig needs k² single-channel
  trials for the exact (swapped) adjoint; ``coupled=False`` uses one trial on all channels,
  which gives J G_ab J at (a, b) - exact when the rig is decoupled or reciprocal (G_ab = G_ba).
  With ``step=None`` the step is the exact line search γ = <e, w>/<w, w>, w = G Gᵀe, at
  the cost of one more trial (monotone for an LTI rig without noise).

Monotonic convergence (Q = I): e_{k+1} = (I - γ G Gᵀ) e_k, whose eigenvalues 1 - γσ_i²
(σ_i the singular values of G, all ≤ ||T||_∞) lie in (-1, 1] iff 0 < γ||G||² < 2.  With the
step from the model's norm, γ = β/||T||²_∞, the condition is **0 < β < 2** (and
||G||₂ ≤ ||T||_∞ for a trial from rest, equality for periodic trials); a model error changes
it to max_ω ||Q(I - γ G(ω) G_m(ω)ᴴ)|| < 1 (:meth:`GradientIlc.criterion`, exact for
periodic trials and a frequency-domain estimate for finite ones).

A law that needs the rig says so with ``needs_trial = True``; :class:`IlcRun` then calls
``law.update(us, es, trial=...)`` with ``trial(v)`` running one extra trial from rest with
zero reference and ILC input v [m] and returning the measured output [m].
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, ClassVar, Sequence

import control
import numpy as np
import scipy.fft as sfft
import scipy.signal as sps

from nanopos.control.ilc.analysis import frequency_grid, zpk_response
from nanopos.control.ilc.filters import BOUNDARIES, IlcFilter
from nanopos.errors import NanoposError, require

__all__ = ["LiftedModel", "GradientIlc", "ModelFreeIlc", "step_size", "time_reversed_adjoint"]


def _channels(model) -> list[list]:
    """k×k nested list of discrete SISO systems (None: no path) from an LTI or a nested list."""
    if isinstance(model, control.LTI):
        require(control.isdtime(model, strict=True), "the ILC model must be discrete-time (control.sample_system)")
        k = model.ninputs
        require(model.noutputs == k, f"the ILC model must be square, got {model.noutputs}x{k}")
        if k == 1:
            return [[model]]
        s = control.ss(model)
        return [[control.minreal(s[a, b], verbose=False) for b in range(k)] for a in range(k)]
    rows = list(model)
    k = len(rows)
    require(k >= 1 and all(len(r) == k for r in rows), "a MIMO ILC model is a square k x k nested list of systems")
    for r in rows:
        for g in r:
            require(g is None or (isinstance(g, control.LTI) and control.isdtime(g, strict=True)
                                  and g.ninputs == g.noutputs == 1),
                    "each channel of a MIMO ILC model must be a discrete SISO system or None")
    return [list(r) for r in rows]


def _sos(g) -> np.ndarray | None:
    from nanopos.control.ilc.rig import to_sos

    return None if g is None else to_sos(g)


class LiftedModel:
    """A discrete k×k LTI model as an operator on trials (arrays (N,) or (N, k) [m]).

    ``model``: a discrete python-control system (SISO or square MIMO) or a k×k nested list
    of discrete SISO systems (None for a zero channel); ``fs`` [Hz].

    Parameters
    ----------
    model : control.LTI or sequence of sequence
        Discrete python-control system (SISO or square MIMO) or a k×k nested list of discrete
        SISO systems (None: no path).
    fs : float, optional
        Sample rate [Hz]; must equal 1/dt of every channel.

    Raises
    ------
    NanoposError
        If the model is not discrete-time, not square, a channel is not a discrete SISO
        system, or a sample time differs from 1/fs.
    """

    def __init__(self, model, fs: float = 10_000.0):
        self.channels = _channels(model)
        self.k = len(self.channels)
        self.fs = float(fs)
        for row in self.channels:
            for g in row:
                require(g is None or abs(g.dt * self.fs - 1.0) < 1e-9,
                        f"the ILC model's sample time differs from 1/fs = {1 / self.fs:g} s")
        self.sos = [[_sos(g) for g in row] for row in self.channels]
        self._bins: dict[int, np.ndarray] = {}

    def response(self, f_hz) -> np.ndarray:
        """Frequency response (F, k, k) at ``f_hz`` [Hz].

        Parameters
        ----------
        f_hz : array_like
            F frequencies [Hz].

        Returns
        -------
        numpy.ndarray
            Complex response (F, k, k) [-] (zero for channels without a path).
        """
        f = np.asarray(f_hz, float)
        out = np.zeros((f.size, self.k, self.k), complex)
        for a, row in enumerate(self.channels):
            for b, g in enumerate(row):
                if g is not None:
                    out[:, a, b] = zpk_response(g, f.ravel())
        return out

    def _rfft_response(self, n: int) -> np.ndarray:
        if n not in self._bins:
            self._bins[n] = self.response(np.fft.rfftfreq(n, 1.0 / self.fs))
        return self._bins[n]

    def hinf_norm(self, n: int | None = None, grid: int = 20000) -> float:
        """||T||_∞: the largest singular value of T(e^{jω}) on a dense grid (+ the rfft bins of ``n``).

        Parameters
        ----------
        n : int, optional
            Trial length [samples] whose rfft bins are added to the grid.
        grid : int, optional
            Points of the linear frequency grid up to Nyquist.

        Returns
        -------
        float
            ||T||_∞ [-].
        """
        f = frequency_grid(self.fs, grid)
        if n is not None:
            f = np.concatenate([f, np.fft.rfftfreq(int(n), 1.0 / self.fs)])
        h = self.response(f)
        sv = np.abs(h[:, 0, 0]) if self.k == 1 else np.linalg.svd(h, compute_uv=False)[:, 0]
        return float(np.max(sv))

    def _cols(self, x) -> np.ndarray:
        x = np.asarray(x, float)
        if self.k == 1 and x.ndim == 1:
            return x[:, None]
        require(x.ndim == 2 and x.shape[1] == self.k, f"expected (N, {self.k}) arrays, got {x.shape}")
        return x

    def _out(self, y: np.ndarray, like: np.ndarray) -> np.ndarray:
        return y[:, 0] if np.ndim(like) == 1 else y

    def apply(self, x, boundary: str = "pad") -> np.ndarray:
        """G x: the trial response [m] to ILC input ``x`` [m] from rest (``"pad"``) or periodic.

        Parameters
        ----------
        x : array_like
            ILC input [m], (N,) (SISO) or (N, k).
        boundary : str, optional
            ``'pad'`` (trial from rest) or ``'periodic'``.

        Returns
        -------
        numpy.ndarray
            Output [m], shape of ``x``.

        Raises
        ------
        NanoposError
            If ``boundary`` is unknown or ``x`` is not (N, k).
        """
        return self._map(x, boundary, adjoint=False)

    def adjoint(self, e, boundary: str = "pad") -> np.ndarray:
        """Gᵀ e [m]: by time-reversed filtering (``"pad"``) or the conjugate response by FFT (periodic).

        Parameters
        ----------
        e : array_like
            Error [m], (N,) (SISO) or (N, k).
        boundary : str, optional
            ``'pad'`` (trial from rest) or ``'periodic'``.

        Returns
        -------
        numpy.ndarray
            Gᵀ e [m], shape of ``e``.

        Raises
        ------
        NanoposError
            If ``boundary`` is unknown or ``e`` is not (N, k).
        """
        return self._map(e, boundary, adjoint=True)

    def _map(self, x, boundary: str, adjoint: bool) -> np.ndarray:
        require(boundary in BOUNDARIES, f"boundary must be one of {', '.join(BOUNDARIES)}")
        X = self._cols(x)
        n = X.shape[0]
        if boundary == "periodic":
            G = self._rfft_response(n)
            F = sfft.rfft(X, axis=0)
            Y = np.einsum("fab,fa->fb", np.conj(G), F) if adjoint else np.einsum("fab,fb->fa", G, F)
            return self._out(sfft.irfft(Y, n=n, axis=0), x)
        out = np.zeros_like(X)
        src = X[::-1] if adjoint else X
        for a in range(self.k):
            for b in range(self.k):
                sos = self.sos[a][b]
                if sos is None:
                    continue
                if adjoint:        # (Gᵀe)_b += J G_ab J e_a: the cross terms swap
                    out[:, b] += sps.sosfilt(sos, src[:, a])[::-1]
                else:
                    out[:, a] += sps.sosfilt(sos, src[:, b])
        return self._out(out, x)


def time_reversed_adjoint(model, e, boundary: str = "pad", fs: float = 10_000.0) -> np.ndarray:
    """Gᵀ e [m] of a discrete model (SISO, MIMO or k×k nested list) for error ``e`` [m]; see :class:`LiftedModel`.

    Parameters
    ----------
    model : control.LTI or sequence of sequence
        Discrete python-control system (SISO or square MIMO) or a k×k nested list of discrete
        SISO systems (None: no path).
    e : array_like
        Error [m], (N,) or (N, k).
    boundary : str, optional
        ``'pad'`` (trial from rest) or ``'periodic'``.
    fs : float, optional
        Sample rate [Hz].

    Returns
    -------
    numpy.ndarray
        Gᵀ e [m], shape of ``e``.

    Raises
    ------
    NanoposError
        If the model or ``e`` is invalid (see :class:`LiftedModel`).
    """
    return LiftedModel(model, fs).adjoint(e, boundary)


def step_size(norm: float, beta: float = 1.0) -> float:
    """γ = β/||T||²_∞ [-]: monotonic convergence of gradient ILC for 0 < β < 2 (module docstring).

    Parameters
    ----------
    norm : float
        ||T||_∞ of the model [-], positive.
    beta : float, optional
        Relative step β [-].

    Returns
    -------
    float
        Step γ [-].

    Raises
    ------
    NanoposError
        If ``norm`` is not positive and finite.
    """
    require(np.isfinite(norm) and norm > 0, f"the model norm must be positive, got {norm}")
    return float(beta) / float(norm) ** 2


def _q_apply(Q: IlcFilter | None, x: np.ndarray, boundary: str) -> np.ndarray:
    return x if Q is None else Q.apply(x, boundary)


def _history(us: Sequence, es: Sequence) -> tuple[np.ndarray, np.ndarray]:
    from nanopos.control.ilc.update import _check_history

    us, es = _check_history(us, es)
    return us[-1], es[-1]


@dataclass
class GradientIlc:
    """Gradient (adjoint) ILC u_{k+1} = Q[u_k + γ Gᵀ e_k] with Gᵀ from a model (module docstring).

    ``T``: the learning model (discrete closed loop, SISO, square MIMO or k×k nested list);
    ``fs`` [Hz]; ``beta``: step relative to the model's norm, γ = β/||T||²_∞, 0 < β < 2 for
    monotonic convergence; ``step``: an explicit γ [-] instead (checked against the same
    condition); ``Q``: optional robustness filter; ``boundary``: "periodic" (circular
    adjoint) or "pad" (trial from rest, time-reversed filtering; set by the reset trial
    mode); ``check``: refuse a step outside the condition (False only to study divergence).

    Parameters
    ----------
    T : control.LTI or sequence of sequence
        Learning model (see :class:`LiftedModel`).
    fs : float, optional
        Sample rate [Hz].
    beta : float, optional
        Relative step β [-].
    Q : IlcFilter or None, optional
        Robustness filter (same ``fs``).
    boundary : str, optional
        ``'periodic'`` or ``'pad'``.
    step : float or None, optional
        Explicit step γ [-]; None: from ``beta``.
    check : bool, optional
        Refuse a step with γ||T||²_∞ outside (0, 2).
    memory : int, optional
        Recorded iterations the law needs.

    Raises
    ------
    NanoposError
        If ``boundary`` is unknown, Q's sample rate differs, the model is invalid, or (with
        ``check``) γ||T||²_∞ is outside (0, 2).
    """

    T: object
    fs: float = 10_000.0
    beta: float = 1.0
    Q: IlcFilter | None = None
    boundary: str = "periodic"
    step: float | None = None
    check: bool = True
    memory: int = 1

    def __post_init__(self):
        require(self.boundary in BOUNDARIES, f"boundary must be one of {', '.join(BOUNDARIES)}")
        require(self.Q is None or abs(self.Q.fs - self.fs) < 1e-9 * self.fs, "Q and the model must share fs")
        self._model = LiftedModel(self.T, self.fs)
        self.norm = self._model.hinf_norm()
        self.gamma = step_size(self.norm, self.beta) if self.step is None else float(self.step)
        b = self.gamma * self.norm ** 2
        if self.check and not 0 < b < 2:
            raise NanoposError(f"gradient ILC step γ = {self.gamma:.4g} gives γ||T||²∞ = {b:.4g}: monotonic "
                               "convergence needs 0 < γ||T||²∞ < 2 (choose 0 < beta < 2)")

    @property
    def effective_beta(self) -> float:
        """γ||T_model||²_∞ [-] (convergence for values in (0, 2))."""
        return self.gamma * self.norm ** 2

    def criterion(self, true_model=None, n: int = 20000) -> float:
        """max_ω ||Q(ω)(I - γ G(ω) G_m(ω)ᴴ)||₂: < 1 for monotonic convergence on ``true_model`` (default: the model).

        Parameters
        ----------
        true_model : control.LTI or sequence of sequence, optional
            The loop the law runs on (same form as ``T``); None: the learning model.
        n : int, optional
            Points of the frequency grid up to Nyquist.

        Returns
        -------
        float
            The criterion [-].
        """
        f = frequency_grid(self.fs, n)
        gm = self._model.response(f)
        g = gm if true_model is None else LiftedModel(true_model, self.fs).response(f)
        m = np.eye(self._model.k)[None] - self.gamma * g @ np.conj(np.transpose(gm, (0, 2, 1)))
        q = 1.0 if self.Q is None else np.abs(self.Q.frequency_response(f))
        return float(np.max(q * np.linalg.svd(m, compute_uv=False)[:, 0]))

    def update(self, us: Sequence, es: Sequence) -> np.ndarray:
        """Next input Q[u_k + γ Gᵀ e_k] from the newest recorded iteration.

        Parameters
        ----------
        us : sequence of array_like
            Recorded ILC inputs u [m], oldest first, each (N,) or (N, k).
        es : sequence of array_like
            Recorded errors e = y_d - y [m], same length and shapes as ``us``.

        Returns
        -------
        numpy.ndarray
            The next ILC input [m], shape of the newest record.

        Raises
        ------
        NanoposError
            If the histories differ in length, are empty, differ in shape or hold non-finite
            samples.
        """
        u, e = _history(us, es)
        return _q_apply(self.Q, u + self.gamma * self._model.adjoint(e, self.boundary), self.boundary)


def _measured_adjoint(e: np.ndarray, trial: Callable, coupled: bool) -> tuple[np.ndarray, int]:
    """(Gᵀe estimated on the rig, trials used): J·G·J e per channel pair (coupled) or at once."""
    if e.ndim == 1 or not coupled:
        return np.asarray(trial(e[::-1].copy()), float)[::-1].copy(), 1
    n, k = e.shape
    g = np.zeros_like(e)
    for a in range(k):
        for b in range(k):
            v = np.zeros_like(e)
            v[:, b] = e[::-1, a]
            g[:, b] += np.asarray(trial(v), float)[::-1, a]      # J G_ab J e_a adds to channel b
    return g, k * k


@dataclass
class ModelFreeIlc:
    """Model-free (adjoint-trial) ILC: u_{k+1} = Q[u_k + γ·J·G(J e_k)], G measured on the rig.

    ``step``: γ [-] (e.g. :func:`step_size` of an estimate of the rig's norm); None: the exact
    line search γ = <e, w>/<w, w> with w = G g measured by one more trial.  ``coupled`` (MIMO):
    k² single-channel adjoint trials (exact for a coupled rig) or one trial (decoupled or
    reciprocal rig).  ``Q``, ``boundary`` as in :class:`GradientIlc`.  Assumes an LTI rig
    started at rest in every trial: run with ``IlcRun(..., trial_mode="reset")``.

    Parameters
    ----------
    fs : float, optional
        Sample rate [Hz].
    step : float or None, optional
        Step γ [-], > 0; None: exact line search.
    Q : IlcFilter or None, optional
        Robustness filter.
    coupled : bool, optional
        k² single-channel adjoint trials (True) or one trial (False).
    boundary : str, optional
        ``'periodic'`` or ``'pad'`` (for Q).
    memory : int, optional
        Recorded iterations the law needs.

    Raises
    ------
    NanoposError
        If ``boundary`` is unknown or ``step`` is not positive and finite.
    """

    fs: float = 10_000.0
    step: float | None = None
    Q: IlcFilter | None = None
    coupled: bool = True
    boundary: str = "periodic"
    memory: int = 1
    needs_trial: ClassVar[bool] = True

    def __post_init__(self):
        require(self.boundary in BOUNDARIES, f"boundary must be one of {', '.join(BOUNDARIES)}")
        require(self.step is None or (np.isfinite(self.step) and self.step > 0), "model-free step must be > 0")

    def trials_per_update(self, k: int = 1) -> int:
        """Extra (unrecorded) trials one update runs on a k-channel rig.

        Parameters
        ----------
        k : int, optional
            Number of channels.

        Returns
        -------
        int
            k² (coupled MIMO) or 1, plus 1 for the line search when ``step`` is None.
        """
        return (k * k if (k > 1 and self.coupled) else 1) + (1 if self.step is None else 0)

    def update(self, us: Sequence, es: Sequence, trial: Callable | None = None) -> np.ndarray:
        """Next input Q[u_k + γ Gᵀ e_k] with Gᵀ e_k measured by extra trials on the rig.

        Parameters
        ----------
        us : sequence of array_like
            Recorded ILC inputs u [m], oldest first, each (N,) or (N, k).
        es : sequence of array_like
            Recorded errors e = y_d - y [m], same length and shapes as ``us``.
        trial : callable, optional
            ``trial(v)`` runs one extra trial from rest with zero reference and ILC input v [m]
            and returns the measured output [m]; required.

        Returns
        -------
        numpy.ndarray
            The next ILC input [m], shape of the newest record.

        Raises
        ------
        NanoposError
            If ``trial`` is None, or the histories differ in length, are empty, differ in shape
            or hold non-finite samples.
        """
        if trial is None:
            raise NanoposError("model-free ILC measures the adjoint with an extra trial on the rig: it runs inside "
                               "IlcRun (trial_mode='reset'), not from a recorded log alone")
        u, e = _history(us, es)
        g, _ = _measured_adjoint(e, trial, self.coupled)
        if self.step is None:
            w = np.asarray(trial(g), float)
            ww = float(np.sum(w * w))
            gamma = float(np.sum(e * w)) / ww if ww > 0 else 0.0
        else:
            gamma = float(self.step)
        return _q_apply(self.Q, u + gamma * g, self.boundary)
