"""Constrained ILC: the norm-optimal update as a quadratic program with actuator and output limits.

Each iteration the next ILC input u⁺ [m] (serial input, metres of loop reference) minimises

    J(u⁺) = q·||e⁺||² + r·||u⁺||² + s·||u⁺ - u_k||²,     e⁺ = e_k - G (u⁺ - u_k),

with G the lifted closed loop T(z) (ILC input -> measured output) and e_k the measured error,
subject to, on every sample,

* |u⁺| <= ``input_max_m`` and |u⁺(t+1) - u⁺(t)| <= ``slew_max_m_per_s``/fs (slew);
* |v⁺| <= ``command_max_v``, v⁺ = v_k + M (u⁺ - u_k): the controller command (DAC volts) with
  M the lifted path ILC input -> command, C/(1 + PC).  In voltage mode the supply maps onto the
  command: the amplifier is G_a w_a/(s + w_a), whose impulse response is positive with unit DC
  gain, so |V_a| <= G_a·max|v| and |v| <= V_supply/G_a keeps the drive voltage in the supply;
* |i⁺| <= min(``current_max_a``, sqrt(``power_max_w``/R)), i⁺ = i_k + M_i (u⁺ - u_k): the coil
  current.  The power bound R i² <= P is not a linear constraint; on one sample it is *exactly*
  the interval |i| <= sqrt(P/R) (the convexification is exact per sample), and it implies the
  mean power over the trial <= P, i.e. it is a conservative (inner) bound for the mean-power
  (continuous) rating;
* |e⁺| <= ``error_band_m`` and |r - e⁺| <= ``stroke_m`` (output band, stage stroke).

v_k and i_k are the measured command and current of iteration k when given (the incremental
form absorbs what the linear model misses, e.g. K_t(x)); otherwise the model's prediction from
the reference (:meth:`PathModel.offsets`).

Solver (issue 13 items 2 and 6): a primal-dual interior-point method on the closed loop's state
space.  The paths are outputs of one sampled loop x_{t+1} = A x_t + B u_t (``PathModel.ss``, or
the paths' own realisations); diagonalised (B scaled to ones) every path is a sum of first-order
sections, checked against the path responses to MODAL_REL_TOL.  Every operator (G, M, M_i and
their adjoints, periodic or from rest) then costs O(N n), and each Newton system H + FᵀDF (F the
stacked limit rows, D diagonal) is an LQ problem with time-varying weights, solved by a Riccati
recursion in O(N n²): the diagonal dynamics make the congruence diag(λ)ᴴ P diag(λ) elementwise
(n = 11 states on the single axis, one more holding u(t-1) for the slew).  This is the banded
structure of the state-space KKT system, factored stage by stage.  From rest the recursions run
once over the trial (exact); periodic trials run them round the period until they repeat, or
solve the cyclic boundary exactly (:class:`_Lq`).  Each interior-point iteration (Mehrotra
predictor-corrector, CVXOPT's starting point) factors once and solves twice; 10-32 iterations.
Where the modal form fails its check (defective modes) the dense solver below is used.  The
result is certified by its duality gap: the multipliers z >= 0 give a lower bound d(z) <= J*, the
solver stops at a relative gap of GAP_TOL and strong convexity (H >= (r+s)I) bounds
||u - u*||₂ <= sqrt(2·gap/(r+s)), about 1e-6 of ||u|| (``StepResult.gap`` and ``status``).  The
result is checked on the exact path responses (FFT of :func:`ss_response`): an excess over
``tol`` of a limit raises; nothing is clipped.

Measured (docs/ilc.md, ``benchmarks/bench_ilc.py``): N = 20,000 periodic, about 6,000 active rows,
0.5-0.6 s on one core, where the earlier dense solver (kept as ``method="dense"``: constraint
generation, the working-set dual solved by ``scipy.optimize.nnls``) took 159 s at N = 5000.  No
QP library is a dependency: on the same problem as a sparse state-space QP, clarabel 0.11.1 (sparse
interior point) took 9.7 s at N = 20,000, and OSQP 1.1.3 (ADMM) did not reach 1e-6 in 200,000
iterations (79 s) at N = 500 (the command path C/(1+PC) spans three decades of gain); docs/ilc.md
gives the numbers.  The kernels use numba, already a dependency.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np
import scipy.sparse as sp
from numba import njit

from nanopos.errors import NanoposError, require

LIMIT_KEYS = ("input_max_m", "command_max_v", "current_max_a", "power_max_w", "slew_max_m_per_s",
              "error_band_m", "stroke_m")
DENSE_MAX = 2048          # trials up to this length use dense lifted matrices


@dataclass(frozen=True)
class IlcConstraints:
    """Per-sample limits of a constrained ILC update (SI units; None: not constrained).

    ``coil_resistance_ohm`` [Ω] converts ``power_max_w`` into the current bound sqrt(P/R).
    ``margin`` [-] (0 < margin <= 1) scales every limit, to leave room for noise and model error.
    Every limit that is set must be a positive finite number (checked in ``__post_init__``).

    Attributes
    ----------
    input_max_m : float or None
        Bound on the ILC input, |u⁺| <= input_max_m, in m.
    command_max_v : float or None
        Bound on the controller command (DAC volts), |v⁺| <= command_max_v, in V.
    current_max_a : float or None
        Bound on the coil current, |i⁺| <= current_max_a, in A.
    power_max_w : float or None
        Coil power rating P, in W: the current bound sqrt(P/R) (needs ``coil_resistance_ohm``).
    slew_max_m_per_s : float or None
        Slew bound of the ILC input, |u⁺(t+1) - u⁺(t)| <= slew_max_m_per_s/fs, in m/s.
    error_band_m : float or None
        Output band, |e⁺| <= error_band_m, in m.
    stroke_m : float or None
        Stage stroke, |r - e⁺| <= stroke_m, in m.
    coil_resistance_ohm : float or None
        Coil resistance R, in Ω (required with ``power_max_w``).
    margin : float
        Factor in (0, 1] on every limit, dimensionless (default 1.0).
    """

    input_max_m: float | None = None
    command_max_v: float | None = None
    current_max_a: float | None = None
    power_max_w: float | None = None
    slew_max_m_per_s: float | None = None
    error_band_m: float | None = None
    stroke_m: float | None = None
    coil_resistance_ohm: float | None = None
    margin: float = 1.0

    def __post_init__(self):
        for key in LIMIT_KEYS + ("coil_resistance_ohm",):
            v = getattr(self, key)
            if v is not None:
                ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v > 0
                require(ok, f"constraint {key} must be a positive finite number, got {v!r}")
        m = self.margin
        require(isinstance(m, (int, float)) and 0 < m <= 1, f"constraint margin must be in (0, 1], got {m!r}")
        require(self.power_max_w is None or self.coil_resistance_ohm is not None,
                "constraint power_max_w needs the coil resistance (coil_resistance_ohm) to bound the current")

    def _scaled(self, key: str) -> float | None:
        v = getattr(self, key)
        return None if v is None else float(v) * float(self.margin)

    def current_bound_a(self) -> float | None:
        """min(current_max_a, sqrt(power_max_w / R)) x margin [A], or None."""
        bounds = [v for v in (self.current_max_a,) if v is not None]
        if self.power_max_w is not None:
            bounds.append(math.sqrt(self.power_max_w / self.coil_resistance_ohm))
        return min(bounds) * self.margin if bounds else None

    def as_dict(self) -> dict:
        """The limits as a plain dict (None for unconstrained)."""
        return asdict(self)

    @property
    def needs_command(self) -> bool:
        return self.command_max_v is not None

    @property
    def needs_current(self) -> bool:
        return self.current_max_a is not None or self.power_max_w is not None


def constraints_from_system(system=None, margin: float = 1.0, **override) -> IlcConstraints:
    """The limits of a system file: DAC range and supply (as command volts), power, current, stroke.

    Voltage mode: command_max_v = min(DAC range, supply / amplifier gain); current mode: the DAC
    range.  ``override`` replaces any key (e.g. ``error_band_m``).

    Parameters
    ----------
    system : str or pathlib.Path or System, optional
        What :func:`nanopos.system.load_system` accepts; None (default) loads ``"single-axis"``.
        Its first axis's actuator gives the coil resistance [Ω].
    margin : float, optional
        Factor in (0, 1] on every limit (default 1.0).
    **override
        :class:`IlcConstraints` fields (SI units, as named) that replace the system's values.

    Returns
    -------
    IlcConstraints
        ``command_max_v`` [V], ``current_max_a`` [A], ``power_max_w`` [W], ``stroke_m`` [m] and
        ``coil_resistance_ohm`` [Ω] of the system (power and stroke None where the system has
        none), with ``override`` applied.
    """
    from nanopos.system import load_system

    s = load_system("single-axis" if system is None else system)
    el, lim = s.electronics, s.limits
    cmd = float(el["dac_range"])
    if s.amplifier_mode == "voltage" and lim.get("voltage"):
        cmd = min(cmd, float(lim["voltage"]) / abs(float(el["amplifier_gain"])))
    a = s.axes[0].actuator
    kw = dict(command_max_v=cmd, current_max_a=s.current_limit_a(), power_max_w=lim.get("power") or None,
              stroke_m=lim.get("stroke") or None, coil_resistance_ohm=float(a["resistance"]), margin=margin)
    kw.update(override)
    return IlcConstraints(**kw)


# ---------------------------------------------------------------------------- path models
def ss_response(sys, f_hz: np.ndarray, fs_hz: float) -> np.ndarray:
    """Frequency response of a discrete SISO state-space system at ``f_hz`` [Hz].

    Evaluated as C (zI - A)^-1 B + D by batched solves (accurate where the pole-zero form is not:
    closed loops with poles clustered near z = 1).

    Parameters
    ----------
    sys : control.StateSpace or control.TransferFunction
        Discrete SISO system (anything :func:`control.ss` accepts), sampled at ``fs_hz``.
    f_hz : ndarray
        Frequencies in Hz, any shape.
    fs_hz : float
        Sample rate of ``sys`` in Hz (z = exp(2πj f/fs)).

    Returns
    -------
    ndarray of complex
        The response at ``f_hz``, same shape (in the system's own units, output per input).
    """
    import control

    ss = control.ss(sys)
    A, B, C, D = (np.asarray(m, float) for m in (ss.A, ss.B, ss.C, ss.D))
    z = np.exp(2j * np.pi * np.asarray(f_hz, float) / fs_hz)
    if A.size == 0:
        return np.full(z.shape, D[0, 0], complex)
    M = z[:, None, None] * np.eye(A.shape[0]) - A
    X = np.linalg.solve(M, np.broadcast_to(B.astype(complex), (z.size,) + B.shape))
    return (C @ X)[:, 0, 0] + D[0, 0]


def _long_length(n: int) -> int:
    return int(max(8 * n, 1 << 16))


def lifted_operator(h: np.ndarray, n: int, periodic: bool, dense: bool | None = None):
    """Lifted N x N convolution by ``h``: lower-triangular Toeplitz (from rest) or circulant.

    Sparse banded CSC (``scipy.sparse``) unless ``dense`` (default: dense for N <= DENSE_MAX).
    Assembled in one vectorised step (no loop over samples or taps).

    Parameters
    ----------
    h : ndarray, shape (M,)
        Impulse response (the operator's first column); periodic: a tail beyond ``n`` is folded
        onto one period.
    n : int
        Trial length N in samples.
    periodic : bool
        True: circulant (periodic operation); False: lower-triangular Toeplitz (from rest).
    dense : bool or None, optional
        True: a dense array; False: sparse CSC; None (default): dense for N <= DENSE_MAX.

    Returns
    -------
    ndarray or scipy.sparse.csc_matrix, shape (N, N)
        The lifted operator.
    """
    h = np.asarray(h, float)
    m = min(h.size, n) if not periodic else h.size
    if periodic and h.size > n:           # fold the tail onto one period
        h = np.bincount(np.arange(h.size) % n, weights=h, minlength=n)
        m = n
    k, j = np.meshgrid(np.arange(m), np.arange(n), indexing="ij")
    rows = j + k
    data = np.broadcast_to(h[:m, None], rows.shape)
    keep = np.ones(rows.shape, bool) if periodic else rows < n
    rows = rows % n
    A = sp.csc_matrix((data[keep], (rows[keep], j[keep])), shape=(n, n))
    if dense is None:
        dense = n <= DENSE_MAX
    return A.toarray() if dense else A


@dataclass
class PathModel:
    """Linear models of the loop seen from the ILC input (and the reference), discrete, one axis.

    ``output``: ILC input -> measured output [m/m] (T); ``command``: ILC input -> controller
    command [V/m]; ``current``: ILC input -> coil current [A/m]; ``ref_command``/``ref_current``:
    reference -> command / current (through the pre-filter F), for :meth:`offsets`.

    Attributes
    ----------
    fs_hz : float
        Sample rate of the discrete paths, in Hz.
    output : control.StateSpace
        ILC input -> measured output T, in m/m.
    command : control.StateSpace or None
        ILC input -> controller command, in V/m (needed by command limits).
    current : control.StateSpace or None
        ILC input -> coil current, in A/m (needed by current and power limits).
    ref_command : control.StateSpace or None
        Reference -> controller command (through F), in V/m.
    ref_current : control.StateSpace or None
        Reference -> coil current (through F), in A/m.
    rel_tol : float
        Relative tolerance (default 1e-9); not read by this module.
    ss : tuple or None
        (A, B, C, D) of the closed loop, outputs [y, v, i] (position, command, current), used
        for long trials; None: the paths' own realisations.
    """

    fs_hz: float
    output: object
    command: object | None = None
    current: object | None = None
    ref_command: object | None = None
    ref_current: object | None = None
    rel_tol: float = 1e-9
    ss: tuple | None = None       # (A, B, C, D) of the closed loop, outputs [y, v, i] (long trials)
    _h: dict = field(default_factory=dict, repr=False)
    _f: dict = field(default_factory=dict, repr=False, compare=False)   # responses on rfft grids (name, m)
    _m: dict = field(default_factory=dict, repr=False, compare=False)   # modal forms for the QP (names)

    def freq(self, name: str, f_hz: np.ndarray) -> np.ndarray:
        """Frequency response of path ``name`` at ``f_hz`` [Hz].

        Parameters
        ----------
        name : str
            The path: ``"output"``, ``"command"``, ``"current"``, ``"ref_command"`` or
            ``"ref_current"``.
        f_hz : ndarray
            Frequencies in Hz, any shape.

        Returns
        -------
        ndarray of complex
            The response (m/m, V/m or A/m, by path), same shape as ``f_hz``.

        Raises
        ------
        NanoposError
            If the model has no such path.
        """
        sys = getattr(self, name)
        require(sys is not None, f"the path model has no {name} path (needed by the constraints)")
        return ss_response(sys, f_hz, self.fs_hz)

    def grid(self, name: str, m: int) -> np.ndarray:
        """Response of path ``name`` at the ``m``-point rfft bins (cached: a long trial's
        response costs tens of milliseconds and every update uses it several times).

        Parameters
        ----------
        name : str
            The path (as in :meth:`freq`).
        m : int
            FFT length in samples; the bins are ``numpy.fft.rfftfreq(m, 1/fs_hz)`` [Hz].

        Returns
        -------
        ndarray of complex, shape (m // 2 + 1,)
            The response at the bins.
        """
        key = (name, int(m))
        if key not in self._f:
            self._f[key] = self.freq(name, np.fft.rfftfreq(int(m), 1.0 / self.fs_hz))
        return self._f[key]

    def impulse(self, name: str, n: int, periodic: bool) -> np.ndarray:
        """First column of the lifted N x N operator of path ``name`` (cached).

        Periodic: the impulse response folded onto one period (inverse FFT of the response at
        the N bins); from rest: the first N samples of the impulse response (from a long FFT).

        Parameters
        ----------
        name : str
            The path (as in :meth:`freq`).
        n : int
            Trial length N in samples.
        periodic : bool
            True: folded onto one period; False: from rest.

        Returns
        -------
        ndarray, shape (N,)
            The impulse response samples (path units per input unit, e.g. m/m).
        """
        key = (name, n, periodic)
        if key not in self._h:
            m = n if periodic else _long_length(n)
            self._h[key] = np.fft.irfft(self.grid(name, m), n=m)[:n]
        return self._h[key]

    def apply(self, name: str, x: np.ndarray, periodic: bool) -> np.ndarray:
        """Path ``name`` applied to ``x``: periodic steady state by FFT, or from rest (long FFT).

        Parameters
        ----------
        name : str
            The path (as in :meth:`freq`).
        x : ndarray, shape (N,)
            The path's input: the ILC input [m] (or the reference [m] for the ``ref_`` paths).
        periodic : bool
            True: periodic steady state; False: from rest.

        Returns
        -------
        ndarray, shape (N,)
            The path's output: position [m], command [V] or current [A].
        """
        x = np.asarray(x, float)
        n = x.size
        m = n if periodic else _long_length(n)
        return np.fft.irfft(self.grid(name, m) * np.fft.rfft(x, n=m), n=m)[:n]

    def offsets(self, reference: np.ndarray, periodic: bool) -> dict:
        """Model command [V] and current [A] of a trial with zero ILC input, from the reference.

        Parameters
        ----------
        reference : ndarray, shape (N,)
            Reference y_d in m.
        periodic : bool
            True: periodic steady state; False: from rest.

        Returns
        -------
        dict
            ``"command_v"`` (N,) [V] where ``ref_command`` is set and ``"current_a"`` (N,) [A]
            where ``ref_current`` is set.
        """
        out = {}
        for key, name in (("command_v", "ref_command"), ("current_a", "ref_current")):
            if getattr(self, name) is not None:
                out[key] = self.apply(name, reference, periodic)
        return out


def _closed_loop_matrices(plant_sys, controller, fs_hz: float, loop_gain_factor: float):
    """(A, B, C, D) of the sampled loop from the ILC input w; outputs [y, v, i] (position, command,
    current): plant by ZOH (input 0, outputs 0 and 1), controller by Tustin, v = C(w - y)."""
    import control

    dt = 1.0 / float(fs_hz)
    P = control.sample_system(control.ss(plant_sys)[:, 0], dt, "zoh")
    K = control.sample_system(control.ss(loop_gain_factor * control.ss(controller)), dt, "tustin")
    Ap, Bp, Cp = (np.asarray(m, float) for m in (P.A, P.B, P.C))
    Ac, Bc, Cc, Dc = (np.asarray(m, float) for m in (K.A, K.B, K.C, K.D))
    require(np.allclose(np.asarray(P.D, float), 0), "the plant must be strictly proper (ZOH of a proper plant)")
    cy, ci = Cp[0:1], Cp[1:2]
    A = np.block([[Ap - Bp @ Dc @ cy, Bp @ Cc], [-Bc @ cy, Ac]])
    B = np.vstack([Bp @ Dc, Bc])
    nc = Ac.shape[0]
    C = np.vstack([np.hstack([cy, np.zeros((1, nc))]), np.hstack([-Dc @ cy, Cc]),
                   np.hstack([ci, np.zeros((1, nc))])])
    D = np.array([0.0, float(Dc[0, 0]), 0.0])
    require(np.max(np.abs(np.linalg.eigvals(A))) < 1, "the sampled closed loop is unstable")
    return _balanced(A, B, C, D)


def _balanced(A, B, C, D):
    """Diagonal state scaling to unit controllability-Gramian diagonal (states of one size:
    the raw plant/controller states span 20 decades, which the QP solver cannot scale)."""
    from scipy.linalg import solve_discrete_lyapunov

    import warnings

    with warnings.catch_warnings():
        # poles near z = 1 make scipy perturb the bilinear-mapped equation and warn; the Gramian
        # only sets a diagonal scaling here, which a perturbed solution serves as well
        warnings.filterwarnings("ignore", message="Input \"a\" has an eigenvalue pair", category=RuntimeWarning)
        w = np.sqrt(np.maximum(np.diag(solve_discrete_lyapunov(A, B @ B.T)), 0.0))
    d = np.where(w > 1e-300, w, 1.0)
    return A * (1 / d)[:, None] * d[None, :], B / d[:, None], C * d[None, :], D


def paths_from_plant(plant_sys, controller, prefilter, fs_hz: float, loop_gain_factor: float = 1.0) -> PathModel:
    """A :class:`PathModel` of a loop: plant (continuous, outputs [x, i, ...], input 0 the command),
    controller and optional pre-filter (continuous; ZOH for the plant, Tustin for the others).

    Parameters
    ----------
    plant_sys : control.StateSpace
        Continuous plant, input 0 the command [V], outputs 0 and 1 the position [m] and the coil
        current [A] (must be strictly proper).
    controller : control.StateSpace or control.TransferFunction
        Continuous feedback controller C (error [m] -> command [V]).
    prefilter : control.StateSpace or control.TransferFunction or None
        Continuous reference pre-filter F; None: none.
    fs_hz : float
        Sample rate in Hz.
    loop_gain_factor : float, optional
        Factor on the controller (default 1.0).

    Returns
    -------
    PathModel
        The paths of the sampled loop, with ``ss`` set.

    Raises
    ------
    NanoposError
        If the plant is not strictly proper or the sampled closed loop is unstable.
    """
    import control

    dt = 1.0 / float(fs_hz)
    A, B, C, D = _closed_loop_matrices(plant_sys, controller, fs_hz, loop_gain_factor)
    paths = [control.ss(A, B, C[j:j + 1], D[j:j + 1].reshape(1, 1), dt) for j in range(3)]
    F = None if prefilter is None else control.sample_system(control.ss(prefilter), dt, "tustin")
    ref = (lambda x: x) if F is None else (lambda x: x * F)
    return PathModel(float(fs_hz), paths[0], paths[1], paths[2], ref(paths[1]), ref(paths[2]), ss=(A, B, C, D))


def system_paths(system=None, loop_gain_factor: float = 1.0) -> PathModel:
    """The :class:`PathModel` of a system's first axis (its plant model, controller and F).

    Parameters
    ----------
    system : str or pathlib.Path or System, optional
        What :func:`nanopos.system.load_system` accepts; None (default) loads ``"single-axis"``.
    loop_gain_factor : float, optional
        Factor on the controller (default 1.0).

    Returns
    -------
    PathModel
        As :func:`paths_from_plant`, at the system's sample rate.
    """
    from nanopos.plant import compose
    from nanopos.system import load_system

    s = load_system("single-axis" if system is None else system)
    pm = compose.plant_model(s)
    ff = compose.feedforward(s, 0)
    return paths_from_plant(pm.sys, compose.controller(s, 0), ff, s.rate_hz, loop_gain_factor)


# ---------------------------------------------------------------------------- the QP
@dataclass
class StepResult:
    """One constrained update: u_next [m], active limits, solver status, time and accuracy.

    ``violation`` maps each limit family to its worst excess over the limit, relative to the
    limit (<= 0: inside; checked on the exact path responses, nothing clipped); ``iterations``
    the interior-point iterations (the working-set rounds of ``method="dense"``; 0 where the
    unconstrained optimum was feasible); ``gap`` the relative duality gap that certifies u_next
    (J(u_next) - J* <= gap·J(u_next); 0 where the unconstrained optimum was feasible, NaN for the
    dense solver, whose working-set solve is exact).

    Attributes
    ----------
    u_next : ndarray, shape (N,)
        The next ILC input u⁺ in m.
    active : dict
        Limit family name -> bool, True where its worst excess is above -``tol`` (active).
    status : str
        How the QP was solved.
    solve_s : float
        Wall-clock time of the update in s.
    predicted_error : ndarray, shape (N,)
        The model's error e⁺ = e_k - G (u⁺ - u_k) in m.
    violation : dict
        Limit family name -> worst relative excess over its limit (dimensionless).
    iterations : int
        Solver iterations (see above).
    gap : float
        Relative duality gap (see above).
    """

    u_next: np.ndarray
    active: dict
    status: str
    solve_s: float
    predicted_error: np.ndarray
    violation: dict = field(default_factory=dict)
    iterations: int = 0
    gap: float = 0.0

    @property
    def any_active(self) -> bool:
        return any(self.active.values())


@dataclass
class _Family:
    """One block of rows A_j u of the QP: a circulant operator as its rfft multiplier (None: I),
    physical bounds [lo, hi] (length of the solve grid), the limit value ``b`` (None: cost only),
    and for the output block the quadratic cost target c (weight w per sample)."""

    name: str
    mult: np.ndarray | None
    lo: np.ndarray
    hi: np.ndarray
    b: float | None
    target: np.ndarray | None = None
    weight: np.ndarray | None = None


def _families(paths, lim: IlcConstraints, ctx: dict, n: int, n_p: int, names, periodic: bool = True) -> list:
    """The QP's row blocks: bounds [physical units] on N samples (``n_p`` = N; kept for padded grids)."""
    f = np.fft.rfftfreq(n_p, 1.0 / paths.fs_hz)
    inf = np.full(n_p, np.inf)

    def pad(x, fill):
        return np.concatenate([x, np.full(n_p - n, fill)])

    fams = [_Family("output", paths.grid("output", n_p), -inf, inf.copy(), None, pad(ctx["c"], 0.0),
                    pad(np.ones(n), 0.0))]
    o = fams[0]
    if lim.error_band_m is not None:                  # e⁺ = c - G u within ±band
        b = lim._scaled("error_band_m")
        o.lo, o.hi, o.b = pad(ctx["c"] - b, -np.inf), pad(ctx["c"] + b, np.inf), b
    if lim.stroke_m is not None:                      # y⁺ = r - c + G u within ±stroke
        require(ctx["reference"] is not None, "the stroke constraint needs the reference")
        b, r, c = lim._scaled("stroke_m"), ctx["reference"], ctx["c"]
        o.lo = np.maximum(o.lo, pad(-b - r + c, -np.inf))
        o.hi = np.minimum(o.hi, pad(b - r + c, np.inf))
        o.b = b if o.b is None else min(o.b, b)
    if lim.input_max_m is not None:
        b = lim._scaled("input_max_m")
        bb = np.inf if b is None else b
        fams.append(_Family("input", None, pad(np.full(n, -bb), 0.0), pad(np.full(n, bb), 0.0), b))
    if lim.slew_max_m_per_s is not None:              # u(t+1) - u(t), circular on the grid
        b = lim._scaled("slew_max_m_per_s") / paths.fs_hz
        m = n if periodic else n - 1
        lo, hi = np.full(n_p, -np.inf), np.full(n_p, np.inf)
        lo[:m], hi[:m] = -b, b
        fams.append(_Family("slew", np.exp(2j * np.pi * np.arange(f.size) / n_p) - 1.0, lo, hi, b))
    for name, b in (("command", lim._scaled("command_max_v")), ("current", lim.current_bound_a())):
        if b is not None and name in names:           # v⁺ = base + M u
            base = ctx[name]
            fams.append(_Family(name, paths.grid(name, n_p), pad(-b - base, -np.inf), pad(b - base, np.inf), b))
    return fams


def _post_check(paths, fams, u, periodic, ctx) -> dict:
    """Worst excess of each bounded family over its limit [relative to the limit], exact paths."""
    out = {}
    n = u.size
    for fam in fams:
        if fam.b is None:
            continue
        if fam.name == "input":
            val = u
        elif fam.name == "slew":
            val = np.diff(np.append(u, u[0])) if periodic else np.diff(u)
        else:
            val = paths.apply(fam.name, u, periodic)
        m = val.size
        lo, hi = fam.lo[:m], fam.hi[:m]
        out[fam.name] = float(np.max(np.maximum(val - hi, lo - val))) / fam.b
    return out


def _step_context(u_k, e_k, paths, limits, periodic, reference, command_v, current_a):
    """Offsets of the incremental form: c = e_k + G u_k and command/current bases v_k - M u_k."""
    ctx = {"u_k": u_k, "reference": reference, "c": e_k + paths.apply("output", u_k, periodic)}
    names, model = ["output"], None
    for name, needed, measured in (("command", limits.needs_command, command_v),
                                   ("current", limits.needs_current, current_a)):
        if not needed:
            continue
        names.append(name)
        if measured is None:
            require(reference is not None, f"the {name} limit needs the measured {name} or the reference")
            model = paths.offsets(reference, periodic) if model is None else model
            measured = model["command_v" if name == "command" else "current_a"] + paths.apply(name, u_k, periodic)
        measured = np.asarray(measured, float).ravel()
        require(measured.size == u_k.size, f"the measured {name} must have the trial's length {u_k.size}")
        ctx[name] = measured - paths.apply(name, u_k, periodic)
    return ctx, names


def _impulse_rows(h: np.ndarray, t: np.ndarray, n: int, periodic: bool) -> np.ndarray:
    """Rows ``t`` (k x N) of the lifted operator with impulse response ``h`` (circulant or Toeplitz)."""
    lag = t[:, None] - np.arange(n)[None, :]
    if periodic:
        return h[lag % n]
    return np.where(lag >= 0, h[np.clip(lag, 0, n - 1)], 0.0)


class _Qp:
    """The dense solver (``method="dense"``, and where the modal form is inaccurate): min ½uᵀHu + gᵀu,
    H = qGᵀG + (r+s)I, with the row families of the limits (see _families).

    Periodic: H is circulant and solved by FFT; from rest: dense Toeplitz, Cholesky (N <= DENSE_MAX).
    """

    def __init__(self, paths, fams, ctx, n, periodic, q, r, s_):
        self.paths, self.fams, self.n, self.periodic = paths, fams, n, periodic
        self.h = {f.name: paths.impulse(f.name, n, periodic) for f in fams if f.name not in ("input", "slew")}
        self.q, self.rs = q, r + s_
        if periodic:
            self.Hf = q * np.abs(paths.grid("output", n)) ** 2 + r + s_
        else:
            from scipy.linalg import cho_factor

            require(n <= DENSE_MAX, f"the dense constrained-ILC solver handles trials from rest up to N = "
                    f"{DENSE_MAX} samples (got {n}); use method='auto' (the structured solver)")
            G = lifted_operator(self.h["output"], n, False, True)
            self.chol = cho_factor(q * G.T @ G + (r + s_) * np.eye(n))
        self.rhs = q * self._adjoint_output(ctx["c"]) + s_ * ctx["u_k"]

    def _adjoint_output(self, x):
        hf = np.fft.rfft(self.h["output"], n=self.n) if self.periodic else None
        if self.periodic:
            return np.fft.irfft(np.conj(hf) * np.fft.rfft(x), n=self.n)
        return lifted_operator(self.h["output"], self.n, False, True).T @ x

    def solve(self, b: np.ndarray) -> np.ndarray:
        """H⁻¹ b for b of shape (N,) or (N, k)."""
        if self.periodic:
            B = np.fft.rfft(b, axis=0)
            return np.fft.irfft(B / (self.Hf[:, None] if b.ndim == 2 else self.Hf), n=self.n, axis=0)
        from scipy.linalg import cho_solve

        return cho_solve(self.chol, b)

    def rows(self, fam, t: np.ndarray) -> np.ndarray:
        """Rows ``t`` of family ``fam`` as a dense k x N matrix."""
        n = self.n
        if fam.name == "input":
            out = np.zeros((t.size, n))
            out[np.arange(t.size), t] = 1.0
            return out
        if fam.name == "slew":
            out = np.zeros((t.size, n))
            out[np.arange(t.size), (t + 1) % n] = 1.0
            out[np.arange(t.size), t] = -1.0
            return out
        return _impulse_rows(self.h[fam.name], t, n, self.periodic)

    def values(self, fam, u):
        if fam.name == "input":
            return u
        if fam.name == "slew":
            return np.diff(np.append(u, u[0])) if self.periodic else np.diff(u)
        return self.paths.apply(fam.name, u, self.periodic)


def _working_set_solve(qp: _Qp, u_free, tol: float, max_rounds: int = 60, max_rows: int = 4000):
    """Exact QP solution by constraint generation: add the violated rows, solve the equality-free
    dual on the working set (a bound-constrained QP, as non-negative least squares), repeat.

    Returns (u, rounds, rows in the working set).  Each round's dual is exact (``scipy.optimize.nnls``,
    an active-set method), so the loop stops when no row exceeds its limit by ``tol``/100.
    """
    from scipy.linalg import cholesky, solve_triangular
    from scipy.optimize import nnls

    work = {f.name: (np.zeros(0, int), np.zeros(0)) for f in qp.fams}       # rows, side (+1 hi, -1 lo)
    u = u_free
    for rounds in range(1, max_rounds + 1):
        added = 0
        for f in qp.fams:
            if f.b is None:
                continue
            val = qp.values(f, u)
            m = val.size
            over, under = val - f.hi[:m], f.lo[:m] - val
            lim_ = 1e-2 * tol * f.b                   # keys 2t (+1: upper side) and 2t+1 (lower side)
            bad = np.concatenate([2 * np.flatnonzero(over > lim_), 2 * np.flatnonzero(under > lim_) + 1])
            t0, s0 = work[f.name]
            new = np.setdiff1d(bad, 2 * t0 + (s0 < 0))
            if new.size:
                work[f.name] = (np.concatenate([t0, new // 2]), np.concatenate([s0, np.where(new % 2, -1.0, 1.0)]))
                added += new.size
        if not added:
            return u, rounds, sum(v[0].size for v in work.values())
        A, b = [], []
        for f in qp.fams:
            t, side = work[f.name]
            if t.size:
                rows = qp.rows(f, t) * side[:, None]
                A.append(rows)
                b.append(np.where(side > 0, f.hi[t], -f.lo[t]))
        A, b = np.vstack(A), np.concatenate(b)
        require(A.shape[0] <= max_rows, f"constrained ILC: more than {max_rows} limit rows active; the limits "
                "may be infeasible for this trial")
        nr = np.linalg.norm(A, axis=1)
        A, b = A / nr[:, None], b / nr
        HiAt = qp.solve(A.T)
        S = A @ HiAt
        S = 0.5 * (S + S.T) + 1e-12 * np.trace(S) / S.shape[0] * np.eye(S.shape[0])
        L = cholesky(S, lower=True)
        d = A @ u_free - b
        lam, _ = nnls(L.T, solve_triangular(L, d, lower=True), maxiter=50 * S.shape[0])
        u = u_free - HiAt @ lam
    raise NanoposError(f"constrained ILC: no feasible solution within {max_rounds} working-set rounds; the limits "
                       "may be infeasible for this trial")


# ---------------------------------------------------------------------------- structured solver
# The QP in the closed loop's modal coordinates: x_{t+1} = diag(lam) x_t + 1 u_t, path k's output
# Re(ct_k . x_t) + d_k u_t (a partial-fraction form of each path; B scaled to ones).  Every
# operator below costs O(N n) and the Newton systems of the interior-point method are LQ problems,
# solved by a Riccati recursion in O(N n^2) (the diagonal dynamics make the congruence
# diag(lam)^H P diag(lam) elementwise).  Periodic trials: the Riccati, costate and state recursions
# are run round the period until they repeat (their contraction per period is the closed loop's).

@njit(cache=True, fastmath=True, nogil=True)
def _ric_kernel(lam, ct, d, w, rho, ws, ip, P, t_end, count, kt_out, g_out, store):   # pragma: no cover
    """Backward Riccati of min 1/2 sum_t [sum_k w[k,t] (ct_k.x_t + d_k u_t)^2 + rho_t u_t^2
    + ws_t (u_t - u_{t-1})^2]: ``count`` steps down from phase ``t_end`` (mod N), P (Hermitian, in
    place) the value function's Hessian.  Stores k~_t = S_t + diag(conj lam) P 1 and g_t (u = kappa -
    Re(k~^H x)/g).  ``ip``: index of the mode holding u_{t-1} (-1: no slew weight)."""
    n = lam.size
    N = w.shape[1]
    nk = ct.shape[0]
    L = np.empty((n, n), np.complex128)
    for i in range(n):
        for j in range(n):
            L[i, j] = np.conj(lam[i]) * lam[j]
    O = np.empty((nk, n, n), np.complex128)
    for k in range(nk):
        for i in range(n):
            for j in range(n):
                O[k, i, j] = np.conj(ct[k, i]) * ct[k, j]
    rs = np.empty(n, np.complex128)
    kt = np.empty(n, np.complex128)
    wk = np.empty(nk)
    t = t_end
    for _ in range(count):
        t -= 1
        if t < 0:
            t += N
        gg = rho[t]
        for i in range(n):
            acc = 0j
            for j in range(n):
                acc += P[i, j]
            rs[i] = acc
            gg += acc.real
        for i in range(n):
            kt[i] = np.conj(lam[i]) * rs[i]
        for k in range(nk):
            wk[k] = w[k, t]
            wd = wk[k] * d[k]
            if wd != 0.0:
                gg += wd * d[k]
                for i in range(n):
                    kt[i] += wd * np.conj(ct[k, i])
        wsl = 0.0
        if ip >= 0:
            wsl = ws[t]
            gg += wsl
            kt[ip] -= wsl
        ig = 1.0 / gg
        for i in range(n):
            ki = kt[i] * ig
            for j in range(i, n):
                acc = P[i, j] * L[i, j] - ki * np.conj(kt[j])
                for k in range(nk):
                    acc += wk[k] * O[k, i, j]
                P[i, j] = acc
        if ip >= 0:
            P[ip, ip] += wsl
        for i in range(n):
            P[i, i] = P[i, i].real
            for j in range(i + 1, n):
                P[j, i] = np.conj(P[i, j])
        if store:
            for i in range(n):
                kt_out[t, i] = kt[i]
            g_out[t] = gg
    return P


@njit(cache=True, fastmath=True, nogil=True)
def _lq_back_kernel(lam, kt, g, r, p, count, kap):   # pragma: no cover
    """Costate recursion of the LQ solve for the input-space right-hand side r, ``count`` steps
    down from phase N (mod N); p in place; kappa_t = (r_t + Re sum p)/g_t."""
    n = lam.size
    N = r.size
    t = N
    for _ in range(count):
        t -= 1
        if t < 0:
            t += N
        acc = r[t]
        for i in range(n):
            acc += p[i].real
        kk = acc / g[t]
        kap[t] = kk
        for i in range(n):
            p[i] = np.conj(lam[i]) * p[i] - kk * kt[t, i]
    return p


@njit(cache=True, fastmath=True, nogil=True)
def _lq_fwd_kernel(lam, kt, g, kap, x, u):   # pragma: no cover
    """Forward pass of the LQ solve over one period from state x (in place): u_t = kappa_t - Re(k~^H x)/g."""
    n = lam.size
    for t in range(kap.size):
        acc = 0.0
        for i in range(n):
            acc += (np.conj(kt[t, i]) * x[i]).real
        ut = kap[t] - acc / g[t]
        u[t] = ut
        for i in range(n):
            x[i] = lam[i] * x[i] + ut
    return x


@njit(cache=True, fastmath=True, nogil=True)
def _sim_kernel(lam, ct, d, u, x, out, write):   # pragma: no cover
    """Outputs Re(ct_k.x_t) + d_k u_t of the modal system from state x (in place; final state returned)."""
    n = lam.size
    nk = ct.shape[0]
    for t in range(u.size):
        ut = u[t]
        if write:
            for k in range(nk):
                acc = 0.0
                for i in range(n):
                    acc += (ct[k, i] * x[i]).real
                out[k, t] = acc + d[k] * ut
        for i in range(n):
            x[i] = lam[i] * x[i] + ut
    return x


@njit(cache=True, fastmath=True, nogil=True)
def _adj_kernel(lam, ct, d, w, out):   # pragma: no cover
    """Adjoint from rest: out_tau = sum_k d_k w_k,tau + Re sum_i a_i,tau, a_tau = om_{tau+1} + lam a_{tau+1},
    om_t = sum_k ct_k w_k,t.  Returns sum_t lam^t om_t (for the periodic wrap)."""
    n = lam.size
    nk = ct.shape[0]
    N = w.shape[1]
    a = np.zeros(n, np.complex128)
    for tau in range(N - 1, -1, -1):
        acc = 0.0
        for i in range(n):
            acc += a[i].real
        for k in range(nk):
            acc += d[k] * w[k, tau]
        out[tau] = acc
        for i in range(n):
            om = 0j
            for k in range(nk):
                om += ct[k, i] * w[k, tau]
            a[i] = om + lam[i] * a[i]
    return a


@njit(cache=True, fastmath=True, nogil=True)
def _wrap_kernel(lam, c, out):   # pragma: no cover
    """out_tau += Re sum_i lam_i^(N-1-tau) c_i (the periodic part of the adjoint)."""
    v = c.copy()
    floor = 0.0
    for i in range(v.size):
        floor = max(floor, abs(v[i]))
    floor *= 1e-18                      # stop where the wrapped term no longer changes the result
    for tau in range(out.size - 1, -1, -1):
        acc = 0.0
        big = 0.0
        for i in range(v.size):
            acc += v[i].real
            vi = v[i] * lam[i]
            av = abs(vi)
            if av <= floor:             # flushed: denormals would cost 100x per multiply
                vi = 0j
                av = 0.0
            v[i] = vi
            big = max(big, av)
        out[tau] += acc
        if big <= floor:
            break


GAP_TOL = 1e-12            # relative duality gap at which the interior point stops (optimal)
GAP_ACCEPT = 1e-6          # ... and the gap accepted where floating point stops it earlier
MODAL_PATHS = ("output", "command", "current")
MODAL_REL_TOL = 1e-9        # modal form vs the path responses, relative to each path's peak gain


def _realisations(paths: PathModel, names) -> list:
    """[(A, B, C rows, D)] blocks realising the paths ``names`` (one block: the loop's state space)."""
    if paths.ss is not None:
        A, B, C, D = (np.asarray(m, float) for m in paths.ss)
        idx = [MODAL_PATHS.index(nm) for nm in names]
        return [(A, B.reshape(-1), C[idx], np.asarray(D, float).reshape(-1)[idx])]
    import control

    out = []
    for nm in names:
        ss = control.ss(getattr(paths, nm))
        A, B, C, D = (np.asarray(m, float) for m in (ss.A, ss.B, ss.C, ss.D))
        out.append((A, B.reshape(-1), C.reshape(1, -1), D.reshape(-1)[:1]))
    return out


class _Modal:
    """Paths ``names`` (output first) in modal coordinates (``lam``, rows ``ct``, feedthrough ``d``).

    ``ok`` is False when the partial-fraction form misses the path responses by more than
    MODAL_REL_TOL (defective or nearly defective dynamics): the dense solver is used then.
    """

    def __init__(self, paths: PathModel, names):
        self.names = tuple(names)
        nk = len(self.names)
        lams, cts = [], []
        d = np.zeros(nk)
        blocks = _realisations(paths, self.names)
        for b, (A, B, C, D) in enumerate(blocks):
            rows = range(nk) if len(blocks) == 1 else [b]
            if A.size:
                lam, V = np.linalg.eig(A)
                try:
                    bt = np.linalg.solve(V, B.astype(complex))
                except np.linalg.LinAlgError:          # defective: the check below fails it
                    bt = np.zeros(lam.size, complex)
                keep = np.abs(bt) > 0
                ct = np.zeros((nk, int(keep.sum())), complex)
                ct[list(rows)] = (C @ (V[:, keep] * bt[keep][None, :]))
                lams.append(lam[keep])
                cts.append(ct)
            d[list(rows)] = D
        self.lam = np.concatenate(lams) if lams else np.zeros(0, complex)
        self.ct = np.ascontiguousarray(np.hstack(cts)) if cts else np.zeros((nk, 0), complex)
        self.d = d
        f = np.concatenate([np.linspace(0.0, 0.5, 257), np.logspace(-6, np.log10(0.5), 64)]) * paths.fs_hz
        z = np.exp(2j * np.pi * f / paths.fs_hz)
        self.err = 0.0
        with np.errstate(all="ignore"):
            for k, nm in enumerate(self.names):
                H = paths.freq(nm, f)
                Hm = (self.ct[k][None, :] / (z[:, None] - self.lam[None, :])).sum(axis=1) + self.d[k]
                self.err = max(self.err, float(np.max(np.abs(Hm - H)) / max(np.max(np.abs(H)), 1e-300)))
        self.ok = bool(np.isfinite(self.err) and self.err <= MODAL_REL_TOL and np.all(np.abs(self.lam) < 1))

    def apply(self, u: np.ndarray, periodic: bool) -> np.ndarray:
        """Outputs (len(names), N) of input ``u``: periodic steady state or from rest (exact)."""
        n = u.size
        x = np.zeros(self.lam.size, complex)
        out = np.empty((len(self.names), n))
        if periodic:
            x = _sim_kernel(self.lam, self.ct, self.d, u, x, out, False) / (1.0 - self.lam ** n)
        _sim_kernel(self.lam, self.ct, self.d, u, x, out, True)
        return out

    def adjoint(self, w: np.ndarray, periodic: bool) -> np.ndarray:
        """sum_k F_k^T w_k (w: (len(names), N)), with F_k the lifted path k."""
        n = w.shape[1]
        out = np.empty(n)
        s = _adj_kernel(self.lam, self.ct, self.d, w, out)
        if periodic:
            _wrap_kernel(self.lam, s / (1.0 - self.lam ** n), out)
        return out


def _modal(paths: PathModel, names) -> _Modal:
    key = tuple(names)
    if key not in paths._m:
        paths._m[key] = _Modal(paths, key)
    return paths._m[key]


class _Lq:
    """Solves (sum_k F_k^T diag(w_k) F_k + diag(rho) + D^T diag(ws) D) u = r: an LQ problem on the
    modal system (plus a mode holding u_{t-1} for the slew difference D), by Riccati recursion.

    From rest: one backward (Riccati, costate) and one forward pass, exact.  Periodic: the Riccati
    recursion runs round the period from P = 0 (WARMUP steps, then stored passes until it repeats
    to TOL_P or PASSES_P periods); whatever it missed, the solve makes up exactly: with P^ the
    terminal and P_0 the initial Hessian of the stored pass, the cyclic optimum is the fixed point
    of (p_N, x_0) -> (p_0 + (P^ - P_0) x_N, x_N) (costate continuity and x_N = x_0), an affine map
    iterated with Anderson acceleration (for an affine map: GMRES) to TOL.  Slow closed-loop modes
    (the LQ poles move towards zeros near z = 1) would otherwise need ~1e5 steps round the period.
    """

    WARMUP = 8192           # Riccati steps run before the stored period (periodic)
    PASSES_P = 16384        # ... and at most this many steps of stored passes
    TOL_P = 1e-10           # the periodic Riccati repeats to this (relative)
    TOL = 1e-13             # the periodic costate and state repeat to this (relative)
    ITER = 40               # fixed-point iterations at most (each one backward and one forward pass)

    def __init__(self, ms: _Modal, n: int, periodic: bool, slew: bool):
        self.n, self.periodic = n, periodic
        self.lam = np.append(ms.lam, 0.0) if slew else ms.lam.copy()
        self.ct = np.ascontiguousarray(np.hstack([ms.ct, np.zeros((ms.ct.shape[0], 1))]) if slew else ms.ct)
        self.d = ms.d
        self.ip = ms.lam.size if slew else -1
        m = self.lam.size
        self.kt = np.zeros((n, m), complex)
        self.g = np.zeros(n)
        self.dP = np.zeros((m, m), complex)          # P^ - P_0 of the stored pass
        self.repeats = False

    def factor(self, w, rho, ws) -> None:
        m, n = self.lam.size, self.n
        P = np.zeros((m, m), complex)
        args = (self.lam, self.ct, self.d, np.ascontiguousarray(w), rho, ws, self.ip)
        if not self.periodic:
            _ric_kernel(*args, P, n, n, self.kt, self.g, True)
            return
        _ric_kernel(*args, P, self.WARMUP % n, self.WARMUP, self.kt, self.g, False)      # ends at phase 0
        for _ in range(max(1, -(-self.PASSES_P // n))):
            P0 = P.copy()
            _ric_kernel(*args, P, n, n, self.kt, self.g, True)
            self.dP = P0 - P
            self.repeats = bool(np.max(np.abs(self.dP)) <= self.TOL_P * np.max(np.abs(P)))
            if self.repeats:
                return

    def solve(self, r: np.ndarray) -> np.ndarray:
        m, n = self.lam.size, self.n
        kap, u = np.zeros(n), np.zeros(n)
        if not self.periodic:
            _lq_back_kernel(self.lam, self.kt, self.g, r, np.zeros(m, complex), n, kap)
            _lq_fwd_kernel(self.lam, self.kt, self.g, kap, np.zeros(m, complex), u)
            return u

        def repeat(run) -> bool:                    # run round the period until the boundary repeats
            z = np.zeros(m, complex)
            for _ in range(self.ITER):
                z0 = z.copy()
                run(z)
                if np.max(np.abs(z - z0)) <= self.TOL * max(np.max(np.abs(z)), 1e-300):
                    return True
            return False

        # P^ = P_0: the costate, then the state; otherwise (or where one does not repeat within ITER
        # periods) the coupled fixed point below
        if (self.repeats and repeat(lambda z: _lq_back_kernel(self.lam, self.kt, self.g, r, z, n, kap))
                and repeat(lambda z: _lq_fwd_kernel(self.lam, self.kt, self.g, kap, z, u))):
            return u

        def T(z):                                   # z = [p_N, x_0] as reals
            c = z[:2 * m].view(complex).copy(), z[2 * m:].view(complex).copy()
            p0 = _lq_back_kernel(self.lam, self.kt, self.g, r, c[0], n, kap)
            xN = _lq_fwd_kernel(self.lam, self.kt, self.g, kap, c[1], u)
            return np.concatenate([(p0 + self.dP @ xN).view(float), xN.view(float)])

        x = np.zeros(4 * m)
        X, G, hist = [], [], []
        for _ in range(self.ITER):
            gx = T(x)
            f = gx - x
            h = 2 * m                              # each half (costate, state) to TOL of itself
            e = max(np.max(np.abs(f[:h])) / max(np.max(np.abs(gx[:h])), 1e-300),
                    np.max(np.abs(f[h:])) / max(np.max(np.abs(gx[h:])), 1e-300))
            hist.append(e)
            if e <= self.TOL or (min(hist) < 1e-9 and len(hist) > 8 and min(hist[-6:]) > 0.1 * min(hist[:-6])):
                break                              # repeats, or at its floating-point floor
            X.append(x)
            G.append(gx)
            if len(X) == 1:
                x = gx
                continue
            F = np.array([g_ - x_ for g_, x_ in zip(G, X)]).T         # Anderson (type II), full memory
            dF, dG = np.diff(F, axis=1), np.diff(np.array(G).T, axis=1)
            gam = np.linalg.lstsq(dF, F[:, -1], rcond=None)[0]
            x = G[-1] - dG @ gam
        return u


class _Rows:
    """The bounded limit rows of the QP, stacked and scaled: a = (us/b) F x for x = u/us, each row
    bounded by [lo, hi]/b (one-sided or two-sided; ``ml``/``mh`` mark the finite sides)."""

    def __init__(self, fams, ms: _Modal, us: float, n: int, periodic: bool):
        self.ms, self.n, self.periodic = ms, n, periodic
        self.blocks, lo, hi = [], [], []
        for f in fams:
            if f.b is None:
                continue
            k = ms.names.index(f.name) if f.name in MODAL_PATHS else -1
            self.blocks.append((f.name, k, us / f.b, slice(len(self.blocks) * n, (len(self.blocks) + 1) * n)))
            lo.append(f.lo[:n] / f.b)
            hi.append(f.hi[:n] / f.b)
        lo, hi = (np.concatenate(v) if v else np.zeros(0) for v in (lo, hi))
        self.ml, self.mh = np.isfinite(lo), np.isfinite(hi)
        self.lo, self.hi = np.where(self.ml, lo, 0.0), np.where(self.mh, hi, 0.0)
        self.m = int(self.ml.sum() + self.mh.sum())

    def values(self, x: np.ndarray, Y: np.ndarray) -> np.ndarray:
        """Row values of x, given the modal outputs Y of x."""
        out = np.empty(len(self.blocks) * self.n)
        for name, k, alpha, sl in self.blocks:
            if k >= 0:
                v = Y[k]
            elif name == "input":
                v = x
            else:
                v = np.roll(x, -1) - x if self.periodic else np.append(np.diff(x), 0.0)
            out[sl] = alpha * v
        return out

    def adjoint(self, lam: np.ndarray, wy: np.ndarray | None = None) -> np.ndarray:
        """F^T lam (+ G^T wy on the output path)."""
        W = np.zeros((len(self.ms.names), self.n))
        extra = np.zeros(self.n)
        if wy is not None:
            W[0] += wy
        for name, k, alpha, sl in self.blocks:
            v = alpha * lam[sl]
            if k >= 0:
                W[k] += v
            elif name == "input":
                extra += v
            elif self.periodic:
                extra += np.roll(v, 1) - v
            else:
                v[-1] = 0.0
                extra[1:] += v[:-1]
                extra -= v
        return self.ms.adjoint(W, self.periodic) + extra

    def newton_weights(self, D: np.ndarray, q: float, rs: float):
        """LQ weights of H + F^T diag(D) F: (w on the modal paths, rho on u_t, ws on u_t - u_{t-1})."""
        w = np.zeros((len(self.ms.names), self.n))
        w[0] += q
        rho, ws = np.full(self.n, rs), np.zeros(self.n)
        for name, k, alpha, sl in self.blocks:
            v = alpha ** 2 * D[sl]
            if k >= 0:
                w[k] += v
            elif name == "input":
                rho += v
            elif self.periodic:
                ws += np.roll(v, 1)
            else:
                ws[1:] += v[:-1]
        return w, rho, ws


def _dot(a: np.ndarray, b: np.ndarray) -> float:
    """a.b without BLAS (whose threads would make the solver use more than one core)."""
    return float(np.multiply(a, b).sum())


def _max_step(v: np.ndarray, dv: np.ndarray) -> float:
    neg = dv < 0
    return float(np.min(-v[neg] / dv[neg])) if np.any(neg) else np.inf


class _Hinv:
    """H^-1 = (q G^T G + (r+s) I)^-1: FFT (periodic) or one Riccati factorisation (from rest)."""

    def __init__(self, paths, ms: _Modal, n: int, periodic: bool, q: float, rs: float):
        self.n, self.periodic = n, periodic
        if periodic:
            self.Hf = q * np.abs(paths.grid("output", n)) ** 2 + rs
        else:
            self.lq = _Lq(ms, n, False, False)
            w = np.zeros((len(ms.names), n))
            w[0] = q
            self.lq.factor(w, np.full(n, rs), np.zeros(n))

    def __call__(self, b: np.ndarray) -> np.ndarray:
        if self.periodic:
            return np.fft.irfft(np.fft.rfft(b) / self.Hf, n=self.n)
        return self.lq.solve(b)


def _interior_point(ms: _Modal, hinv: _Hinv, fams, ctx, n, periodic, q, r, s_, u_free, eps: float = 1e-10,
                    max_iter: int = 80):
    """The QP by a primal-dual interior-point method (Mehrotra predictor-corrector).

    Variables x = u/us; rows a = F x with a slack and a multiplier per finite side.  Each iteration
    factors the Newton matrix H + F^T D F once (:class:`_Lq`) and solves it twice.  Starting point
    as CVXOPT's ``coneqp``.  Where the primal residual (relative to each limit) and the mean
    complementarity are below ``eps`` the iterate is certified by its duality gap: the multipliers
    z >= 0 give the dual value d(z) = min_x L(x, z) <= J*, so J(x) - J* <= J(x) - d(z) (the gap),
    and by strong convexity (H >= (r+s) I) ||u - u*||_2 <= sqrt(2 gap / (r+s)).  Stops at a
    relative gap of GAP_TOL, or at the best gap below GAP_ACCEPT once it no longer improves
    (near the end D spans ~1/mu and floating point limits the Newton directions).

    Returns (u, iterations, rows with a nonzero multiplier, relative gap, bound on ||u - u*|| / ||u||).
    """
    us = max(float(np.max(np.abs(u_free))), float(np.max(np.abs(ctx["u_k"]))))
    us = us if us > 0 else 1e-6                     # no error, no input: a micrometre scale
    rows = _Rows(fams, ms, us, n, periodic)
    slew = any(name == "slew" for name, *_ in rows.blocks)
    lq = _Lq(ms, n, periodic, slew)
    w0 = np.zeros((len(ms.names), n))
    w0[0] = q * ctx["c"]
    g = (ms.adjoint(w0, periodic) + s_ * ctx["u_k"]) / us
    const = 0.5 * (q * _dot(ctx["c"], ctx["c"]) + s_ * _dot(ctx["u_k"], ctx["u_k"])) / us ** 2
    ml, mh, lo, hi = rows.ml, rows.mh, rows.lo, rows.hi
    # start: x = argmin 1/2 x'Hx - g'x + 1/2 ||G x - h||^2 over the stacked one-sided rows G x <= h,
    # slacks h - G x and multipliers G x - h, both shifted to be positive
    lq.factor(*rows.newton_weights(ml * 1.0 + mh * 1.0, q, r + s_))
    x = lq.solve(g + rows.adjoint(mh * hi + ml * lo))
    Y = ms.apply(x, periodic)
    a = rows.values(x, Y)
    sv = np.concatenate([(hi - a)[mh], (a - lo)[ml]])
    shift_p = 0.0 if sv.min() > 0 else 1.0 - sv.min()
    shift_d = 0.0 if sv.max() < 0 else 1.0 + sv.max()
    sh, sl = np.where(mh, hi - a + shift_p, 1.0), np.where(ml, a - lo + shift_p, 1.0)
    zh, zl = np.where(mh, shift_d - (hi - a), 0.0), np.where(ml, shift_d - (a - lo), 0.0)
    hist, best = [], None
    for it in range(max_iter + 1):
        rh = np.where(mh, a + sh - hi, 0.0)
        rl = np.where(ml, a - sl - lo, 0.0)
        rd = rows.adjoint(zh - zl, q * Y[0]) + (r + s_) * x - g
        mu = float((sh * zh).sum() + (sl * zl).sum()) / rows.m
        rp = float(max(np.max(np.abs(rh)), np.max(np.abs(rl))))
        hist.append(rp)
        if rp <= eps and mu <= eps:                # certify: the duality gap of (x, z)
            jp = 0.5 * (q * _dot(Y[0], Y[0]) + (r + s_) * _dot(x, x)) - _dot(g, x)
            wv = g - rows.adjoint(zh - zl)
            quad, bh, bl = _dot(wv, hinv(wv)), float((zh * hi)[mh].sum()), float((zl * lo)[ml].sum())
            dual = -0.5 * quad - bh + bl
            # rounding floor of the two values: the gap is never reported below it
            floor = 1e-14 * (abs(jp) + const + 0.5 * abs(quad) + float(np.abs(zh * hi).sum() + np.abs(zl * lo).sum()))
            gap = max(jp - dual, 0.0) + floor
            rel = gap / max(jp + const, 1e-300)
            if best is None or rel < best[0]:
                best = (rel, x, zh, zl, mu, it, gap)
            if rel <= GAP_TOL or (best[0] <= GAP_ACCEPT and (it - best[5] >= 3 or mu < 1e-6 * eps)):
                break
        if it == max_iter or (it >= 20 and rp > 0.5 * hist[-11] and rp > eps):
            if best is not None and best[0] <= GAP_ACCEPT:
                break
            raise NanoposError(f"constrained ILC: no feasible solution (interior point stalled at a limit "
                               f"excess of {rp:.2e} of the limit after {it} iterations); the limits may be "
                               "infeasible for this trial")
        D = zh / sh + zl / sl
        lq.factor(*rows.newton_weights(D, q, r + s_))

        def direction(ch, cl):
            t = (ch + zh * rh) / sh - (cl - zl * rl) / sl
            dx = lq.solve(-rd - rows.adjoint(t))
            dF = rows.values(dx, ms.apply(dx, periodic))
            dsh = np.where(mh, -rh - dF, 0.0)
            dsl = np.where(ml, rl + dF, 0.0)
            return dx, dsh, dsl, (ch - zh * dsh) / sh, (cl - zl * dsl) / sl

        def step(d):
            return min(1.0, _max_step(sh, d[1]), _max_step(sl, d[2]), _max_step(zh, d[3]), _max_step(zl, d[4]))

        aff = direction(-sh * zh, -sl * zl)
        al = step(aff)
        mu_aff = float(((sh + al * aff[1]) * (zh + al * aff[3])).sum()
                       + ((sl + al * aff[2]) * (zl + al * aff[4])).sum()) / rows.m
        sig = (mu_aff / mu) ** 3
        d = direction(np.where(mh, sig * mu - aff[1] * aff[3], 0.0) - sh * zh,
                      np.where(ml, sig * mu - aff[2] * aff[4], 0.0) - sl * zl)
        al = min(1.0, 0.99 * step(d))
        x = x + al * d[0]
        sh, sl = np.where(mh, sh + al * d[1], 1.0), np.where(ml, sl + al * d[2], 1.0)
        zh, zl = zh + al * d[3], zl + al * d[4]
        Y = ms.apply(x, periodic)
        a = rows.values(x, Y)
    rel, x, zh, zl, mu, _, gap = best
    k = int(np.count_nonzero((zh > 1e3 * mu) | (zl > 1e3 * mu)))
    dist = math.sqrt(2.0 * gap / (r + s_)) / max(math.sqrt(_dot(x, x)), 1e-300)
    return x * us, it, k, rel, dist


def _unconstrained(hinv: _Hinv, ms: _Modal, ctx, n, periodic, q, s_) -> np.ndarray:
    """The norm-optimal update without limits, H^-1 (q G^T c + s u_k)."""
    w0 = np.zeros((len(ms.names), n))
    w0[0] = q * ctx["c"]
    return hinv(ms.adjoint(w0, periodic) + s_ * ctx["u_k"])


def _feasible(paths, fams, u, periodic, ctx, tol) -> bool:
    """u inside every limit to 1e-2 tol (the check that ends the solvers)."""
    viol = _post_check(paths, fams, u, periodic, ctx)
    return all(v <= 1e-2 * tol for v in viol.values())


def constrained_step(u_k, e_k, paths: PathModel, limits: IlcConstraints, *, periodic: bool = True,
                     error_weight: float = 1.0, input_weight: float = 0.0, rate_weight: float = 0.1,
                     reference=None, command_v=None, current_a=None, tol: float = 1e-3,
                     method: str = "auto") -> StepResult:
    """One constrained ILC update (module docstring): the QP, solved to optimality.

    Parameters
    ----------
    u_k, e_k : array_like, shape (N,)
        ILC input applied [m] and measured error [m] of iteration k (N >= 2).
    paths : PathModel
        Path models of the loop.
    limits : IlcConstraints
        The limits (with their margin).
    periodic : bool, optional
        Circulant (continuous periodic operation, default True) or from rest (a finite trial);
        any N.
    error_weight, input_weight, rate_weight : float, optional
        q, r, s of J [-] (defaults 1.0, 0.0, 0.1); q > 0, r, s >= 0, not both 0.
    reference : array_like, shape (N,), optional
        y_d [m], for the stroke and, without measurements, the command/current.
    command_v, current_a : array_like, shape (N,), optional
        Measured command [V] / current [A] of iteration k.
    tol : float, optional
        Feasibility tolerance [-] (default 1e-3, in (0, 1)), relative to each limit: the result
        is inside every limit (checked on the exact path responses); an excess over ``tol``
        raises.
    method : str, optional
        ``"auto"`` (default; the structured interior-point solver; the dense active-set solver
        where the loop's modes are too ill-conditioned for it), ``"structured"`` or ``"dense"``
        (the earlier solver, N <= DENSE_MAX from rest, kept as a reference).

    Returns
    -------
    StepResult
        u_next [m], the active limits, the solver's status, time [s] and accuracy.

    Raises
    ------
    NanoposError
        The solver found no feasible point (the limits may be infeasible) or the result exceeds a
        limit by more than ``tol``.
    """
    import time

    t0 = time.perf_counter()
    u_k, e_k = (np.asarray(a, float).ravel() for a in (u_k, e_k))
    n = u_k.size
    require(e_k.size == n and n >= 2, f"u_k and e_k must have one length >= 2, got {u_k.size} and {e_k.size}")
    q, r, s_ = float(error_weight), float(input_weight), float(rate_weight)
    require(q > 0 and r >= 0 and s_ >= 0 and r + s_ > 0,
            "constrained ILC weights: error_weight > 0, input/rate weights >= 0, not both 0")
    require(0 < tol < 1, f"constrained ILC tolerance must be in (0, 1), got {tol}")
    require(method in ("auto", "structured", "dense"),
            f"constrained ILC method must be auto, structured or dense, got {method!r}")
    ref = None if reference is None else np.asarray(reference, float).ravel()
    ctx, names = _step_context(u_k, e_k, paths, limits, periodic, ref, command_v, current_a)
    fams = _families(paths, limits, ctx, n, n, names, periodic)
    ms = None if method == "dense" else _modal(paths, names)
    if ms is not None and not ms.ok:
        require(method == "auto", f"constrained ILC: the loop's modal form misses its path responses by "
                f"{ms.err:.1e} (ill-conditioned modes); use method='dense'")
        ms = None
    if ms is None:
        qp_ = _Qp(paths, fams, ctx, n, periodic, q, r, s_)
        u, rounds, k = _working_set_solve(qp_, qp_.solve(qp_.rhs), tol)
        iterations, gap = rounds - 1, (0.0 if rounds == 1 else math.nan)
        status = "unconstrained optimum feasible" if rounds == 1 else \
            f"solved (dense active set, {rounds} working-set rounds, {k} rows)"
    else:
        hinv = _Hinv(paths, ms, n, periodic, q, r + s_)
        u = _unconstrained(hinv, ms, ctx, n, periodic, q, s_)
        iterations, gap = 0, 0.0
        status = "unconstrained optimum feasible"
        if not _feasible(paths, fams, u, periodic, ctx, tol):
            u, iterations, k, gap, dist = _interior_point(ms, hinv, fams, ctx, n, periodic, q, r, s_, u)
            status = (f"solved (interior point, {iterations} iterations, {k} active rows; relative duality "
                      f"gap {gap:.1e}, ||u - u*|| <= {dist:.1e} ||u||)")
    viol = _post_check(paths, fams, u, periodic, ctx)
    worst = max(viol, key=viol.get) if viol else None
    require(worst is None or viol[worst] <= tol, f"constrained ILC: the solution exceeds the {worst} limit by "
            f"{viol[worst] if viol else 0:.2e} of the limit (tolerance {tol:g}); nothing was clipped")
    act = {k: v > -tol for k, v in viol.items()}
    return StepResult(u, act, status, time.perf_counter() - t0, ctx["c"] - paths.apply("output", u, periodic),
                      viol, iterations, gap)


def switch_fraction(u_k, u_next, paths: PathModel, limits: IlcConstraints, *, command_v=None, current_a=None,
                    position_m=None) -> float:
    """Largest α in [0, 1] that keeps the first period after switching u_k -> u_k + α(u_next - u_k)
    inside the limits.

    The periodic QP bounds the steady state; the period right after the input changes also holds
    the loop's response to the step Δu at the period boundary, which the controller's
    high-frequency gain can turn into a command spike.  For the linear loop that period is the
    measured period k plus the response from rest to the change: b + α m, with m the convolution of
    Δu with the path's first N impulse-response samples (``paths.impulse(path, N, periodic=False)``).
    Each sample bounds α by (B - sign(m) b)/|m|.  Since the measured period and the QP's solution are
    inside the steady-state limits, every α in [0, 1] keeps the steady state inside them too.

    Parameters
    ----------
    u_k, u_next : (N,) array_like
        ILC input applied in period k and the update's solution [m].
    paths : PathModel
        The loop's paths (``"command"``, ``"current"``, ``"output"``).
    limits : IlcConstraints
        Limits (with their margin); the command, current and stroke limits are checked.
    command_v, current_a, position_m : (N,) array_like, optional
        Measured command [V], coil current [A] and position [m] of period k; a limit whose
        measurement is not given is not checked.

    Returns
    -------
    float
        α in [0, 1]: 0 if the measured period already exceeds a limit, 1 if the whole step fits.
    """
    from scipy.signal import fftconvolve

    d = np.asarray(u_next, float) - np.asarray(u_k, float)
    rows = []
    if limits.command_max_v is not None and command_v is not None:
        rows.append((command_v, "command", limits.command_max_v * limits.margin))
    if limits.current_bound_a() is not None and current_a is not None:
        rows.append((current_a, "current", limits.current_bound_a()))
    if limits.stroke_m is not None and position_m is not None:
        rows.append((position_m, "output", limits.stroke_m * limits.margin))
    alpha = 1.0
    for base, path, bound in rows:
        b = np.asarray(base, float)
        require(b.shape == d.shape, f"measured {path} must have the input's length {d.size}, got {b.shape}")
        if np.max(np.abs(b)) > bound:
            return 0.0
        m = fftconvolve(paths.impulse(path, d.size, False), d)[: d.size]     # O(N log N), N up to 10^5
        big = np.abs(m) > 1e-12 * bound
        if np.any(big):
            alpha = min(alpha, float(np.min((bound - np.sign(m[big]) * b[big]) / np.abs(m[big]))))
    return max(0.0, alpha)


@dataclass
class ConstrainedIlc:
    """Constrained norm-optimal ILC as an update law (``update(us, es)``, see :func:`constrained_step`).

    ``reference`` [m] is needed for the stroke and for command/current limits predicted by the
    model; :meth:`step` takes measured command/current instead.  ``last`` holds the
    :class:`StepResult` of the latest update (a diagnostic, never used by the next update: the
    law stays a function of the recorded history, so runs resume bit-identically).

    Attributes
    ----------
    paths : PathModel
        Path models of the loop (``paths.fs_hz`` is the law's sample rate [Hz]).
    limits : IlcConstraints
        The limits.
    reference : ndarray, shape (N,), or None
        Reference y_d in m (default None).
    error_weight, input_weight, rate_weight : float
        q, r, s of J [-] (defaults 1.0, 0.0, 0.1).
    boundary : str
        ``"periodic"`` (default; circulant operators) or ``"pad"`` (from rest).
    memory : int
        Recorded iterations the runner keeps for :meth:`update` (default 1; only the newest is
        used).
    last : StepResult or None
        The latest update's result (None before the first).
    """

    paths: PathModel
    limits: IlcConstraints
    reference: np.ndarray | None = None
    error_weight: float = 1.0
    input_weight: float = 0.0
    rate_weight: float = 0.1
    boundary: str = "periodic"
    memory: int = 1
    last: StepResult | None = field(default=None, repr=False, compare=False)

    def __post_init__(self):
        require(self.boundary in ("periodic", "pad"), f"boundary must be periodic or pad, got '{self.boundary}'")

    @property
    def fs(self) -> float:
        return self.paths.fs_hz

    def describe(self) -> str:
        """Law description for the log: weights and limits."""
        lim = {k: v for k, v in self.limits.as_dict().items() if v is not None}
        return (f"ConstrainedIlc(q={self.error_weight:g}, r={self.input_weight:g}, s={self.rate_weight:g}, "
                f"boundary={self.boundary}, limits={lim})")

    def step(self, u, e, command_v=None, current_a=None) -> StepResult:
        """One update from iteration k's input and error (and measured command/current).

        Parameters
        ----------
        u : array_like, shape (N,)
            ILC input applied in iteration k, in m.
        e : array_like, shape (N,)
            Measured error y_d - y of iteration k, in m.
        command_v : array_like, shape (N,), optional
            Measured controller command of iteration k, in V.
        current_a : array_like, shape (N,), optional
            Measured coil current of iteration k, in A.

        Returns
        -------
        StepResult
            The update (also stored in :attr:`last`).
        """
        self.last = constrained_step(u, e, self.paths, self.limits, periodic=self.boundary == "periodic",
                                     error_weight=self.error_weight, input_weight=self.input_weight,
                                     rate_weight=self.rate_weight, reference=self.reference,
                                     command_v=command_v, current_a=current_a)
        return self.last

    def update(self, us, es) -> np.ndarray:
        """Next input from the newest recorded iteration (:meth:`step` without measurements).

        Parameters
        ----------
        us : sequence of array_like
            Recorded ILC inputs u [m], oldest first, each (N,).
        es : sequence of array_like
            Recorded errors e = y_d - y [m], same length and shapes as ``us``.

        Returns
        -------
        numpy.ndarray, shape (N,)
            The next ILC input u_{j+1} [m].

        Raises
        ------
        NanoposError
            If the histories are invalid or the arrays are not (N,).
        """
        from nanopos.control.ilc.update import _check_history

        us, es = _check_history(us, es)
        require(us[-1].ndim == 1, "constrained ILC is single-axis: (N,) arrays")
        return self.step(us[-1], es[-1]).u_next
