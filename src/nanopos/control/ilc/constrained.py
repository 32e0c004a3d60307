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
the reference (:meth:`PathModel.offsets`).  The lifted operators are built from impulse
responses truncated to their significant length as sparse banded matrices (``scipy.sparse``,
lower-triangular Toeplitz for a trial from rest, circulant for periodic operation), dense for
short trials.  The QP is solved with OSQP (sparse ADMM, warm-startable); OSQP is imported only
when a constraint is active, so the rest of the ILC imports without it.  When the unconstrained
optimum (the norm-optimal closed form) already satisfies every limit it *is* the QP's solution
and is returned without calling the solver.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from nanopos.errors import NanoposError, require

LIMIT_KEYS = ("input_max_m", "command_max_v", "current_max_a", "power_max_w", "slew_max_m_per_s",
              "error_band_m", "stroke_m")
DENSE_MAX = 2048          # trials up to this length use dense lifted matrices


@dataclass(frozen=True)
class IlcConstraints:
    """Per-sample limits of a constrained ILC update (SI units; None: not constrained).

    ``coil_resistance_ohm`` [Ω] converts ``power_max_w`` into the current bound sqrt(P/R).
    ``margin`` [-] (0 < margin <= 1) scales every limit, to leave room for noise and model error.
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
    """
    from nanopos.system import load_system

    s = load_system("single-axis" if system is None else system)
    el, lim = s.electronics, s.limits
    cmd = float(el["dac_range"])
    if s.amplifier_mode == "voltage" and lim.get("voltage"):
        cmd = min(cmd, float(lim["voltage"]) / abs(float(el["amplifier_gain"])))
    a = s.axes[0].actuator
    cur = lim.get("current") or None
    if not cur and a.values.get("peak_force"):
        cur = a["peak_force"] / a["force_constant"]
    kw = dict(command_max_v=cmd, current_max_a=cur, power_max_w=lim.get("power") or None,
              stroke_m=lim.get("stroke") or None, coil_resistance_ohm=float(a["resistance"]), margin=margin)
    kw.update(override)
    return IlcConstraints(**kw)


# ---------------------------------------------------------------------------- path models
def ss_response(sys, f_hz: np.ndarray, fs_hz: float) -> np.ndarray:
    """Frequency response of a discrete SISO state-space system at ``f_hz`` [Hz].

    Evaluated as C (zI - A)^-1 B + D by batched solves (accurate where the pole-zero form is not:
    closed loops with poles clustered near z = 1).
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

    def freq(self, name: str, f_hz: np.ndarray) -> np.ndarray:
        """Frequency response of path ``name`` at ``f_hz`` [Hz]."""
        sys = getattr(self, name)
        require(sys is not None, f"the path model has no {name} path (needed by the constraints)")
        return ss_response(sys, f_hz, self.fs_hz)

    def impulse(self, name: str, n: int, periodic: bool) -> np.ndarray:
        """First column of the lifted N x N operator of path ``name`` (cached).

        Periodic: the impulse response folded onto one period (inverse FFT of the response at
        the N bins); from rest: the first N samples of the impulse response (from a long FFT).
        """
        key = (name, n, periodic)
        if key not in self._h:
            m = n if periodic else _long_length(n)
            self._h[key] = np.fft.irfft(self.freq(name, np.fft.rfftfreq(m, 1.0 / self.fs_hz)), n=m)[:n]
        return self._h[key]

    def apply(self, name: str, x: np.ndarray, periodic: bool) -> np.ndarray:
        """Path ``name`` applied to ``x``: periodic steady state by FFT, or from rest (long FFT)."""
        x = np.asarray(x, float)
        n = x.size
        m = n if periodic else _long_length(n)
        H = self.freq(name, np.fft.rfftfreq(m, 1.0 / self.fs_hz))
        return np.fft.irfft(H * np.fft.rfft(x, n=m), n=m)[:n]

    def offsets(self, reference: np.ndarray, periodic: bool) -> dict:
        """Model command [V] and current [A] of a trial with zero ILC input, from the reference."""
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

    w = np.sqrt(np.maximum(np.diag(solve_discrete_lyapunov(A, B @ B.T)), 0.0))
    d = np.where(w > 1e-300, w, 1.0)
    return A * (1 / d)[:, None] * d[None, :], B / d[:, None], C * d[None, :], D


def paths_from_plant(plant_sys, controller, prefilter, fs_hz: float, loop_gain_factor: float = 1.0) -> PathModel:
    """A :class:`PathModel` of a loop: plant (continuous, outputs [x, i, ...], input 0 the command),
    controller and optional pre-filter (continuous; ZOH for the plant, Tustin for the others)."""
    import control

    dt = 1.0 / float(fs_hz)
    A, B, C, D = _closed_loop_matrices(plant_sys, controller, fs_hz, loop_gain_factor)
    paths = [control.ss(A, B, C[j:j + 1], D[j:j + 1].reshape(1, 1), dt) for j in range(3)]
    F = None if prefilter is None else control.sample_system(control.ss(prefilter), dt, "tustin")
    ref = (lambda x: x) if F is None else (lambda x: x * F)
    return PathModel(float(fs_hz), paths[0], paths[1], paths[2], ref(paths[1]), ref(paths[2]), ss=(A, B, C, D))


def system_paths(system=None, loop_gain_factor: float = 1.0) -> PathModel:
    """The :class:`PathModel` of a system's first axis (its plant model, controller and F)."""
    from nanopos.plant import compose
    from nanopos.system import load_system

    s = load_system("single-axis" if system is None else system)
    pm = compose.plant_model(s)
    ff = compose.feedforward(s, 0)
    return paths_from_plant(pm.sys, compose.controller(s, 0), ff, s.rate_hz, loop_gain_factor)


