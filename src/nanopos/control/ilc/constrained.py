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

Solver: H = qGᵀG + (r+s)I is circulant for periodic operation (solved by FFT, any N) and a
dense Toeplitz Cholesky for a trial from rest (N <= DENSE_MAX).  The QP is solved exactly by
constraint generation: start from the unconstrained optimum (the norm-optimal closed form; when
it satisfies every limit it *is* the solution), add every limit row it exceeds, solve the
working-set QP through its dual (a bound-constrained QP in the working rows, solved by
``scipy.optimize.nnls``, an exact active-set method), repeat until no row exceeds its limit.
ADMM (OSQP, and an FFT-diagonalised ADMM) converged too slowly here: the command path C/(1+PC)
spans decades of gain over frequency, which no row scaling removes.  The result is checked on the
exact path responses: an excess over ``tol`` of a limit raises; nothing is clipped.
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
    """One constrained update: u_next [m], active limits, solver status, time and accuracy.

    ``violation`` maps each limit family to its worst excess over the limit, relative to the
    limit (<= 0: inside; checked on the exact path responses, nothing clipped); ``iterations``
    the working-set rounds that solved a QP (0 where the unconstrained optimum was feasible).
    """

    u_next: np.ndarray
    active: dict
    status: str
    solve_s: float
    predicted_error: np.ndarray
    violation: dict = field(default_factory=dict)
    iterations: int = 0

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
    from scipy.fft import rfftfreq

    f = rfftfreq(n_p, 1.0 / paths.fs_hz)
    inf = np.full(n_p, np.inf)

    def pad(x, fill):
        return np.concatenate([x, np.full(n_p - n, fill)])

    fams = [_Family("output", paths.freq("output", f), -inf, inf.copy(), None, pad(ctx["c"], 0.0),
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
            fams.append(_Family(name, paths.freq(name, f), pad(-b - base, -np.inf), pad(b - base, np.inf), b))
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
    """min ½uᵀHu + gᵀu, H = qGᵀG + (r+s)I, with the row families of the limits (see _families).

    Periodic: H is circulant and solved by FFT; from rest: dense Toeplitz, Cholesky (N <= DENSE_MAX).
    """

    def __init__(self, paths, fams, ctx, n, periodic, q, r, s_):
        self.paths, self.fams, self.n, self.periodic = paths, fams, n, periodic
        self.h = {f.name: paths.impulse(f.name, n, periodic) for f in fams if f.name not in ("input", "slew")}
        self.q, self.rs = q, r + s_
        if periodic:
            self.Hf = q * np.abs(paths.freq("output", np.fft.rfftfreq(n, 1.0 / paths.fs_hz))) ** 2 + r + s_
        else:
            from scipy.linalg import cho_factor

            require(n <= DENSE_MAX, f"constrained ILC from rest is dense: N <= {DENSE_MAX} samples (got {n}); "
                    "use the periodic boundary for longer trials")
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


def constrained_step(u_k, e_k, paths: PathModel, limits: IlcConstraints, *, periodic: bool = True,
                     error_weight: float = 1.0, input_weight: float = 0.0, rate_weight: float = 0.1,
                     reference=None, command_v=None, current_a=None, tol: float = 1e-3) -> StepResult:
    """One constrained ILC update (module docstring): the QP, solved exactly by constraint generation.

    Parameters
    ----------
    u_k, e_k : (N,) ILC input applied [m] and measured error [m] of iteration k.
    paths : PathModel of the loop; limits : IlcConstraints.
    periodic : circulant (continuous periodic operation, any N, H solved by FFT) or from rest
        (finite trial, dense Toeplitz, N <= DENSE_MAX).
    error_weight, input_weight, rate_weight : q, r, s of J [-].
    reference : (N,) y_d [m], for the stroke and, without measurements, the command/current.
    command_v, current_a : (N,) measured command [V] / current [A] of iteration k (optional).
    tol : feasibility tolerance [-], relative to each limit: the result is inside every limit
        (checked on the exact path responses); an excess over ``tol`` raises.

    Raises
    ------
    NanoposError
        The working set did not settle (the limits may be infeasible) or the result exceeds a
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
    ref = None if reference is None else np.asarray(reference, float).ravel()
    ctx, names = _step_context(u_k, e_k, paths, limits, periodic, ref, command_v, current_a)
    fams = _families(paths, limits, ctx, n, n, names, periodic)
    qp_ = _Qp(paths, fams, ctx, n, periodic, q, r, s_)
    u_free = qp_.solve(qp_.rhs)
    u, rounds, k = _working_set_solve(qp_, u_free, tol)
    viol = _post_check(paths, fams, u, periodic, ctx)
    status = "unconstrained optimum feasible" if rounds == 1 else f"solved ({rounds} working-set rounds, {k} rows)"
    worst = max(viol, key=viol.get) if viol else None
    require(worst is None or viol[worst] <= tol, f"constrained ILC: the solution exceeds the {worst} limit by "
            f"{viol[worst] if viol else 0:.2e} of the limit (tolerance {tol:g}); nothing was clipped")
    act = {k: v > -tol for k, v in viol.items()}
    return StepResult(u, act, status, time.perf_counter() - t0, ctx["c"] - paths.apply("output", u, periodic),
                      viol, rounds - 1)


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
