"""The XY plant composed from the physics and scheduled on the X-Y operating point (issue 11).

The plant of :class:`nanopos.sim.XYTwin` with ``fidelity="physics"``: the 13-stage XY mechanism
of :mod:`nanopos.flexure` (Fig. 4.14, Table 4.1, beam thickness 0.63 mm: the Chapter IV set),
the two voice coils (K_t = 11.12 N/A, peak force 111.2 N, §4.1.3; coil R, L of Appendix B's
test coil) and the current-mode amplifier (1 A/V, 1 kHz), composed by
:func:`nanopos.plant.compose.plant_model` from the system description ``xy``.

Position dependence (geometric nonlinearity of the PFMs, §4.4) is handled in two parts, so that
the numba engine still runs a fixed discrete LTI over a whole call (no Python per sample):

1. **Scheduling.**  The dynamics (M, K, the actuator/sensor vectors, hence modes, zeros and the
   cross-axis terms) are those of the mechanism linearised at the nonlinear static equilibrium of
   a scheduling point p0 = (X0, Y0) (:meth:`XYPhysics.linearise`).  The twin re-schedules per
   call, at the mean of the call's trajectory snapped to a grid (default 0.5 mm), and maps its
   state across a change (same output position, velocities, coil current: :meth:`XYPhysics.map_state`).
   The linear model is incremental about p0: command offset u0 = F0/(K_t G), output offset p0.
2. **Static correction.**  Within a call the large-signal static nonlinearity about p0 enters as
   an actuator force dF(p) = F_lin(p) - F_nl(p), where F_nl is the actuator force that holds the
   motion stage at p in the nonlinear equilibrium (a polynomial fitted to a grid of equilibria,
   :meth:`XYPhysics.static_force`) and F_lin = F_nl(p0) + K0 (p - p0) its linearisation at p0
   (K0 = inverse of the static compliance of the scheduled model).  With dF added, the twin's
   static input-output map is the nonlinear equilibrium's at every p, not only at p0.  dF is
   evaluated along the call's trajectory estimate (the loop reference in closed loop; a first pass
   in open loop), i.e. it is exogenous within a call.

What this leaves out (measured by :func:`scheduling_errors`): the modes follow the scheduling
point, not the instantaneous position (over a 5 mm circle the 150 Hz group spans 141-153 Hz but
the twin keeps the one of its centre), and dF is evaluated at the estimate, not at the state.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import control
import numpy as np
from numba import njit

from nanopos.errors import NanoposError
from nanopos.plant import compose
from nanopos.plant.physical import PlantModel
from nanopos.system import System, load_system

#: Half-width of the square of operating points the static force map is fitted on [m]
#: (stroke 5 mm, §4.1; the beams stay within the BCM's 0.1 L up to about 9 mm).
FORCE_MAP_RANGE = 6e-3
FORCE_MAP_POINTS = 25           # per axis: a 0.5 mm grid
FORCE_MAP_DEGREE = 7            # total degree of the fitted polynomial
FORCE_MAP_PRUNE_N = 1e-7        # terms contributing less than this at the range edge are dropped [N]
SCHEDULE_STEP = 0.5e-3          # default grid the scheduling point is snapped to [m]
TWO_PI = 2 * math.pi


def _system(system) -> System:
    return load_system("xy" if system is None else system)


def _ports(s: System):
    fls = [a.flexure for a in s.axes]
    if len(fls) != 2 or any(f.kind != "mechanism" for f in fls) or len({(f.mechanism, f.thickness) for f in fls}) > 1:
        raise NanoposError(f"system '{s.name}': the physics XY plant needs two axes sharing one mechanism "
                           "([axis.*.flexure] kind = \"mechanism\", the same mechanism and thickness)")
    ins, outs = tuple(f.input for f in fls), tuple(f.output for f in fls)
    if not all(ins) or not all(outs):
        raise NanoposError("axes sharing a mechanism must each name their input and output port")
    return fls[0].mechanism, fls[0].thickness, ins, outs


@functools.lru_cache(maxsize=8)
def _compiled(mechanism: str, thickness: float | None):
    from nanopos.flexure import analysis as FA
    from nanopos.flexure import library as lib

    return FA.compile_description(mechanism if thickness is None else lib.description(mechanism, thickness))


def _equilibria(mechanism, thickness, ins, outs, points: np.ndarray):
    """FlexureModel of the nonlinear equilibria holding the outputs at ``points`` (B, 2) [m]."""
    from nanopos.flexure import analysis as FA

    return FA.linear_models(_compiled(mechanism, thickness), np.atleast_2d(points), op_inputs=list(ins),
                            op_outputs=list(outs))


@dataclass(frozen=True)
class ForceMap:
    """Polynomial fit F_j(X, Y) = sum c_ab (X/R)^a (Y/R)^b [N] of the actuator forces that hold the
    motion stage at (X, Y) in the nonlinear static equilibrium (one term list per actuator).

    Calling the map, ``fm(p)`` with ``p`` of shape (..., 2) [m], gives the fitted forces, shape
    (..., n_actuators) [N].

    Attributes
    ----------
    scale : float
        Normalising half-width R of the fit [m] (:data:`FORCE_MAP_RANGE`).
    terms : tuple of tuple of (int, int, float)
        Per actuator j, the kept terms ``(a, b, c_ab)``: exponents of X/R and Y/R and the
        coefficient [N].
    max_residual_n : float
        Largest absolute fit residual on the fitting grid [N].
    grid : numpy.ndarray, shape (P, 2)
        The fitting points (X, Y) [m].
    forces : numpy.ndarray, shape (P, 2)
        The equilibrium actuator forces at the fitting points [N].
    """

    scale: float                                  # R [m]
    terms: tuple[tuple[tuple[int, int, float], ...], ...]
    max_residual_n: float                         # on the fitting grid
    grid: np.ndarray = field(repr=False)          # (P, 2) fitting points [m]
    forces: np.ndarray = field(repr=False)        # (P, 2) equilibrium forces [N]

    def __call__(self, p: np.ndarray) -> np.ndarray:
        p = np.ascontiguousarray(np.asarray(p, float))
        flat = p.reshape(-1, 2)
        out = np.empty((flat.shape[0], len(self.terms)))
        a, b, c = self._packed
        _poly_kernel(flat, 1.0 / self.scale, a, b, c, np.zeros(len(self.terms)), np.zeros((len(self.terms), 2)),
                     np.zeros(2), out)
        return -out.reshape(p.shape[:-1] + (len(self.terms),))

    @functools.cached_property
    def _packed(self):
        """Terms as padded (n_out, T) arrays of exponents a, b and coefficients (0 for padding)."""
        T = max(len(t) for t in self.terms)
        a = np.zeros((len(self.terms), T), np.int64)
        b = np.zeros((len(self.terms), T), np.int64)
        c = np.zeros((len(self.terms), T))
        for j, t in enumerate(self.terms):
            for k, (ea, eb, cc) in enumerate(t):
                a[j, k], b[j, k], c[j, k] = ea, eb, cc
        return a, b, c


@njit(cache=True)
def _poly_kernel(p, inv_scale, ea, eb, coef, f0, K, p0, out):
    """out[i, j] = f0[j] + K[j] . (p[i] - p0) - sum_t coef[j, t] (p_x/R)^ea (p_y/R)^eb (one pass over samples)."""
    n = p.shape[0]
    nj, nt = coef.shape
    da = 0
    for j in range(nj):
        for t in range(nt):
            if ea[j, t] > da:
                da = ea[j, t]
            if eb[j, t] > da:
                da = eb[j, t]
    up = np.empty(da + 1)
    vp = np.empty(da + 1)
    for i in range(n):
        u = p[i, 0] * inv_scale
        v = p[i, 1] * inv_scale
        up[0] = 1.0
        vp[0] = 1.0
        for d in range(1, da + 1):
            up[d] = up[d - 1] * u
            vp[d] = vp[d - 1] * v
        dx = p[i, 0] - p0[0]
        dy = p[i, 1] - p0[1]
        for j in range(nj):
            acc = 0.0
            for t in range(nt):
                acc += coef[j, t] * up[ea[j, t]] * vp[eb[j, t]]
            out[i, j] = f0[j] + K[j, 0] * dx + K[j, 1] * dy - acc
    return out


@functools.lru_cache(maxsize=8)
def force_map(mechanism: str, thickness: float | None, ins: tuple[str, ...], outs: tuple[str, ...]) -> ForceMap:
    """Fit :class:`ForceMap` to the nonlinear equilibria on a square grid (FORCE_MAP_* constants).

    The grid is :data:`FORCE_MAP_POINTS` points per axis over +-:data:`FORCE_MAP_RANGE` [m]; the
    polynomial has total degree :data:`FORCE_MAP_DEGREE`, terms below :data:`FORCE_MAP_PRUNE_N`
    [N] dropped.  Cached per argument tuple.

    Parameters
    ----------
    mechanism : str
        Mechanism of the flexure (a bundled name such as ``xy`` or a mechanism ``.toml`` file).
    thickness : float or None
        Beam thickness of the mechanism's flexures [m]; None: the mechanism's own.
    ins : tuple of str
        Input (actuator) port names, one per axis.
    outs : tuple of str
        Output (measured position) port names, one per axis.

    Returns
    -------
    ForceMap
        The fitted map.
    """
    R = FORCE_MAP_RANGE
    g = np.linspace(-R, R, FORCE_MAP_POINTS)
    X, Y = np.meshgrid(g, g, indexing="ij")
    pts = np.column_stack([X.ravel(), Y.ravel()])
    F = _equilibria(mechanism, thickness, ins, outs, pts).equilibrium.load_scale
    idx = [(a, b) for a in range(FORCE_MAP_DEGREE + 1) for b in range(FORCE_MAP_DEGREE + 1 - a)]
    u, v = pts[:, 0] / R, pts[:, 1] / R
    A = np.column_stack([u ** a * v ** b for a, b in idx])
    terms, worst = [], 0.0
    for j in range(F.shape[1]):
        c, *_ = np.linalg.lstsq(A, F[:, j], rcond=None)
        keep = np.abs(c) > FORCE_MAP_PRUNE_N
        terms.append(tuple((a, b, float(cc)) for (a, b), cc, k in zip(idx, c, keep) if k))
        worst = max(worst, float(np.max(np.abs(A[:, keep] @ c[keep] - F[:, j]))))
    return ForceMap(R, tuple(terms), worst, pts, F)


@dataclass
class Linearisation:
    """The composed plant linearised at one scheduling point.

    ``plant``: the twin's :class:`PlantModel` (incremental about the point); ``force`` (2,) [N],
    ``current`` (2,) [A], ``command`` (2,) [V]: what holds the point; ``z`` (n,): the mechanism's
    reduced coordinates there [m]; ``stiffness`` (2, 2) [N/m]: inverse static compliance
    (actuator forces -> motion-stage outputs) of the linear model; ``modes_hz``: undamped modes;
    ``shape`` (n, 2): the model's static coordinates per output displacement, K^-1 Bm stiffness;
    ``c_out`` (2, n): outputs of the coordinates.  Plant state order: [i (n_elec), z (n), z' (n)].

    Attributes
    ----------
    point : numpy.ndarray, shape (2,)
        The scheduling point (X0, Y0) [m].
    plant : PlantModel
        The twin's plant, incremental about ``point``.
    force : numpy.ndarray, shape (2,)
        Actuator forces F0 that hold the point [N].
    current : numpy.ndarray, shape (2,)
        Coil currents i0 = F0 / K_t that hold the point [A].
    command : numpy.ndarray, shape (2,)
        Amplifier commands u0 = i0 / G that hold the point [V] (G: amplifier gain [A/V]).
    z : numpy.ndarray, shape (n,)
        The mechanism's reduced coordinates at the equilibrium.
    stiffness : numpy.ndarray, shape (2, 2)
        Inverse static compliance (actuator forces -> motion-stage outputs) [N/m].
    modes_hz : numpy.ndarray, shape (n,)
        Undamped natural frequencies at the point [Hz], ascending.
    n_elec : int
        Number of electrical (amplifier) states at the head of the plant state.
    shape : numpy.ndarray, shape (n, 2)
        Static coordinates per output displacement, K^-1 Bm ``stiffness``.
    c_out : numpy.ndarray, shape (2, n)
        Output (position) rows of the coordinates.
    """

    point: np.ndarray
    plant: PlantModel
    force: np.ndarray
    current: np.ndarray
    command: np.ndarray
    z: np.ndarray
    stiffness: np.ndarray
    modes_hz: np.ndarray
    n_elec: int
    shape: np.ndarray
    c_out: np.ndarray


class XYPhysics:
    """The physics-composed XY plant of a system (default: the bundled ``xy``), scheduled on (X, Y)."""

    def __init__(self, system=None):
        s = _system(system)
        if s.amplifier_mode != "current":
            raise NanoposError(f"system '{s.name}': the physics XY twin models a current-mode drive "
                               f"(amplifier_mode = \"current\"), got '{s.amplifier_mode}'")
        self.system = s
        self.mechanism, self.thickness, self.inputs, self.outputs = _ports(s)
        self.kt = np.array([a.actuator["force_constant"] for a in s.axes])
        self.gain = float(s.electronics["amplifier_gain"])
        self._cache: dict[tuple[float, float], Linearisation] = {}
        self._f0: dict[tuple[float, float], np.ndarray] = {}     # fitted static force at each point [N]

    @property
    def force_map(self) -> ForceMap:
        return force_map(self.mechanism, self.thickness, self.inputs, self.outputs)

    def static_force(self, p) -> np.ndarray:
        """Actuator forces [N] holding the motion stage at ``p`` (..., 2) [m] (nonlinear equilibrium, fitted)."""
        return self.force_map(p)

    def linearise(self, point=(0.0, 0.0)) -> Linearisation:
        """The composed plant at the nonlinear equilibrium of ``point`` (X, Y) [m] (cached)."""
        p = np.asarray(point, float).reshape(2)
        if not np.all(np.isfinite(p)):
            raise NanoposError(f"scheduling point must be finite (X, Y) [m], got {point!r}")
        key = (float(p[0]), float(p[1]))
        if key in self._cache:
            return self._cache[key]
        names = [a.name for a in self.system.axes]
        s2 = self.system.with_values({f"axis.{names[0]}.flexure.operating_point": key[0],
                                      f"axis.{names[1]}.flexure.operating_point": key[1]})
        pm = compose.plant_model(s2, "physics")
        fm = _equilibria(self.mechanism, self.thickness, self.inputs, self.outputs, p[None])
        cm = fm.compiled
        F0 = fm.equilibrium.load_scale[0]
        z0 = fm.equilibrium.q[0, cm.ind] if getattr(cm, "ind", None) is not None else fm.equilibrium.q[0]
        M, D, K, Bm, Cm = compose.shared_mechanism(s2)
        if z0.size != M.shape[0]:
            raise NanoposError("internal: reduced coordinates of the equilibrium do not match the model")
        comp = Cm @ np.linalg.solve(K, Bm)
        stiff = np.linalg.inv(comp)
        from nanopos.flexure import analysis as FA

        f_modes, _ = FA.modes(fm.lin)
        i0 = F0 / self.kt
        coupling = float(abs(comp[0, 1]) / abs(comp[1, 1])) if comp[1, 1] else 0.0
        info = dict(pm.info)
        info.update({"coupling": coupling, "coupling_source": "mechanism (static |G_xy(0)/G_yy(0)|)",
                     "schedule_point_m": [key[0], key[1]], "fidelity": "physics"})
        plant = PlantModel(sys=pm.sys, nch=2, drive="current", kt0=pm.kt0, kt_poly=pm.kt_poly, fr_poly=pm.fr_poly,
                           coil_resistance=pm.coil_resistance, coil_inductance=pm.coil_inductance,
                           back_emf=pm.back_emf,
                           description=(f"XY mechanism + voice coils + current drive (physics) at "
                                        f"({key[0] * 1e3:g}, {key[1] * 1e3:g}) mm"), info=info)
        lin = Linearisation(point=p.copy(), plant=plant, force=F0.copy(), current=i0, command=i0 / self.gain,
                            z=z0.copy(), stiffness=stiff, modes_hz=f_modes[0].copy(),
                            n_elec=pm.sys.nstates - 2 * M.shape[0], shape=np.linalg.solve(K, Bm) @ stiff,
                            c_out=np.asarray(Cm, float))
        self._cache[key] = lin
        return lin

    def correction(self, p: np.ndarray, lin: Linearisation) -> np.ndarray:
        """dF(p) = F_lin(p) - F_nl(p) [N], (N, 2): the actuator force that makes the model linearised at
        ``lin.point`` hold p where the nonlinear equilibrium does (zero at the point itself).

        Parameters
        ----------
        p : numpy.ndarray, shape (N, 2)
            Motion-stage positions (X, Y) [m] (anything that reshapes to (N, 2)).
        lin : Linearisation
            The linearisation the correction is for (its ``point`` and ``stiffness``).

        Returns
        -------
        numpy.ndarray, shape (N, 2)
            The correction force per actuator [N].
        """
        p = np.ascontiguousarray(np.asarray(p, float).reshape(-1, 2))
        fm = self.force_map
        a, b, c = fm._packed
        key = (float(lin.point[0]), float(lin.point[1]))
        f0 = self._f0.get(key)
        if f0 is None:       # the same polynomial evaluated once per point (re-scheduling calls this per call)
            f0 = self._f0[key] = fm(lin.point[None])[0]
        out = np.empty((p.shape[0], 2))
        _poly_kernel(p, 1.0 / fm.scale, a, b, c, f0, np.ascontiguousarray(lin.stiffness), lin.point.astype(float), out)
        return out

    def drive_offsets(self, p: np.ndarray, lin: Linearisation) -> tuple[np.ndarray, np.ndarray]:
        """What the twin adds along a trajectory ``p`` (N, 2) [m] when linearised at ``lin``:
        (amplifier-input offset [V] = dF/(K_t G) - u0, coil-current offset [A] = i0 - dF/K_t).

        The first enters at the amplifier input (the model is incremental about the point; dF acts
        as an actuator force); the second turns the model's amplifier state back into the coil current.

        Parameters
        ----------
        p : numpy.ndarray, shape (N, 2)
            Trajectory estimate (X, Y) [m].
        lin : Linearisation
            The linearisation in use.

        Returns
        -------
        amp : numpy.ndarray, shape (N, 2)
            Amplifier-input offset dF/(K_t G) - u0 [V].
        cur : numpy.ndarray, shape (N, 2)
            Coil-current offset i0 - dF/K_t [A].
        """
        dF = self.correction(p, lin)
        g = 1.0 / (self.kt * self.gain)
        amp = dF * g
        amp -= lin.command
        cur = dF * (-1.0 / self.kt)
        cur += lin.current
        return amp, cur


    # ------------------------------------------------------------------ state across schedules
    def _split(self, x: np.ndarray, lin: Linearisation):
        """Plant state relative to ``lin`` -> (output position p [m], dynamic coordinates d, z', coil current [A]).

        The coordinates are split into the model's static shape for the present output position and a
        dynamic remainder d (zero at rest); the coil current is the amplifier state less the static
        correction the twin feeds through it."""
        ne, n = lin.n_elec, lin.z.size
        i, z, v = x[:ne], x[ne:ne + n], x[ne + n:]
        p = lin.point + lin.c_out @ z
        d = z - lin.shape @ (p - lin.point)
        i_coil = i + lin.current - self.correction(p[None], lin)[0] / self.kt
        return p, d, v, i_coil

    def _join(self, p, d, v, i_coil, lin: Linearisation) -> np.ndarray:
        ne, n = lin.n_elec, lin.z.size
        x = np.empty(ne + 2 * n)
        x[:ne] = i_coil - lin.current + self.correction(np.asarray(p, float)[None], lin)[0] / self.kt
        x[ne:ne + n] = lin.shape @ (np.asarray(p, float) - lin.point) + d
        x[ne + n:] = v
        return x

    def map_state(self, x: np.ndarray, old: Linearisation, new: Linearisation) -> np.ndarray:
        """Carry a plant state (physical coordinates) from the linearisation ``old`` to ``new``: the same
        output position, velocities, dynamic remainder and coil current (see :meth:`_split`).

        Parameters
        ----------
        x : numpy.ndarray, shape (n_elec + 2 n,)
            Plant state relative to ``old``, ordered [i (n_elec), z (n), z' (n)].
        old : Linearisation
            The linearisation ``x`` belongs to.
        new : Linearisation
            The linearisation to carry it to.

        Returns
        -------
        numpy.ndarray, shape (n_elec + 2 n,)
            The plant state relative to ``new``.
        """
        return self._join(*self._split(np.asarray(x, float), old), new)

    def rest_state(self, lin: Linearisation) -> np.ndarray:
        """The state of ``lin`` at rest at (0, 0) with no coil current (physical coordinates)."""
        n = lin.z.size
        return self._join(np.zeros(2), np.zeros(n), np.zeros(n), np.zeros(lin.n_elec), lin)


def snap(point, step: float) -> tuple[float, float]:
    """``point`` rounded to a grid of ``step`` [m] (0: unchanged).

    Parameters
    ----------
    point : array_like, shape (2,)
        The point (X, Y) [m].
    step : float
        Grid step [m]; 0 (or negative) leaves the point unchanged.

    Returns
    -------
    tuple of float
        The snapped point (X, Y) [m].
    """
    p = np.asarray(point, float).reshape(2)
    if step > 0:
        p = np.round(p / step) * step
    return (float(p[0]) + 0.0, float(p[1]) + 0.0)


# --------------------------------------------------------------------------- analysis helpers
def siso(lin: Linearisation, output: int, input: int) -> control.StateSpace:
    """Command of axis ``input`` [V] -> position of axis ``output`` [m] (non-minimal state space).

    Parameters
    ----------
    lin : Linearisation
        The linearisation.
    output : int
        Index of the axis whose position is the output (0: X, 1: Y).
    input : int
        Index of the axis whose amplifier command is the input (0: X, 1: Y).

    Returns
    -------
    control.StateSpace
        The path, command [V] -> position [m].
    """
    return lin.plant.position_tf(output, input)


def pole_zero_structure(system=None, point=(0.0, 0.0), output: int = 1, input: int = 1,
                        rel_tol: float = 1e-6) -> dict:
    """Minimal modes and zeros of one mechanical path at ``point`` (the amplifier pole aside).

    Modes of equal frequency (the symmetric mechanism's degenerate groups) act as one: the group's
    residues are summed, groups with a zero sum are unobservable/uncontrollable from this pair and
    are dropped together with as many coinciding zeros (relative tolerance ``rel_tol``).  Damping
    D = beta K: mode damping zeta = beta w / 2, zeros from s^2 - beta mu s - mu = 0.
    Returns modes [{f_hz, zeta, residue}], zeros [{f_hz, zeta}] (complex ones: upper half; NMP
    zeros have zeta < 0), the DC compliance [m/N] and the 'mass line' c M^-1 b [1/kg].

    Parameters
    ----------
    system : System or str or path, optional
        The system (a :class:`~nanopos.system.System`, bundled name or file); None: the bundled
        ``xy``.
    point : array_like, shape (2,), default (0, 0)
        Operating point (X, Y) [m].
    output : int, default 1
        Index of the output axis (0: X, 1: Y).
    input : int, default 1
        Index of the input (actuator) axis (0: X, 1: Y).
    rel_tol : float, default 1e-6
        Relative tolerance for equal mode frequencies (and, times 1e3, for cancelling zeros).

    Returns
    -------
    dict
        ``point_m`` [m]; ``input``, ``output``: port names; ``modes``: list of ``{f_hz [Hz],
        zeta, residue [1/kg]}``; ``zeros``: list of ``{f_hz [Hz], zeta}``, ascending;
        ``compliance_m_per_n`` [m/N]; ``mass_line_per_kg`` [1/kg]; ``damping_beta_s`` [s].
    """
    from nanopos.flexure import analysis as FA

    ph = XYPhysics(system)
    s = ph.system
    beta = s.axes[0].flexure["damping_beta"]
    fm = _equilibria(ph.mechanism, ph.thickness, ph.inputs, ph.outputs, np.asarray(point, float)[None])
    b, c = fm.siso(ph.inputs[input], ph.outputs[output])
    f, r = FA.residues(fm.lin, b, c)
    f, r = f[0], r[0]
    mu = FA.zeros_mu(fm.lin, b, c)[0]
    mu = mu[np.isfinite(mu.real)]
    zf = np.sqrt(np.abs(mu)) / TWO_PI
    groups: list[list[int]] = []
    for i in np.argsort(f):
        if groups and abs(f[i] - f[groups[-1][0]]) <= rel_tol * max(f[i], 1e-12):
            groups[-1].append(i)
        else:
            groups.append([i])
    rmax = float(np.max(np.abs(r)))
    used = np.zeros(len(mu), bool)

    def cancel(freq: float, count: int) -> None:
        for _ in range(count):
            cand = [k for k in range(len(mu)) if not used[k] and abs(mu[k].imag) <= 1e-9 * abs(mu[k])
                    and mu[k].real < 0 and abs(zf[k] - freq) <= 1e3 * rel_tol * freq]
            if not cand:
                return
            used[min(cand, key=lambda k: abs(zf[k] - freq))] = True

    modes = []
    for g in groups:
        fg = float(np.mean(f[g]))
        rg = float(np.sum(r[g]))
        if abs(rg) <= 1e-9 * rmax:
            cancel(fg, len(g))
            continue
        cancel(fg, len(g) - 1)
        w = TWO_PI * fg
        modes.append({"f_hz": fg, "zeta": beta * w / 2, "residue": rg})
    zeros = []
    for k in np.nonzero(~used)[0]:
        roots = FA.damped_zeros(np.array([mu[k]]), beta)
        for z in roots:
            if z.imag > 0 or (abs(z.imag) <= 1e-9 * abs(z) and z.real > 0):
                zeros.append({"f_hz": float(abs(z) / TWO_PI), "zeta": float(-z.real / abs(z)) if abs(z) else 1.0})
    zeros.sort(key=lambda d: d["f_hz"])
    lin = fm.lin
    comp = float(c[0] @ np.linalg.solve(lin.K[0], b[0]))
    mass_line = float(c[0] @ np.linalg.solve(lin.M[0], b[0]))
    return {"point_m": [float(x) for x in point], "input": ph.inputs[input], "output": ph.outputs[output],
            "modes": modes, "zeros": zeros, "compliance_m_per_n": comp, "mass_line_per_kg": mass_line,
            "damping_beta_s": beta}


def eq52_spec(system=None):
    """The identified plant of the system's Y axis (Eq. (5.2) for the bundled ``xy``) as a TF spec."""
    s = _system(system)
    a = s.axis(1)
    if a.plant is None:
        return None
    return compose.tf_spec(a.plant, f"axis.{a.name}.plant")