# ---------------------------------------------------------------------------- the QP
@dataclass
class StepResult:
    """One constrained update: u_next [m], which limits were active, solver status and time."""

    u_next: np.ndarray
    active: dict
    status: str
    solve_s: float
    predicted_error: np.ndarray

    @property
    def any_active(self) -> bool:
        return any(self.active.values())


def _difference(n: int, periodic: bool):
    """(N or N-1) x N first-difference matrix (sparse)."""
    D = sp.diags([-np.ones(n), np.ones(n - 1)], [0, 1], shape=(n, n), format="lil")
    if periodic:
        D[n - 1, 0] = 1.0
        return D.tocsc()
    return D.tocsc()[: n - 1]


def _rows(maps: dict, lim: IlcConstraints, ctx: dict, n: int, periodic: bool) -> list:
    """[(name, A, lower, upper)] of the limit families on the decision vector z (u = maps["input"] z)."""
    out = []
    inf = np.full(n, np.inf)
    if lim.input_max_m is not None:
        b = lim._scaled("input_max_m")
        out.append(("input", maps["input"], np.full(n, -b), np.full(n, b)))
    if lim.slew_max_m_per_s is not None:
        D = _Diff(periodic) if isinstance(maps["input"], _Eye) else _difference(n, periodic) @ maps["input"]
        b = lim._scaled("slew_max_m_per_s") / ctx["fs"]
        m = n if periodic else n - 1
        out.append(("slew", D, np.full(m, -b), np.full(m, b)))
    if lim.error_band_m is not None or lim.stroke_m is not None:
        c = ctx["c"]                                  # e⁺ = c - G u
        lo, hi = -inf.copy(), inf.copy()
        if lim.error_band_m is not None:
            b = lim._scaled("error_band_m")
            lo, hi = np.maximum(lo, c - b), np.minimum(hi, c + b)
        if lim.stroke_m is not None:                  # y⁺ = r - c + G u
            require(ctx["reference"] is not None, "the stroke constraint needs the reference")
            b, r = lim._scaled("stroke_m"), ctx["reference"]
            lo, hi = np.maximum(lo, -b - r + c), np.minimum(hi, b - r + c)
        out.append(("output", maps["output"], lo, hi))
    for name, bound in (("command", lim._scaled("command_max_v")), ("current", lim.current_bound_a())):
        if bound is not None:                         # v⁺ = v_k + M (u - u_k) = base + M u
            base = ctx[name]
            out.append((name, maps[name], -bound - base, bound - base))
    return out


