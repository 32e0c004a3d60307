"""Checks of the scheduled physics XY plant that run its sampled loop (issue 11).

:func:`scheduling_errors` measures the twin's method (linearised at the scheduling point plus a
static force correction, :mod:`nanopos.plant.xy_physical`) against the mechanism's nonlinear
equilibrium and modes; :func:`closed_loop_radius` and :func:`stability_boundary` give the
spectral radius of the sampled C_yy loop over the X-Y operating range.  They use the twin's
engine discretisation (:mod:`nanopos.sim.engine`), so they live in the simulation layer.
"""

from __future__ import annotations

import numpy as np

from nanopos.plant import compose
from nanopos.plant.xy_physical import SCHEDULE_STEP, TWO_PI, XYPhysics, _equilibria, force_map, snap


def scheduling_errors(system=None, points=None, step: float = SCHEDULE_STEP) -> dict:
    """Error of the twin's method against the nonlinear equilibrium and its modes at ``points``
    (default: the eight points of the +-5 mm square's edges and corners).

    * ``static``: for each point P, the actuator force the twin needs to hold P (linear model at
      (0, 0) plus the fitted correction) minus the nonlinear equilibrium force; also without the
      correction (a model linearised at (0, 0) alone) and the position error that implies.
    * ``modes_scheduled``: max |f_twin - f_nl| [Hz] with the twin scheduled at P (the modes of the
      sampled plant, from its discrete eigenvalues, against nanopos.flexure's at P).
    * ``modes_at_origin``: the modes at P against those the twin uses when scheduled at (0, 0), i.e.
      the error when a call's trajectory reaches P but its mean stays at the centre.

    Parameters
    ----------
    system : System or str or path, optional
        The system (a :class:`~nanopos.system.System`, bundled name or file); None: the bundled
        ``xy``.
    points : array_like, shape (P, 2), optional
        Points (X, Y) [m]; default the eight points above (5 mm from the centre).
    step : float, default SCHEDULE_STEP
        Scheduling grid step [m].  Not used by the computation: each point is linearised
        exactly where it is.

    Returns
    -------
    dict
        ``points``: one dict per point with ``point_mm`` [mm], ``force_nl_n`` [N],
        ``static_force_error_n`` [N], ``static_force_error_uncorrected_n`` [N],
        ``position_error_uncorrected_um`` [um], ``modes_nl_hz`` [Hz],
        ``modes_scheduled_max_error_hz`` [Hz] and ``modes_at_origin_error_hz`` [Hz];
        ``force_map_fit_residual_n`` [N]; ``modes_origin_hz`` [Hz].
    """
    from nanopos.sim.engine import zoh_matrices

    ph = XYPhysics(system)
    if points is None:
        r = 5e-3
        points = [(r, 0), (-r, 0), (0, r), (0, -r), (r, r), (-r, r), (r, -r), (-r, -r)]
    P = np.asarray(points, float)
    fm = _equilibria(ph.mechanism, ph.thickness, ph.inputs, ph.outputs, P)
    F_nl = fm.equilibrium.load_scale
    lin0 = ph.linearise((0.0, 0.0))
    comp0 = np.linalg.inv(lin0.stiffness)
    F_lin0 = lin0.force + (P - lin0.point) @ lin0.stiffness.T
    F_twin = F_lin0 - ph.correction(P, lin0)
    from nanopos.flexure import analysis as FA

    f_true, _ = FA.modes(fm.lin)
    dt = ph.system.dt
    out = []
    for j, p in enumerate(P):
        lin = ph.linearise(snap(p, 0.0))
        Ad = zoh_matrices(lin.plant.sys, dt)[0]
        lam = np.log(np.linalg.eigvals(Ad).astype(complex)) / dt
        w = np.sort(np.abs(lam[lam.imag > 1e-6]))
        f_twin = w[:f_true.shape[1]] / TWO_PI if w.size >= f_true.shape[1] else w / TWO_PI
        d_lin = (F_lin0[j] - F_nl[j]) @ comp0.T
        out.append({
            "point_mm": [float(p[0] * 1e3), float(p[1] * 1e3)],
            "force_nl_n": [float(x) for x in F_nl[j]],
            "static_force_error_n": float(np.max(np.abs(F_twin[j] - F_nl[j]))),
            "static_force_error_uncorrected_n": float(np.max(np.abs(F_lin0[j] - F_nl[j]))),
            "position_error_uncorrected_um": float(np.max(np.abs(d_lin)) * 1e6),
            "modes_nl_hz": [float(x) for x in f_true[j]],
            "modes_scheduled_max_error_hz": float(np.max(np.abs(f_twin - f_true[j]))),
            "modes_at_origin_error_hz": [float(x) for x in (lin0.modes_hz - f_true[j])],
        })
    return {"points": out, "force_map_fit_residual_n": ph.force_map.max_residual_n,
            "modes_origin_hz": [float(x) for x in lin0.modes_hz]}


