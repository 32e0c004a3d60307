"""MIMO analysis and a decoupled design for the 2x2 XY loop (Eq. 5.1; issue 12, item 4).

The XY stage is a 2-input 2-output plant (Eq. 5.1): commands ``[u_x, u_y]`` [V] -> positions
``[x_1, y_1]`` [m].  §5.2 closes one SISO loop per axis with C_yy of Eq. (5.3) and treats the
cross-axis terms as an output disturbance; §5.5 names a MIMO design as future work.  This
module gives the tools to check that choice and an alternative:

* :func:`frequency_response_matrix` -- P(jω) as an (n_f, n, n) array (model or FRF data);
* :func:`rga`, :func:`rga_number` -- relative gain array Λ = P ∘ (P^-1)^T over frequency;
* :func:`gershgorin_radii`, :func:`diagonal_dominance`, :func:`gershgorin_check` -- Gershgorin
  bands and Rosenbrock's diagonal-dominance condition on the return difference I + L;
* :func:`characteristic_loci`, :func:`generalized_nyquist`, :func:`closed_loop_poles_verdict` --
  the generalized Nyquist criterion (encirclements of -1 by the eigenvalues of L) and the
  closed-loop poles of ``control.feedback`` on the same loop;
* :func:`decoupler`, :func:`decoupled_controller`, :func:`diagonal_controller`,
  :func:`sampled_loop` -- a static (real) decoupler and K = D · diag(C_x, C_y);
* :func:`xy_plant`, :func:`xy_analysis` -- the XY plant of nanopos (Eq. 5.2 with its coupling,
  or the Chapter IV mechanism at an operating point) and the whole analysis of its loop.

Units: SI inside; frequencies in Hz at the API edge (names end in ``_hz``).  Arrays are
array-in/array-out over frequency (leading axis), python-control objects in and out.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import control
import numpy as np

from nanopos.errors import NanoposError

#: Default frequencies the RGA is reported at [Hz] (below, near and above the 70 Hz crossover).
RGA_REPORT_HZ = (1.0, 10.0, 70.0, 150.0, 500.0)
#: Relative offset of the Nyquist contour from the stability boundary (poles on it count as stable).
CONTOUR_OFFSET = 1e-7
_MAX_STEP_RAD = math.pi / 4      # largest phase step of det(I + L) accepted between contour points
_MAX_REFINE = 40


def _lti(sys, name: str) -> None:
    if not isinstance(sys, control.LTI):
        raise NanoposError(f"{name} must be a python-control LTI system, got {type(sys).__name__}")


def _square(M: np.ndarray, name: str) -> np.ndarray:
    M = np.asarray(M)
    if M.ndim < 2 or M.shape[-1] != M.shape[-2]:
        raise NanoposError(f"{name} must be a square matrix or an (n_f, n, n) array, got shape {M.shape}")
    if not np.all(np.isfinite(M)):
        raise NanoposError(f"{name} contains NaN or infinite values (a pole on the frequency grid?)")
    return M


# --------------------------------------------------------------------------- frequency response
def frequency_response_matrix(P, f_hz) -> np.ndarray:
    """Frequency response matrix P(j2πf) of a square MIMO system.

    Parameters
    ----------
    P : control.LTI or array_like
        Continuous (s = j2πf) or discrete (z = exp(j2πf·dt)) python-control system with as many
        inputs as outputs, or FRF data already evaluated at ``f_hz``: an (n_f, n, n) array.
    f_hz : array_like
        Frequencies [Hz], (n_f,); at most the Nyquist frequency of a discrete system.

    Returns
    -------
    numpy.ndarray
        Complex (n_f, n, n): ``out[k, i, j]`` is output i per input j at ``f_hz[k]`` (units of P).
    """
    f = np.atleast_1d(np.asarray(f_hz, float))
    if f.ndim != 1 or not np.all(np.isfinite(f)) or np.any(f < 0):
        raise NanoposError("f_hz must be a 1-D array of finite frequencies >= 0 [Hz]")
    if not isinstance(P, control.LTI):
        M = _square(np.asarray(P, complex), "FRF data")
        if M.ndim != 3 or M.shape[0] != f.size:
            raise NanoposError(f"FRF data must be (n_f, n, n) with n_f = len(f_hz) = {f.size}, got {M.shape}")
        return M.copy()
    if P.ninputs != P.noutputs:
        raise NanoposError(f"P must be square, got {P.noutputs}x{P.ninputs}")
    if control.isdtime(P, strict=True) and np.any(f > 0.5 / P.dt * (1 + 1e-12)):
        raise NanoposError(f"f_hz must not exceed the Nyquist frequency {0.5 / P.dt:g} Hz of a discrete P")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        resp = control.frequency_response(P, 2 * np.pi * f, squeeze=False)
    return np.moveaxis(np.asarray(resp.complex, complex).reshape(P.noutputs, P.ninputs, f.size), -1, 0)


# --------------------------------------------------------------------------- interaction measures
def rga(Pjw) -> np.ndarray:
    """Relative gain array Λ = P ∘ (P^-1)^T (element-wise product), per frequency.

    Parameters
    ----------
    Pjw : array_like
        (n, n) or (n_f, n, n) complex matrix (any units).

    Returns
    -------
    numpy.ndarray
        Λ, same shape, dimensionless; rows and columns each sum to 1.  Λ = I for a diagonal
        (or triangular) P; |λ_ij| >> 1 marks an ill-conditioned, strongly interacting plant.
    """
    M = _square(np.asarray(Pjw, complex), "P")
    try:
        inv = np.linalg.inv(M)
    except np.linalg.LinAlgError:
        raise NanoposError("P is singular at some frequency: the RGA is undefined there") from None
    return M * np.swapaxes(inv, -1, -2)


def rga_number(Lam) -> np.ndarray:
    """RGA number sum_ij |Λ - I|_ij [-], per frequency: 0 for a decoupled plant."""
    L = _square(np.asarray(Lam, complex), "RGA")
    return np.sum(np.abs(L - np.eye(L.shape[-1])), axis=(-2, -1))


def gershgorin_radii(M, by: str = "column") -> tuple[np.ndarray, np.ndarray]:
    """Gershgorin discs of a matrix over frequency: (centres M_ii, radii).

    Parameters
    ----------
    M : array_like
        (n, n) or (n_f, n, n) complex matrix, e.g. P(jω) or L(jω) = P C.
    by : {"column", "row"}
        Column discs: r_i = sum_{j≠i} |M_ji|; row discs: r_i = sum_{j≠i} |M_ij|.

    Returns
    -------
    (numpy.ndarray, numpy.ndarray)
        Centres (..., n) complex and radii (..., n) >= 0, in the units of M.
    """
    if by not in ("column", "row"):
        raise NanoposError(f"by must be 'column' or 'row', got {by!r}")
    A = _square(np.asarray(M, complex), "M")
    mag = np.abs(A)
    diag = np.diagonal(A, axis1=-2, axis2=-1)
    off = (mag.sum(axis=-2) if by == "column" else mag.sum(axis=-1)) - np.abs(diag)
    return diag.copy(), np.maximum(off, 0.0)


def diagonal_dominance(M, by: str = "column") -> np.ndarray:
    """Gershgorin ratio r_i / |M_ii| [-], (..., n): M is diagonally dominant where all are < 1.

    Parameters
    ----------
    M : array_like
        (n, n) or (n_f, n, n) complex matrix (any units).
    by : {"column", "row"}
        Disc orientation, as in :func:`gershgorin_radii` (default ``"column"``).

    Returns
    -------
    numpy.ndarray
        Ratios (..., n) [-]; inf where M_ii = 0.
    """
    c, r = gershgorin_radii(M, by)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(np.abs(c) > 0, r / np.abs(c), np.inf)


@dataclass
class GershgorinCheck:
    """Gershgorin discs of the return difference I + L(jω) over frequency.

    ``f_hz`` (n_f,); ``ratio`` (n_f, n): disc radius / distance of its centre 1 + L_ii from the
    origin (< 1: the disc excludes the origin, i.e. the band of L_ii excludes -1); ``excluded``
    (n_f,): all discs exclude the origin there; ``dominant``: at every frequency, so that
    (Rosenbrock) the MIMO loop is stable iff the diagonal loops L_ii, each with its band, encircle
    -1 as the open loop's unstable poles require; ``worst_ratio`` and ``worst_hz``: the largest
    ratio and where.

    Attributes
    ----------
    f_hz : numpy.ndarray, shape (n_f,)
        Frequencies [Hz].
    ratio : numpy.ndarray, shape (n_f, n)
        Disc radius / |1 + L_ii| [-].
    excluded : numpy.ndarray of bool, shape (n_f,)
        All discs exclude the origin at that frequency.
    dominant : bool
        ``excluded`` at every frequency.
    worst_ratio : float
        The largest ratio [-].
    worst_hz : float
        Where it occurs [Hz].
    """

    f_hz: np.ndarray
    ratio: np.ndarray
    excluded: np.ndarray
    dominant: bool
    worst_ratio: float
    worst_hz: float


def gershgorin_check(Ljw, f_hz, by: str = "column") -> GershgorinCheck:
    """Whether the Gershgorin discs of I + L exclude the origin at every frequency.

    Parameters
    ----------
    Ljw : array_like
        Loop L(jω) = P(jω) K(jω), (n_f, n, n) [-].
    f_hz : array_like
        The frequencies of ``Ljw`` [Hz], (n_f,).
    by : {"column", "row"}
        Disc orientation (either one suffices for the theorem).

    Returns
    -------
    GershgorinCheck
        The discs' ratios over frequency and the verdict.

    Raises
    ------
    NanoposError
        If ``Ljw`` is not (n_f, n, n) with n_f = len(f_hz) or holds non-finite values.
    """
    L = _square(np.asarray(Ljw, complex), "L")
    f = np.asarray(f_hz, float).reshape(-1)
    if L.ndim != 3 or L.shape[0] != f.size:
        raise NanoposError(f"L must be (n_f, n, n) with n_f = len(f_hz) = {f.size}, got {L.shape}")
    ratio = diagonal_dominance(np.eye(L.shape[-1]) + L, by)
    excluded = np.all(ratio < 1.0, axis=-1)
    worst = np.max(ratio, axis=-1)
    k = int(np.argmax(worst))
    return GershgorinCheck(f, ratio, excluded, bool(np.all(excluded)), float(worst[k]), float(f[k]))


# --------------------------------------------------------------------------- generalized Nyquist
def characteristic_loci(Ljw) -> np.ndarray:
    """Eigenvalues of L(jω) over frequency, (n_f, n) complex [-].

    For n = 2 the two branches are kept continuous (at each step the pairing with the previous
    point that moves least; done for all steps at once by the parity of the swaps).
    """
    L = _square(np.asarray(Ljw, complex), "L")
    lam = np.linalg.eigvals(L)
    if lam.ndim != 2 or lam.shape[1] != 2 or lam.shape[0] < 2:
        return lam
    a, b = lam[1:], lam[:-1]
    keep = np.abs(a[:, 0] - b[:, 0]) + np.abs(a[:, 1] - b[:, 1])
    swap = np.abs(a[:, 0] - b[:, 1]) + np.abs(a[:, 1] - b[:, 0])
    parity = np.concatenate([[0], np.cumsum(swap < keep) % 2]).astype(bool)
    out = lam.copy()
    out[parity] = lam[parity][:, ::-1]
    return out


def winding(values) -> tuple[float, float]:
    """(total phase change [rad], largest step [rad]) of a complex curve, (n,), point to point."""
    v = np.asarray(values, complex).reshape(-1)
    if v.size < 2 or not np.all(np.isfinite(v)) or np.any(v == 0):
        raise NanoposError("the curve passes through (or is not finite near) the origin: no winding number")
    steps = np.angle(v[1:] / v[:-1])
    return float(np.sum(steps)), float(np.max(np.abs(steps)))


@dataclass
class GeneralizedNyquist:
    """Generalized Nyquist criterion on a square loop L (negative unity feedback).

    ``f_hz`` (n_f,): the positive half of the contour (0 .. inf or the Nyquist frequency);
    ``loci`` (n_f, n): characteristic loci, eigenvalues of L there; ``det`` (n_f,): det(I + L);
    ``encirclements``: net anticlockwise encirclements of -1 by the loci over the whole contour
    (= of the origin by det(I + L)); ``open_loop_unstable``: poles of L outside the stability
    region (the realisation's; poles on the boundary count as stable: the contour passes
    ``offset`` outside it); ``closed_loop_unstable`` = open_loop_unstable - encirclements;
    ``stable``: it is 0.  ``discrete``: z-plane (unit circle) rather than s-plane.

    Attributes
    ----------
    f_hz : numpy.ndarray, shape (n_f,)
        Frequencies of the upper half contour [Hz].
    loci : numpy.ndarray, shape (n_f, n)
        Characteristic loci (eigenvalues of L) [-], complex.
    det : numpy.ndarray, shape (n_f,)
        det(I + L) on the contour, complex.
    encirclements : int
        Net anticlockwise encirclements N of -1.
    open_loop_unstable : int
        Open-loop poles P outside the stability region.
    closed_loop_unstable : int
        Z = P - N.
    stable : bool
        Z == 0.
    discrete : bool
        z-plane contour (discrete L).
    offset : float
        The contour's distance from the stability boundary: in rad/s (s-plane, the relative offset
        times the largest pole magnitude, at least 1) or relative to |z| = 1 (z-plane).
    """

    f_hz: np.ndarray
    loci: np.ndarray
    det: np.ndarray
    encirclements: int
    open_loop_unstable: int
    closed_loop_unstable: int
    stable: bool
    discrete: bool
    offset: float


def _open_loop_poles(L) -> np.ndarray:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return np.asarray(control.poles(L), complex)


def _contour_grid(poles: np.ndarray, discrete: bool, dt: float, offset: float, per_decade: int) -> np.ndarray:
    """Angular frequencies [rad/s] of the upper half contour: log grid + points around each pole."""
    if discrete:
        offset = offset / dt                       # the contour's distance from |z| = 1 in rad/s
        top = math.pi / dt
        width = np.abs(np.log(np.maximum(np.abs(poles), 1e-300))) / dt
        w_pole = np.abs(np.angle(poles)) / dt
    else:
        top = 1e3 * max(1.0, float(np.max(np.abs(poles), initial=0.0)))
        width = np.abs(poles.real)
        w_pole = np.abs(poles.imag)
    lo = max(offset * 1e-3, top * 1e-14)
    grid = [np.array([0.0, top]), np.geomspace(lo, top, int(per_decade * math.log10(top / lo)) + 2)]
    near = w_pole[w_pole > 0]
    if near.size:
        spread = (np.maximum(width[w_pole > 0], offset))[:, None] * np.linspace(-5, 5, 21)[None, :]
        grid.append((near[:, None] + spread).reshape(-1))
    w = np.unique(np.concatenate(grid))
    return w[(w >= 0) & (w <= top)]


def _points(w: np.ndarray, discrete: bool, dt: float, offset: float) -> np.ndarray:
    """Contour points (s = offset + jω, or z = (1 + offset) e^{jωdt})."""
    return (1 + offset) * np.exp(1j * w * dt) if discrete else offset + 1j * w


def _eval(L, x: np.ndarray) -> np.ndarray:
    """L at the complex points ``x``, (n_x, n, n) (python-control's evaluation)."""
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore")
        v = np.asarray(L(x, squeeze=False), complex)
    return np.moveaxis(v.reshape(L.noutputs, L.ninputs, x.size), -1, 0)


def generalized_nyquist(L, per_decade: int = 200, offset: float | None = None) -> GeneralizedNyquist:
    """Closed-loop stability of u = -y feedback around a square L by the generalized Nyquist criterion.

    det(I + L(s)) is followed along the Nyquist contour (s = σ + jω, σ = ``offset`` x the largest
    pole magnitude; or z = (1 + offset) e^{jωT}), its winding counted (the upper half, doubled by
    conjugate symmetry), and Z = P - N gives the closed-loop poles outside the stability region.
    The grid is logarithmic plus points around every open-loop pole, refined where det(I + L)
    turns by more than 45 deg between points.

    Parameters
    ----------
    L : control.LTI
        Loop P·K, continuous or discrete, n x n.
    per_decade : int
        Log-grid density before refinement.
    offset : float, optional
        Relative contour offset (default :data:`CONTOUR_OFFSET`).

    Returns
    -------
    GeneralizedNyquist
        The loci, det(I + L), the encirclement count and the verdict.

    Raises
    ------
    NanoposError
        If L is not a square LTI system, or det(I + L) cannot be resolved on the contour
        (a closed-loop pole on the stability boundary?).
    """
    _lti(L, "L")
    if L.ninputs != L.noutputs:
        raise NanoposError(f"L must be square, got {L.noutputs}x{L.ninputs}")
    discrete = control.isdtime(L, strict=True)
    dt = float(L.dt) if discrete else 0.0
    poles = _open_loop_poles(L)
    rel = CONTOUR_OFFSET if offset is None else float(offset)
    eps = rel if discrete else rel * max(1.0, float(np.max(np.abs(poles), initial=0.0)))
    P_unst = int(np.sum(np.abs(poles) > 1 + eps)) if discrete else int(np.sum(poles.real > eps))
    w = _contour_grid(poles, discrete, dt, eps, per_decade)
    n = L.ninputs
    Lx = _eval(L, _points(w, discrete, dt, eps))
    det = np.linalg.det(np.eye(n) + Lx)
    for _ in range(_MAX_REFINE):
        total, step = winding(det)
        if step <= _MAX_STEP_RAD:
            break
        bad = np.nonzero(np.abs(np.angle(det[1:] / det[:-1])) > _MAX_STEP_RAD)[0]
        w_new = 0.5 * (w[bad] + w[bad + 1])
        L_new = _eval(L, _points(w_new, discrete, dt, eps))
        order = np.argsort(np.concatenate([w, w_new]), kind="stable")
        w = np.concatenate([w, w_new])[order]
        Lx = np.concatenate([Lx, L_new])[order]
        det = np.linalg.det(np.eye(n) + Lx)
    else:
        raise NanoposError("generalized Nyquist: det(I + L) could not be resolved on the contour "
                           "(a closed-loop pole on the stability boundary?)")
    N = int(round(total / math.pi))
    if abs(total / math.pi - N) > 0.05:
        raise NanoposError(f"generalized Nyquist: the winding {total / (2 * math.pi):.3f} turns is not an integer")
    Z = P_unst - N
    f = w / (2 * math.pi)
    return GeneralizedNyquist(f, characteristic_loci(Lx), det, N, P_unst, Z, Z == 0, discrete, eps)


def closed_loop_poles_verdict(L) -> tuple[bool, np.ndarray]:
    """(stable, poles) of ``control.feedback(L, I)``: all Re < 0 (continuous) or |z| < 1 (discrete)."""
    _lti(L, "L")
    n = L.ninputs
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        poles = np.asarray(control.poles(control.feedback(control.ss(L), np.eye(n))), complex)
    stable = bool(np.all(np.abs(poles) < 1)) if control.isdtime(L, strict=True) else bool(np.all(poles.real < 0))
    return stable, poles


# --------------------------------------------------------------------------- decoupled design
def decoupler(P, f_hz: float = 0.0) -> np.ndarray:
    """Static real decoupler D [-] with P(j2πf)·D ≈ diag(P_ii(j2πf)).

    At ``f_hz`` = 0 (default) P(0) is real and D = P(0)^-1 diag(P(0)): P(0)·D is diagonal with the
    plant's own diagonal gains, so per-axis controllers designed for P_ii still fit.  Elsewhere a
    real approximation (a simple form of ALIGN): R = Re(diag(e^{-j∠P_ii}) P(jω)), each row turned
    by the phase of its diagonal term, and D = R^-1 diag(R); exact when each row of P(jω) has one
    phase (e.g. P = g(s) M, a misalignment).

    Parameters
    ----------
    P : control.LTI or array_like
        Square plant (python-control) or its value at ``f_hz``: an (n, n) complex matrix.
    f_hz : float
        Design frequency [Hz] (e.g. the 70 Hz crossover), >= 0.

    Returns
    -------
    numpy.ndarray
        Real (n, n) input transformation: u = D · v.
    """
    if not (math.isfinite(f_hz) and f_hz >= 0):
        raise NanoposError(f"decoupler design frequency must be finite and >= 0 [Hz], got {f_hz!r}")
    if isinstance(P, control.LTI):
        M = frequency_response_matrix(P, [f_hz])[0]
    else:
        M = _square(np.asarray(P, complex), "P")
        if M.ndim != 2:
            raise NanoposError(f"P must be one (n, n) matrix, got shape {M.shape}")
    rot = np.exp(-1j * np.angle(np.diagonal(M)))
    R = np.real(rot[:, None] * M)
    try:
        D = np.linalg.solve(R, np.diag(np.diagonal(R)))
    except np.linalg.LinAlgError:
        raise NanoposError(f"the real approximation of P at {f_hz:g} Hz is singular: no static decoupler") from None
    if not np.all(np.isfinite(D)) or np.linalg.cond(R) > 1e12:
        raise NanoposError(f"the real approximation of P at {f_hz:g} Hz is singular: no static decoupler")
    return D


def diagonal_controller(controllers) -> control.StateSpace:
    """diag(C_1, .., C_n) [V/m] as one python-control state space (n inputs = errors, n outputs)."""
    cs = list(controllers)
    if len(cs) < 1:
        raise NanoposError("need at least one per-axis controller")
    for j, c in enumerate(cs):
        _lti(c, f"controllers[{j}]")
        if c.ninputs != 1 or c.noutputs != 1:
            raise NanoposError(f"controllers[{j}] must be SISO, got {c.noutputs}x{c.ninputs}")
    if len({control.isdtime(c, strict=True) for c in cs}) > 1:
        raise NanoposError("per-axis controllers must all be continuous or all discrete (same dt)")
    return control.append(*[control.ss(c) for c in cs])


def decoupled_controller(D, controllers) -> control.StateSpace:
    """K = D · diag(C_x, C_y) [V/m]: per-axis controllers behind a static decoupler (u = K e).

    Parameters
    ----------
    D : array_like
        Real (n, n) decoupler [-] (as :func:`decoupler` returns).
    controllers : iterable of control.LTI
        The n SISO per-axis controllers C_i, error [m] -> command [V], all continuous or all
        discrete.

    Returns
    -------
    control.StateSpace
        K, n errors [m] -> n commands [V].
    """
    Cd = diagonal_controller(controllers)
    D = np.asarray(D, float)
    if D.shape != (Cd.noutputs, Cd.noutputs) or not np.all(np.isfinite(D)):
        raise NanoposError(f"decoupler must be a finite real {Cd.noutputs}x{Cd.noutputs} matrix, got {D.shape}")
    k = Cd.noutputs
    static = control.ss(np.zeros((0, 0)), np.zeros((0, k)), np.zeros((k, 0)), D, Cd.dt)
    return control.ss(static * Cd)


def sampled_loop(P, K, fs_hz: float, delay_samples: int = 0) -> control.StateSpace:
    """The loop as the twin runs it: L(z) = P_zoh(z) · K_tustin(z) · z^-d at ``fs_hz`` [Hz].

    Parameters
    ----------
    P : control.LTI
        Plant, commands [V] -> positions [m]; continuous (sampled by ZOH) or discrete (used as it
        is).
    K : control.LTI
        Controller, errors [m] -> commands [V]; continuous (Tustin) or discrete (as it is).
    fs_hz : float
        Loop rate [Hz], > 0.
    delay_samples : int, optional
        Loop delay d in samples (default 0).

    Returns
    -------
    control.StateSpace
        The discrete loop L(z) [-], sample time 1/fs_hz [s].
    """
    _lti(P, "P")
    _lti(K, "K")
    if not (math.isfinite(fs_hz) and fs_hz > 0):
        raise NanoposError(f"loop rate must be positive [Hz], got {fs_hz!r}")
    dt = 1.0 / fs_hz
    Pd = P if control.isdtime(P, strict=True) else control.sample_system(control.ss(P), dt, "zoh")
    Kd = K if control.isdtime(K, strict=True) else control.sample_system(control.ss(K), dt, "tustin")
    L = control.ss(Pd) * control.ss(Kd)
    if delay_samples:
        z = control.ss(control.tf([1], [1] + [0] * int(delay_samples), dt))
        L = L * control.append(*([z] * L.ninputs))
    return control.ss(L)


# --------------------------------------------------------------------------- the XY plant
def xy_plant(fidelity: str = "linear", point=(0.0, 0.0), system=None, coupling: float | None = None):
    """The 2x2 XY plant, commands [V] -> positions [m] (Eq. 5.1), as a python-control state space.

    ``"linear"`` / ``"full"``: G_yy(s) of Eq. (5.2) on both axes with the commands mixed by
    [[1, e], [e, 1]] (the twin's cross-axis coupling e, twin.toml, or ``coupling``), the
    current-mode driver included; ``point`` is ignored.  ``"physics"``: the Chapter IV XY
    mechanism + voice coils + current drive linearised at ``point`` (X, Y) [m] (the plant
    :class:`nanopos.sim.XYTwin` schedules; coupling from the mechanism).

    Parameters
    ----------
    fidelity : {"linear", "full", "physics"}
        The plant model (default ``"linear"``; ``"full"`` is the same plant).
    point : tuple of float
        Operating point (X, Y) [m], within ±10 mm; ``"physics"`` only (default (0, 0)).
    system : optional
        The system of the ``"physics"`` mechanism (passed to ``XYPhysics``); ignored otherwise.
    coupling : float, optional
        Cross-axis coupling e [-] for ``"linear"``/``"full"`` (default: the twin's); refused for
        ``"physics"``.

    Returns
    -------
    control.StateSpace
        2 commands [V] -> 2 positions [m] (m/V).

    Raises
    ------
    NanoposError
        For another ``fidelity``, ``coupling`` with ``"physics"``, or a point off the ±10 mm
        range.
    """
    from nanopos.plant import physical

    if fidelity in ("linear", "full"):
        return control.ss(physical.xy_plant(coupling).sys[0:2, 0:2])
    if fidelity != "physics":
        raise NanoposError(f"fidelity must be linear, full or physics, got {fidelity!r}")
    if coupling is not None:
        raise NanoposError("coupling applies to fidelity 'linear'/'full'; the physics plant takes it from the mechanism")
    from nanopos.plant import xy_physical as XP

    p = np.asarray(point, float).reshape(-1)
    if p.shape != (2,) or not np.all(np.isfinite(p)) or np.any(np.abs(p) > 1e-2):
        raise NanoposError(f"operating point must be a finite (X, Y) pair within +-10 mm [m], got {point!r}")
    return control.ss(XP.XYPhysics(system).linearise((float(p[0]), float(p[1]))).plant.sys[0:2, 0:2])


def _loop_report(L, f_hz: np.ndarray) -> dict:
    """Gershgorin and generalized Nyquist vs closed-loop poles of one sampled loop."""
    g = gershgorin_check(frequency_response_matrix(L, f_hz), f_hz)
    gn = generalized_nyquist(L)
    stable, poles = closed_loop_poles_verdict(L)
    mag = np.abs(poles) if gn.discrete else poles.real
    return {"gershgorin_dominant": g.dominant, "gershgorin_worst_ratio": g.worst_ratio,
            "gershgorin_worst_hz": g.worst_hz, "nyquist_encirclements": gn.encirclements,
            "open_loop_unstable_poles": gn.open_loop_unstable, "nyquist_closed_loop_unstable": gn.closed_loop_unstable,
            "nyquist_stable": gn.stable, "poles_stable": stable,
            ("max_pole_radius" if gn.discrete else "max_pole_real_rad_per_s"): float(np.max(mag)),
            "agree": gn.stable == stable, "_nyquist": gn, "_gershgorin": g}


def xy_analysis(fidelity: str = "linear", point=(0.0, 0.0), system=None, rga_hz=RGA_REPORT_HZ,
                decouple_hz: float = 0.0, n_grid: int = 2000) -> dict:
    """RGA, Gershgorin and generalized Nyquist of the XY loop: per-axis C_yy vs decoupled K.

    The controllers are the system's per-axis C (Eq. 5.3 for the bundled ``xy``); the loops are
    sampled as the twin runs them (ZOH plant, Tustin controller, the system's rate and delay).
    Returns a dict (frequencies [Hz]); keys starting with ``_`` hold arrays/objects for plots.

    Parameters
    ----------
    fidelity : {"linear", "full", "physics"}
        The plant model, as :func:`xy_plant` (default ``"linear"``).
    point : tuple of float
        Operating point (X, Y) [m] of the ``"physics"`` plant (default (0, 0)).
    system : str or pathlib.Path or System, optional
        What :func:`nanopos.system.load_system` accepts; None (default) loads ``"xy"``. Must have
        two axes.
    rga_hz : sequence of float
        Frequencies [Hz] the RGA is reported at (default :data:`RGA_REPORT_HZ`).
    decouple_hz : float
        Design frequency of the static decoupler [Hz] (default 0).
    n_grid : int
        Number of log-spaced frequencies from 0.1 Hz to half the loop rate (default 2000).

    Returns
    -------
    dict
        ``fidelity``, ``point_m`` [m], ``loop_rate_hz`` [Hz], ``delay_samples``, ``rga`` (per
        report frequency: ``f_hz``, ``lambda11``, ``rga_number``), ``rga_number_max`` and its
        ``_hz``, ``plant_dominance_max`` and its ``_hz``, ``dc_gain_m_per_v`` (2, 2) [m/V],
        ``decoupler``, ``decouple_hz``, the loop reports ``per_axis`` and ``decoupled``, and
        ``_f_hz``, ``_rga``.

    Raises
    ------
    NanoposError
        If the system does not have two axes.
    """
    from nanopos.plant import compose
    from nanopos.system import load_system

    s = load_system("xy" if system is None else system)
    if s.n_axes != 2:
        raise NanoposError(f"system '{s.name}' has {s.n_axes} axes; the MIMO analysis needs the XY stage")
    P = xy_plant(fidelity, point, s)
    Cs = [compose.controller(s, j) for j in range(2)]
    fs, delay = s.rate_hz, int(round(s.loop["delay_samples"]))
    f = np.geomspace(0.1, 0.5 * fs, n_grid)
    Pjw = frequency_response_matrix(P, f)
    lam = rga(Pjw)
    fr = np.asarray(rga_hz, float)
    lam_r = rga(frequency_response_matrix(P, fr))
    D = decoupler(P, decouple_hz)
    out = {"fidelity": fidelity, "point_m": [float(v) for v in np.asarray(point, float).reshape(-1)],
           "loop_rate_hz": fs, "delay_samples": delay,
           "rga": [{"f_hz": float(fk), "lambda11": complex(lk[0, 0]), "rga_number": float(rga_number(lk))}
                   for fk, lk in zip(fr, lam_r)],
           "rga_number_max": float(np.max(rga_number(lam))),
           "rga_number_max_hz": float(f[int(np.argmax(rga_number(lam)))]),
           "plant_dominance_max": float(np.max(diagonal_dominance(Pjw))),
           "plant_dominance_max_hz": float(f[int(np.argmax(np.max(diagonal_dominance(Pjw), axis=-1)))]),
           "dc_gain_m_per_v": np.real(frequency_response_matrix(P, [0.0])[0]),
           "decoupler": D, "decouple_hz": decouple_hz}
    designs = {"per_axis": diagonal_controller(Cs), "decoupled": decoupled_controller(D, Cs)}
    for name, K in designs.items():
        out[name] = _loop_report(sampled_loop(P, K, fs, delay), f)
    out["_f_hz"], out["_rga"] = f, lam
    return out