def _lifted_maps(paths: PathModel, names: list, n: int, periodic: bool) -> dict:
    """Dense lifted operators on z = u (short trials)."""
    maps = {"input": np.eye(n)}
    for name in names:
        maps[name] = lifted_operator(paths.impulse(name, n, periodic), n, periodic, True)
    return maps


def _state_maps(paths: PathModel, names: list, n: int, periodic: bool) -> dict:
    """Sparse maps on z = [u; x_0..x_{N-1}] of the closed loop's state recursion (long trials).

    ``dynamics``: x_{t+1} - A x_t - B u_t = 0 (periodic: x_N = x_0; from rest: x_0 = 0); each
    output row j is C_j x_t + D_j u_t.  nnz grows as N·nx², so OSQP's sparse factorisation is
    linear in N.
    """
    require(paths.ss is not None, "long constrained trials need the path model's state space (paths_from_plant)")
    A, B, C, D = paths.ss
    nx = A.shape[0]
    I_n = sp.identity(n, format="csc")
    shift = sp.eye(n, n, -1, format="csc")             # row t takes x_{t-1}
    if periodic:
        shift = shift + sp.csc_matrix(([1.0], ([0], [n - 1])), shape=(n, n))
    Bu = sp.kron(shift, sp.csc_matrix(B))             # row block t: B u_{t-1}
    X = sp.kron(I_n, sp.identity(nx)) - sp.kron(shift, sp.csc_matrix(A))
    dyn = sp.hstack([-Bu, X], format="csc")
    if not periodic:                                   # x_0 = 0: drop the wrap terms of block 0
        dyn = dyn.tolil()
        dyn[:nx, :] = 0
        dyn[:nx, n:n + nx] = sp.identity(nx)
        dyn = dyn.tocsc()
    rows = {"output": 0, "command": 1, "current": 2}
    maps = {"input": sp.hstack([I_n, sp.csc_matrix((n, n * nx))], format="csc"), "dynamics": dyn}
    for name in names:
        j = rows[name]
        maps[name] = sp.hstack([D[j] * I_n, sp.kron(I_n, sp.csc_matrix(C[j:j + 1]))], format="csc")
    return maps


def _states(paths: PathModel, u: np.ndarray, periodic: bool) -> np.ndarray:
    """Closed-loop states (N, nx) driven by u (periodic steady state or from rest), by FFT."""
    A, B, _, _ = paths.ss
    n = u.size
    m = n if periodic else _long_length(n)
    z = np.exp(2j * np.pi * np.fft.rfftfreq(m, 1.0 / paths.fs_hz) / paths.fs_hz)
    Xf = np.linalg.solve(z[:, None, None] * np.eye(A.shape[0]) - A, np.broadcast_to(B.astype(complex), (z.size,) + B.shape))
    return np.fft.irfft(Xf[:, :, 0] * np.fft.rfft(u, n=m)[:, None], n=m, axis=0)[:n]


def _violations(rows: list, u: np.ndarray, tol: float) -> dict:
    """Which limit families ``u`` touches or exceeds (within ``tol`` relative to the bound)."""
    act = {}
    for name, A, lo, hi in rows:
        z = A @ u
        span = np.maximum(np.abs(np.where(np.isfinite(hi), hi, 0)), np.abs(np.where(np.isfinite(lo), lo, 0)))
        slack = tol * np.maximum(span, 1e-30)
        act[name] = bool(np.any(z > hi - slack) or np.any(z < lo + slack))
    return act


