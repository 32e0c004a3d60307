"""Convergence analysis of ILC loops (§3.4.1-3.4.2, §5.3).

For the serial architecture of Fig. 3.10 with a stable LTI closed loop T(z), the
iteration-to-iteration error dynamics are Eq. (3.11)::

    e∞ - e_{j+1} = Q(z)·(1 - L(z)·T(z))·(e∞ - e_j)

so |Q(1 - LT)| < 1 on the unit circle (Eq. 3.10) is sufficient for monotonic convergence
(in the 2-norm of periodic signals, and for long trials), and the error converges to
Eq. (3.12)  e∞ = (1 - Q) / (1 - Q(1 - LT)) · e0.

Which way of running trials this covers is said by :func:`trial_coupling`: trials reset to
rest, trials recorded after the loop settled (``settle``), and continuous operation with the
stream update (``periodic``); trials run back to back on a loop that settles slower than
:data:`SLOW_SETTLING_FRACTION` of a trial are not covered.

``T`` may be a discrete python-control system (``dt`` = 1/fs), or any callable returning
the complex response at an array of frequencies in hertz.  L and Q are
:class:`~nanopos.control.ilc.filters.IlcFilter` objects.
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np

from nanopos.control.ilc.filters import IlcFilter, discrete_zpk
from nanopos.errors import NanoposError, require


def response(sys, f_hz) -> np.ndarray:
    """Complex response of ``sys`` at ``f_hz`` [Hz] (discrete LTI at z = e^{jωdt}, IlcFilter, or callable).

    Parameters
    ----------
    sys : control.LTI or IlcFilter or callable
        A discrete-time python-control system, an
        :class:`~nanopos.control.ilc.filters.IlcFilter`, or a callable taking an array of
        frequencies [Hz] and returning the complex response.
    f_hz : array_like
        Frequencies [Hz].

    Returns
    -------
    numpy.ndarray
        Complex response [-], same shape as ``f_hz``.

    Raises
    ------
    NanoposError
        If ``sys`` is a continuous-time LTI system or cannot be evaluated.
    """
    f = np.asarray(f_hz, dtype=float)
    if isinstance(sys, IlcFilter):
        return sys.frequency_response(f)
    if isinstance(sys, control.LTI):
        require(control.isdtime(sys, strict=True), "T must be discrete-time (use control.sample_system or sampled_loop)")
        return zpk_response(sys, f)
    if callable(sys):
        return np.asarray(sys(f), dtype=complex).reshape(f.shape)
    raise NanoposError(f"cannot evaluate a frequency response of {type(sys).__name__}")


def zpk_response(sys, f_hz) -> np.ndarray:
    """Response of a discrete SISO LTI system at ``f_hz`` [Hz] in product (zero-pole-gain) form.

    Much faster than state-space evaluation on dense grids and accurate for clustered
    poles; the zeros/poles are computed from the state-space form once per system.

    Parameters
    ----------
    sys : control.LTI
        Discrete-time SISO system.
    f_hz : array_like
        Frequencies [Hz].

    Returns
    -------
    numpy.ndarray
        Complex response [-] at z = e^{j2πf·dt}, same shape as ``f_hz``.

    Raises
    ------
    NanoposError
        If ``sys`` is not a discrete-time LTI system (see
        :func:`~nanopos.control.ilc.filters.discrete_zpk`).
    """
    f = np.asarray(f_hz, dtype=float)
    zpk = getattr(sys, "_nanopos_zpk", None)
    if zpk is None:
        zpk = discrete_zpk(sys)
        try:
            sys._nanopos_zpk = zpk     # memo on the object itself (no module-level state)
        except AttributeError:  # pragma: no cover
            pass
    z, p, k, dt = zpk
    x = np.exp(2j * np.pi * f * dt)
    h = np.full(f.shape, k, dtype=complex)
    for zi in z:
        h = h * (x - zi)
    for pi in p:
        h = h / (x - pi)
    return h


def frequency_grid(fs: float, n: int = 20000, f_min_hz: float = 0.1) -> np.ndarray:
    """Linear grid from ``f_min_hz`` to just below Nyquist [Hz] (dense enough for lightly damped modes).

    Parameters
    ----------
    fs : float
        Sample rate [Hz], > 0.
    n : int, optional
        Number of grid points.
    f_min_hz : float, optional
        Lowest frequency [Hz].

    Returns
    -------
    numpy.ndarray
        ``n`` frequencies [Hz] from ``f_min_hz`` to 0.5·fs·(1 - 1e-6).

    Raises
    ------
    NanoposError
        If ``fs`` is not positive.
    """
    require(fs > 0, f"sample rate must be positive, got {fs}")
    return np.linspace(f_min_hz, 0.5 * fs * (1 - 1e-6), int(n))


def learning_operator(T, L: IlcFilter, Q: IlcFilter | None, f_hz) -> np.ndarray:
    """Q(e^{jω})·(1 - L(e^{jω})·T(e^{jω})) at ``f_hz`` [Hz] (Eq. 3.10, 3.11).

    Parameters
    ----------
    T : control.LTI or IlcFilter or callable
        Closed loop T(z): a discrete python-control system (``dt`` = 1/fs), an
        :class:`~nanopos.control.ilc.filters.IlcFilter`, or a callable returning the complex
        response at an array of frequencies [Hz].
    L : IlcFilter
        Learning filter L(z); its ``fs`` [Hz] is the sample rate.
    Q : IlcFilter or None, optional
        Robustness filter Q(z); None: Q = 1.
    f_hz : array_like
        Frequencies [Hz].

    Returns
    -------
    numpy.ndarray
        Complex Q(1 - LT) [-] at ``f_hz``.
    """
    q = 1.0 if Q is None else response(Q, f_hz)
    return q * (1.0 - response(L, f_hz) * response(T, f_hz))


@dataclass(frozen=True)
class Convergence:
    """Result of :func:`convergence_criterion`.

    Attributes
    ----------
    max_value : float
        Maximum over ω of |Q(1 - LT)| [-].
    f_at_max_hz : float
        Where the maximum occurs [Hz].
    exit_hz : float or None
        Lowest frequency where |Q(1-LT)| > 1 [Hz], None if never.
    f_hz : numpy.ndarray
        Frequency grid [Hz].
    values : numpy.ndarray
        Complex Q(1 - LT) on the grid (Nyquist plot data) [-].
    """

    max_value: float          # max over ω of |Q(1 - LT)| [-]
    f_at_max_hz: float        # where the maximum occurs [Hz]
    exit_hz: float | None     # lowest frequency where |Q(1-LT)| > 1 [Hz], None if never
    f_hz: np.ndarray          # grid [Hz]
    values: np.ndarray        # complex Q(1 - LT) on the grid (Nyquist plot data)

    @property
    def monotonic(self) -> bool:
        """True if the sufficient condition of Eq. (3.10) holds on the grid."""
        return self.max_value < 1.0


def convergence_criterion(T, L: IlcFilter, Q: IlcFilter | None = None, f_hz=None, n: int = 20000) -> Convergence:
    """Monotonic-convergence criterion max_ω |Q(1 - L·T)| (Eq. 3.10) and where it exceeds 1.

    The exit frequency is refined by bisection between grid points.

    Parameters
    ----------
    T : control.LTI or IlcFilter or callable
        Closed loop T(z): a discrete python-control system (``dt`` = 1/fs), an
        :class:`~nanopos.control.ilc.filters.IlcFilter`, or a callable returning the complex
        response at an array of frequencies [Hz].
    L : IlcFilter
        Learning filter L(z); its ``fs`` [Hz] is the sample rate.
    Q : IlcFilter or None, optional
        Robustness filter Q(z); None: Q = 1.
    f_hz : array_like, optional
        Frequency grid [Hz]; None: :func:`frequency_grid` with ``n`` points at ``L.fs``.
    n : int, optional
        Number of grid points when ``f_hz`` is None.

    Returns
    -------
    Convergence
        Maximum of |Q(1 - LT)| [-], where it occurs [Hz], the exit frequency [Hz] and the
        values on the grid.
    """
    fs = L.fs
    f = frequency_grid(fs, n) if f_hz is None else np.asarray(f_hz, dtype=float)
    v = learning_operator(T, L, Q, f)
    mag = np.abs(v)
    i = int(np.argmax(mag))
    above = np.nonzero(mag > 1.0)[0]
    exit_hz = None
    if above.size:
        k = int(above[0])
        if k == 0:
            exit_hz = float(f[0])
        else:
            lo, hi = f[k - 1], f[k]
            g = lambda x: float(np.abs(learning_operator(T, L, Q, np.array([x]))[0])) - 1.0  # noqa: E731
            for _ in range(50):
                mid = 0.5 * (lo + hi)
                if g(mid) > 0:
                    hi = mid
                else:
                    lo = mid
            exit_hz = float(0.5 * (lo + hi))
    return Convergence(float(mag[i]), float(f[i]), exit_hz, f, v)


def converged_error(e0, T, L: IlcFilter, Q: IlcFilter | None = None) -> np.ndarray:
    """Converged periodic error e∞ = (1 - Q)/(1 - Q(1 - LT))·e0 (Eq. 3.12), applied by FFT.

    ``e0``: one period of the initial error [m] at the sample rate of L.

    Parameters
    ----------
    e0 : array_like
        One period of the initial error [m], 1-D, at least 2 samples, sampled at ``L.fs``.
    T : control.LTI or IlcFilter or callable
        Closed loop T(z): a discrete python-control system (``dt`` = 1/fs), an
        :class:`~nanopos.control.ilc.filters.IlcFilter`, or a callable returning the complex
        response at an array of frequencies [Hz].
    L : IlcFilter
        Learning filter L(z); its ``fs`` [Hz] is the sample rate.
    Q : IlcFilter or None, optional
        Robustness filter Q(z); None: Q = 1.

    Returns
    -------
    numpy.ndarray
        One period of the converged error e∞ [m], same length as ``e0``.

    Raises
    ------
    NanoposError
        If ``e0`` is not 1-D with at least 2 samples, or 1 - Q(1-LT) vanishes at an FFT bin.
    """
    e0 = np.asarray(e0, dtype=float)
    require(e0.ndim == 1 and e0.size >= 2, "e0 must be a 1-D array of at least 2 samples")
    n = e0.size
    f = np.fft.rfftfreq(n, 1.0 / L.fs)
    q = np.ones_like(f, dtype=complex) if Q is None else response(Q, f)
    lt = response(L, f) * response(T, f)
    den = 1.0 - q * (1.0 - lt)
    require(bool(np.all(np.abs(den) > 1e-12)), "1 - Q(1-LT) vanishes at a bin: the converged error is undefined")
    return np.fft.irfft((1.0 - q) / den * np.fft.rfft(e0), n=n)


def _closed_loop_stable(Lloop) -> bool:
    cl = control.feedback(Lloop, 1)
    p = control.poles(cl)
    return bool(np.all(np.abs(p) < 1.0)) if control.isdtime(cl, strict=True) else bool(np.all(np.real(p) < 0))


@dataclass(frozen=True)
class GainRobustness:
    """Plant-gain range (factors) that keeps the loop stable and max|Q(1-LT)| < 1.

    Attributes
    ----------
    lower_factor : float
        Smallest admissible gain factor [-] (e.g. 0.55).
    upper_factor : float
        Largest admissible gain factor [-] (e.g. 1.45).
    """

    lower_factor: float       # smallest admissible gain factor (e.g. 0.55)
    upper_factor: float       # largest admissible gain factor (e.g. 1.45)

    @property
    def symmetric_pct(self) -> float:
        """Largest ±variation [%] around nominal kept inside the admissible range."""
        return 100.0 * min(1.0 - self.lower_factor, self.upper_factor - 1.0)


def gain_robustness(loop, L: IlcFilter, Q: IlcFilter | None = None, k_max: float = 3.0,
                    n_grid: int = 111, f_hz=None) -> GainRobustness:
    """Largest plant-gain variation keeping the loop stable and the criterion (Eq. 3.10) < 1.

    ``loop`` is the nominal discrete loop gain P(z)C(z) the learning filter L was designed
    for; the plant gain is scaled by k, T_k = kPC/(1 + kPC), while L and Q stay fixed.  The
    admissible interval around k = 1 is scanned on a grid and refined by bisection.

    Parameters
    ----------
    loop : control.LTI
        Nominal discrete loop gain P(z)C(z).
    L : IlcFilter
        Learning filter L(z); its ``fs`` [Hz] is the sample rate.
    Q : IlcFilter or None, optional
        Robustness filter Q(z); None: Q = 1.
    k_max : float, optional
        Largest gain factor scanned [-].
    n_grid : int, optional
        Grid points per side of k = 1 (k = 1 included); the lower side is scanned down to
        k = 1e-3.
    f_hz : array_like, optional
        Frequency grid [Hz]; None: 6000 points from :func:`frequency_grid`.

    Returns
    -------
    GainRobustness
        Lower and upper admissible gain factors [-].

    Raises
    ------
    NanoposError
        If the nominal design (k = 1) does not satisfy the criterion.
    """
    f = frequency_grid(L.fs, 6000) if f_hz is None else np.asarray(f_hz, float)
    Lf = response(loop, f)

    def ok(k: float) -> bool:
        if not _closed_loop_stable(k * loop):
            return False
        T = k * Lf / (1 + k * Lf)
        q = 1.0 if Q is None else response(Q, f)
        return bool(np.max(np.abs(q * (1 - response(L, f) * T))) < 1.0)

    require(ok(1.0), "the nominal design does not satisfy the criterion; gain robustness is undefined")

    def edge(direction: float, limit: float) -> float:
        ks = 1.0 + direction * np.linspace(0, abs(limit - 1.0), n_grid)
        good = 1.0
        for k in ks[1:]:
            if ok(float(k)):
                good = float(k)
            else:
                lo, hi = good, float(k)
                for _ in range(30):
                    mid = 0.5 * (lo + hi)
                    if ok(mid):
                        lo = mid
                    else:
                        hi = mid
                return lo
        return good

    return GainRobustness(edge(-1.0, 1e-3), edge(+1.0, k_max))


def iterations_to_reach(rms, target: float) -> int | None:
    """First iteration index whose RMS is <= ``target`` (same unit), or None.

    Parameters
    ----------
    rms : array_like
        RMS error per iteration.
    target : float
        Target level, in the unit of ``rms``.

    Returns
    -------
    int or None
        Index of the first iteration at or below ``target``; None if none is.
    """
    r = np.asarray(rms, float)
    idx = np.nonzero(r <= target)[0]
    return int(idx[0]) if idx.size else None


def settled_iteration(rms, rel_tol: float = 0.1, window: int = 5) -> int:
    """First iteration from which the RMS stays within (1 ± rel_tol)·(final level).

    The final level is the median of the last ``window`` iterations.

    Parameters
    ----------
    rms : array_like
        RMS error per iteration, at least two.
    rel_tol : float, optional
        Relative tolerance band around the final level [-].
    window : int, optional
        Number of last iterations whose median is the final level.

    Returns
    -------
    int
        Index of the first iteration from which every RMS lies in the band (0 if all do).

    Raises
    ------
    NanoposError
        If fewer than two iterations are given.
    """
    r = np.asarray(rms, float)
    require(r.size >= 2, "need at least two iterations")
    final = float(np.median(r[-window:]))
    outside = np.nonzero(np.abs(r - final) > rel_tol * final)[0]
    return int(outside[-1] + 1) if outside.size else 0


# ============================================================================ trial coupling
#: How consecutive trials are coupled (see :class:`~nanopos.control.ilc.runner.IlcRun`).
TRIAL_MODES = ("reset", "settle", "periodic")

#: A closed loop counts as slow when its settling time exceeds this fraction of the trial [-].
SLOW_SETTLING_FRACTION = 0.1


def settling_time(T, fraction: float = 0.01) -> float:
    """Time [s] for the slowest pole of the discrete system ``T`` to decay to ``fraction`` of its start.

    t = ln(fraction) / (fs·ln|p_max|): 1 % (the default) is 4.6 time constants.  Infinite for a
    pole on or outside the unit circle, 0 for a system without poles.

    Parameters
    ----------
    T : control.LTI
        Discrete-time SISO system.
    fraction : float, optional
        Decay fraction [-] in (0, 1).

    Returns
    -------
    float
        Settling time [s].

    Raises
    ------
    NanoposError
        If ``fraction`` is not in (0, 1) or ``T`` is not a discrete-time LTI system.
    """
    require(0 < fraction < 1, f"settling fraction must lie in (0, 1), got {fraction}")
    _, p, _, dt = discrete_zpk(T)
    r = float(np.max(np.abs(p))) if p.size else 0.0
    if r >= 1.0:
        return float("inf")
    if r == 0.0:
        return 0.0
    return float(np.log(fraction) / np.log(r) * dt)


@dataclass(frozen=True)
class TrialCoupling:
    """Which trial mode the criterion of Eq. (3.10) covers, for a loop and a trial length.

    Attributes
    ----------
    mode : str
        Trial mode, one of :data:`TRIAL_MODES`.
    settling_time_s : float
        1 % settling time of the slowest closed-loop pole [s].
    trial_s : float
        Trial (period) length [s].
    settle_periods : int
        Unrecorded settle periods before each recorded one.
    covered : bool
        True: the criterion describes the trial-to-trial error in this mode.
    statement : str
        One sentence saying what the criterion covers here.
    """

    mode: str
    settling_time_s: float     # 1 % settling time of the slowest closed-loop pole [s]
    trial_s: float             # trial (period) length [s]
    settle_periods: int
    covered: bool              # True: the criterion describes the trial-to-trial error in this mode
    statement: str             # one sentence saying what the criterion covers here


def trial_coupling(mode: str, settling_time_s: float, trial_s: float, settle_periods: int = 0,
                   fraction: float = SLOW_SETTLING_FRACTION) -> TrialCoupling:
    """Say whether max|Q(1 - LT)| < 1 covers trials run in ``mode`` (see docs/ilc.md, Trial modes).

    * ``reset``: every trial starts at rest with the same input history, so trials are
      independent; the criterion covers it for trials much longer than the loop's memory
      (the lifted finite-trial map tends to Q(1 - LT); updates filter finite records);
    * ``settle``: ``settle_periods`` unrecorded periods with the new input precede the recorded
      one; covered when the loop settles within ``fraction`` of a trial or within the settle
      periods, so that the recorded period is in periodic steady state;
    * ``periodic``: continuous operation with the stream update of
      :class:`~nanopos.control.ilc.update.PeriodicStreamIlc`; the criterion bounds each
      period's error by the one two periods earlier, transients included (covered).

    Parameters
    ----------
    mode : str
        ``'reset'``, ``'settle'`` or ``'periodic'`` (:data:`TRIAL_MODES`).
    settling_time_s : float
        Settling time of the closed loop [s], >= 0 (e.g. from :func:`settling_time`).
    trial_s : float
        Trial (period) length [s], > 0.
    settle_periods : int, optional
        Unrecorded settle periods before each recorded one, >= 0.
    fraction : float, optional
        Fraction of a trial [-] above which the loop counts as slow.

    Returns
    -------
    TrialCoupling
        The mode, the times [s], whether the criterion covers the mode and a statement.

    Raises
    ------
    NanoposError
        If ``mode`` is unknown, ``trial_s`` <= 0, ``settling_time_s`` < 0 or
        ``settle_periods`` < 0.
    """
    require(mode in TRIAL_MODES, f"trial mode must be one of {', '.join(TRIAL_MODES)}, got '{mode}'")
    require(trial_s > 0 and settling_time_s >= 0, "trial length must be > 0 s and settling time >= 0 s")
    require(int(settle_periods) >= 0, f"settle periods must be >= 0, got {settle_periods}")
    n = int(settle_periods)
    slow = settling_time_s > fraction * trial_s
    ts = f"the closed loop settles (1 %) in {settling_time_s * 1e3:.4g} ms, the trial lasts {trial_s * 1e3:.4g} ms"
    if mode == "reset":
        ok, why = True, "each trial starts at rest, so trials are independent (finite-trial updates)"
    elif mode == "periodic":
        ok, why = True, ("the stream update bounds each period's error by max|Q(1-LT)| times the error two "
                         "periods earlier, transients included")
    else:
        ok = (not slow) or settling_time_s <= n * trial_s
        why = (f"{n} settle period(s) let the recorded period reach periodic steady state" if ok else
               f"{n} settle period(s) do not cover it, so each recorded period holds the transient of the "
               "input change at the period boundary and the criterion does not describe the trials")
    text = f"trial mode {mode}: {ts}; {why}"
    return TrialCoupling(mode, float(settling_time_s), float(trial_s), n, bool(ok), text)