def closed_loop_radius(system=None, point=(0.0, 0.0), controllers=None) -> tuple[float, float]:
    """Spectral radius of the sampled MIMO loop (ZOH plant at ``point``, Tustin controllers, no
    delay, the twin's timing) and the frequency [Hz] of its largest pole: radius < 1 is stable.

    ``controllers``: one per axis (default: the system's, C_yy of Eq. (5.3) on both for ``xy``).

    Parameters
    ----------
    system : System or str or path, optional
        The system (a :class:`~nanopos.system.System`, bundled name or file); None: the bundled
        ``xy``.
    point : array_like, shape (2,), default (0, 0)
        Operating point (X, Y) [m] the plant is linearised at.
    controllers : sequence of control LTI, optional
        One SISO controller per axis (continuous: Tustin at the loop rate; or discrete at it).

    Returns
    -------
    radius : float
        Largest |pole| of the sampled loop (< 1: stable).
    f_hz : float
        Frequency of that pole [Hz].
    """
    from nanopos.sim.engine import block_diag_ss, closed_loop_spectral_radius, discrete_controller, zoh_matrices

    ph = XYPhysics(system)
    s = ph.system
    ctrls = controllers if controllers is not None else [compose.controller(s, j) for j in range(2)]
    Ac, Bc, Cc, Dc = block_diag_ss([discrete_controller(c, s.dt) for c in ctrls])
    lin = ph.linearise(snap(point, 0.0))
    Ap, Bp, Cp, _ = zoh_matrices(lin.plant.sys, s.dt)
    return closed_loop_spectral_radius(Ap, Bp, Cp, Ac, Bc, Cc, Dc, 2, 0, s.rate_hz)


def stability_boundary(system=None, direction=(0.0, 1.0), r_max: float = 5e-3, step: float = 0.5e-3,
                       tol: float = 5e-6, controllers=None) -> float:
    """Smallest distance [m] from (0, 0) along ``direction`` where the sampled loop of
    :func:`closed_loop_radius` becomes unstable (grid of ``step``, then bisection); nan if it stays
    stable up to ``r_max``.

    Parameters
    ----------
    system : System or str or path, optional
        The system (a :class:`~nanopos.system.System`, bundled name or file); None: the bundled
        ``xy``.
    direction : array_like, shape (2,), default (0, 1)
        Direction (X, Y) from the centre (normalised here; any length).
    r_max : float, default 5e-3
        Largest distance searched [m].
    step : float, default 0.5e-3
        Grid step of the search [m].
    tol : float, default 5e-6
        Width the bisection stops at [m].
    controllers : sequence of control LTI, optional
        One controller per axis (see :func:`closed_loop_radius`); default the system's.

    Returns
    -------
    float
        The distance [m] (0 if unstable at the centre), or nan.
    """
    d = np.asarray(direction, float)
    d = d / np.linalg.norm(d)

    def unstable(r: float) -> bool:
        return closed_loop_radius(system, tuple(r * d), controllers)[0] >= 1.0

    grid = np.arange(0.0, r_max + step / 2, step)
    prev = 0.0
    for r in grid:
        if unstable(float(r)):
            if r == 0:
                return 0.0
            lo, hi = prev, float(r)
            while hi - lo > tol:
                mid = 0.5 * (lo + hi)
                lo, hi = (lo, mid) if unstable(mid) else (mid, hi)
            return hi
        prev = float(r)
    return float("nan")