def _solve_osqp(H, g, rows: list, x0: np.ndarray, scale: float, eps: float, max_iter: int):
    try:
        import osqp
    except ImportError:
        raise NanoposError("constrained ILC needs the OSQP solver: pip install osqp") from None
    A = sp.vstack([sp.csc_matrix(r[1]) for r in rows], format="csc") * scale
    lo = np.concatenate([r[2] for r in rows])
    hi = np.concatenate([r[3] for r in rows])
    prob = osqp.OSQP()
    prob.setup(sp.triu(H, format="csc"), g, A, lo, hi, eps_abs=eps, eps_rel=eps, max_iter=max_iter,
               polishing=True, verbose=False, warm_starting=True)
    prob.warm_start(x=x0)
    res = prob.solve()
    status = str(res.info.status)
    require(res.x is not None and np.all(np.isfinite(res.x)) and "solved" in status.lower(),
            f"constrained ILC: the QP was not solved ({status}); the limits may be infeasible for this trial "
            "(e.g. the reference itself needs more than the command/current limit)")
    return res.x, status


def _free_optimum(paths, ctx, n, periodic, q, r, s_, maps, dense):
    """The unconstrained optimum u (norm-optimal closed form), or None where it is not cheap."""
    u_k, c = ctx["u_k"], ctx["c"]
    if periodic:
        g = paths.freq("output", np.fft.rfftfreq(n, 1.0 / paths.fs_hz))
        U = (q * np.conj(g) * np.fft.rfft(c) + s_ * np.fft.rfft(u_k)) / (q * np.abs(g) ** 2 + r + s_)
        return np.fft.irfft(U, n=n)
    if dense:
        G = maps["output"]
        return np.linalg.solve(q * G.T @ G + (r + s_) * np.eye(n), q * G.T @ c + s_ * u_k)
    return None


def constrained_step(u_k, e_k, paths: PathModel, limits: IlcConstraints, *, periodic: bool = True,
                     error_weight: float = 1.0, input_weight: float = 0.0, rate_weight: float = 0.1,
                     reference=None, command_v=None, current_a=None, dense: bool | None = None,
                     eps: float = 1e-5, max_iter: int = 4000) -> StepResult:
    """One constrained ILC update (module docstring): the QP solved by OSQP.

    Parameters
    ----------
    u_k, e_k : (N,) ILC input applied [m] and measured error [m] of iteration k.
    paths : PathModel of the loop; limits : IlcConstraints.
    periodic : circulant (continuous periodic operation) or from rest (finite trial).
    error_weight, input_weight, rate_weight : q, r, s of J [-].
    reference : (N,) y_d [m], for the stroke and, without measurements, the command/current.
    command_v, current_a : (N,) measured command [V] / current [A] of iteration k (optional).
    dense : dense lifted matrices (default for N <= DENSE_MAX) or the sparse state recursion.
    """
    import time

    t0 = time.perf_counter()
    u_k, e_k = (np.asarray(a, float).ravel() for a in (u_k, e_k))
    n = u_k.size
    require(e_k.size == n and n >= 2, f"u_k and e_k must have one length >= 2, got {u_k.size} and {e_k.size}")
    q, r, s_ = float(error_weight), float(input_weight), float(rate_weight)
    require(q > 0 and r >= 0 and s_ >= 0 and r + s_ > 0,
            "constrained ILC weights: error_weight > 0, input/rate weights >= 0, not both 0")
    dense = (paths.ss is None and n <= DENSE_MAX) if dense is None else bool(dense)
    ref = None if reference is None else np.asarray(reference, float).ravel()
    ctx = {"fs": paths.fs_hz, "u_k": u_k, "reference": ref, "c": e_k + paths.apply("output", u_k, periodic)}
    names = ["output"]
    model = None
    for name, needed, measured in (("command", limits.needs_command, command_v),
                                   ("current", limits.needs_current, current_a)):
        if not needed:
            continue
        names.append(name)
        if measured is None:
            require(ref is not None, f"the {name} limit needs the measured {name} or the reference")
            model = paths.offsets(ref, periodic) if model is None else model
            measured = model["command_v" if name == "command" else "current_a"] + paths.apply(name, u_k, periodic)
        ctx[name] = np.asarray(measured, float).ravel() - paths.apply(name, u_k, periodic)
    maps = (_lifted_maps if dense else _state_maps)(paths, names, n, periodic)
    rows = _rows(maps, limits, ctx, n, periodic)
    u_free = _free_optimum(paths, ctx, n, periodic, q, r, s_, maps, dense)
    if u_free is not None:
        G_u = paths.apply("output", u_free, periodic)
        act = _violations(_rows(_lifted_free(paths, names, periodic), limits, ctx, n, periodic), u_free, 0.0) \
            if rows else {}
        if not any(act.values()):
            return StepResult(u_free, act, "unconstrained optimum feasible", time.perf_counter() - t0,
                              ctx["c"] - G_u)
    Y, S = maps["output"], maps["input"]
    H = (q * (Y.T @ Y) + (r + s_) * (S.T @ S))
    g = -(q * (Y.T @ ctx["c"]) + s_ * (S.T @ u_k))
    guess = u_k if u_free is None else u_free
    z0 = guess if dense else np.concatenate([guess, _states(paths, guess, periodic).ravel()])
    if not dense:
        zero = np.zeros(maps["dynamics"].shape[0])
        rows = rows + [("dynamics", maps["dynamics"], zero, zero)]
    scale = max(float(np.max(np.abs(guess))), float(np.max(np.abs(u_k))), 1e-9)   # z = scale · ẑ
    H = sp.csc_matrix(H) * scale ** 2
    z, status = _solve_osqp(H, np.asarray(g).ravel() * scale, rows, z0 / scale, scale, eps, max_iter)
    u = z[:n] * scale
    fam = _lifted_free(paths, names, periodic)
    act = _violations([x for x in _rows(fam, limits, ctx, n, periodic)], u, 1e-4)
    return StepResult(u, act, status, time.perf_counter() - t0, ctx["c"] - paths.apply("output", u, periodic))


class _FftOp:
    """A path applied by FFT (``op @ u``), for checking limits on u without lifted matrices."""

    def __init__(self, paths, name, periodic):
        self.paths, self.name, self.periodic = paths, name, periodic

    def __matmul__(self, u):
        return self.paths.apply(self.name, u, self.periodic)


class _Eye:
    def __matmul__(self, u):
        return u


class _Diff:
    def __init__(self, periodic):
        self.periodic = periodic

    def __matmul__(self, u):
        return np.diff(np.append(u, u[0])) if self.periodic else np.diff(u)


def _lifted_free(paths, names, periodic) -> dict:
    """Matrix-free maps on u (FFT) with the interface of the lifted maps, for limit checks."""
    maps = {"input": _Eye()}
    maps.update({name: _FftOp(paths, name, periodic) for name in names})
    return maps


@dataclass
class ConstrainedIlc:
    """Constrained norm-optimal ILC as an update law (``update(us, es)``, see :func:`constrained_step`).

    ``reference`` [m] is needed for the stroke and for command/current limits predicted by the
    model; :meth:`step` takes measured command/current instead.  ``last`` holds the
    :class:`StepResult` of the latest update (a diagnostic, never used by the next update: the
    law stays a function of the recorded history, so runs resume bit-identically).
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
        """One update from iteration k's input and error (and measured command/current)."""
        self.last = constrained_step(u, e, self.paths, self.limits, periodic=self.boundary == "periodic",
                                     error_weight=self.error_weight, input_weight=self.input_weight,
                                     rate_weight=self.rate_weight, reference=self.reference,
                                     command_v=command_v, current_a=current_a)
        return self.last

    def update(self, us, es) -> np.ndarray:
        from nanopos.control.ilc.update import _check_history

        us, es = _check_history(us, es)
        require(us[-1].ndim == 1, "constrained ILC is single-axis: (N,) arrays")
        return self.step(us[-1], es[-1]).u_next
