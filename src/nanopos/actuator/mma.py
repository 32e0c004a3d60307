"""Lumped-parameter MMA model of §2.2.1, Eqs. (2.1)-(2.7), the dynamic actuator constant
beta, its map over the dimensional proportions (Fig. 2.6 analog) and a constrained optimiser
of the proportions (Eqs. (2.10), (2.11)).

Symbols (Fig. 2.3): l_m magnet length, l_p pole (flux path) length, r_m magnet radius, t_m
radial air-gap thickness (all filled by coil, assumption 4), alpha a geometric scale factor,
B_r remanence [T], d wire diameter [m], rho_c coil resistivity [ohm m], rho_m magnet density
[kg/m^3].  Eq. (2.3)-(2.4) count one d x d square per wire, i.e. a copper fill of pi/4;
``copper_fill`` rescales beta by sqrt(4 f / pi) (K_t ~ N, R ~ N).
All inputs and outputs in SI units; functions broadcast over numpy arrays.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from nanopos.errors import NanoposError

MU0 = 4e-7 * math.pi
LUMPED_FILL = math.pi / 4


def magnetomotive_force(remanence, magnet_length, alpha=1.0, mu_m=MU0):
    """F_m = alpha B_r l_m / mu_m [A], Eq. (2.1).

    Parameters
    ----------
    remanence : float or array_like
        Magnet remanence B_r [T].
    magnet_length : float or array_like
        Magnet length l_m [m].
    alpha : float
        Geometric scale factor α [-].
    mu_m : float
        Magnet permeability μ_m [H/m] (default μ0).

    Returns
    -------
    numpy.ndarray
        F_m [A].
    """
    return alpha * np.asarray(remanence) * np.asarray(magnet_length) / mu_m


def magnet_reluctance(magnet_length, magnet_radius, alpha=1.0, mu_m=MU0):
    """R_m = l_m / (pi alpha mu_m r_m^2) [1/H], Eq. (2.1).

    Parameters
    ----------
    magnet_length : float or array_like
        Magnet length l_m [m].
    magnet_radius : float or array_like
        Magnet radius r_m [m].
    alpha : float
        Geometric scale factor α [-].
    mu_m : float
        Magnet permeability μ_m [H/m] (default μ0).

    Returns
    -------
    numpy.ndarray
        R_m [1/H].
    """
    return np.asarray(magnet_length) / (math.pi * alpha * mu_m * np.asarray(magnet_radius) ** 2)


def gap_reluctance(pole_length, magnet_radius, gap_thickness, alpha=1.0):
    """R_g = ln(1 + t_m/r_m) / (2 pi alpha mu0 l_p) [1/H], Eq. (2.1).

    Parameters
    ----------
    pole_length : float or array_like
        Pole (coil) length l_p [m].
    magnet_radius : float or array_like
        Magnet radius r_m [m].
    gap_thickness : float or array_like
        Gap (coil) thickness t_m [m].
    alpha : float
        Geometric scale factor α [-].

    Returns
    -------
    numpy.ndarray
        R_g [1/H].
    """
    return np.log1p(np.asarray(gap_thickness) / np.asarray(magnet_radius)) / (
        2 * math.pi * alpha * MU0 * np.asarray(pole_length))


def flux(mmf, magnet_rel, gap_rel):
    """phi = F_m / (R_m + 2 R_g) [Wb], Eq. (2.2).

    Parameters
    ----------
    mmf : float or array_like
        Magnetomotive force F_m [A].
    magnet_rel : float or array_like
        Magnet reluctance R_m [1/H].
    gap_rel : float or array_like
        Gap reluctance R_g [1/H].

    Returns
    -------
    numpy.ndarray
        φ [Wb].
    """
    return np.asarray(mmf) / (np.asarray(magnet_rel) + 2 * np.asarray(gap_rel))


def gap_flux_density(phi, pole_length, magnet_radius, gap_thickness, alpha=1.0):
    """B_g = phi / (2 pi alpha^2 l_p (r_m + t_m/2)) [T], Eq. (2.2).

    Parameters
    ----------
    phi : float or array_like
        Magnetic flux φ [Wb].
    pole_length : float or array_like
        Pole (coil) length l_p [m].
    magnet_radius : float or array_like
        Magnet radius r_m [m].
    gap_thickness : float or array_like
        Gap (coil) thickness t_m [m].
    alpha : float
        Geometric scale factor α [-].

    Returns
    -------
    numpy.ndarray
        B_g [T].
    """
    return np.asarray(phi) / (2 * math.pi * alpha ** 2 * np.asarray(pole_length)
                              * (np.asarray(magnet_radius) + np.asarray(gap_thickness) / 2))


def actuator_force(current, phi, gap_thickness, wire_diameter, alpha=1.0):
    """F = i phi 2 alpha t_m / d^2 [N], Eq. (2.3) (two coils, d x d per wire).

    Parameters
    ----------
    current : float or array_like
        Coil current i [A].
    phi : float or array_like
        Magnetic flux φ [Wb].
    gap_thickness : float or array_like
        Gap (coil) thickness t_m [m].
    wire_diameter : float or array_like
        Wire diameter d [m].
    alpha : float
        Geometric scale factor α [-].

    Returns
    -------
    numpy.ndarray
        F [N].
    """
    return np.asarray(current) * np.asarray(phi) * 2 * alpha * np.asarray(gap_thickness) / np.asarray(
        wire_diameter) ** 2


def coil_power(current, resistivity, pole_length, magnet_radius, gap_thickness, wire_diameter, alpha=1.0):
    """P = i^2 rho_c 16 alpha^3 l_p t_m (r_m + t_m/2) / d^4 [W], Eq. (2.4).

    Parameters
    ----------
    current : float or array_like
        Coil current i [A].
    resistivity : float
        Coil resistivity ρ_c [Ω·m].
    pole_length : float or array_like
        Pole (coil) length l_p [m].
    magnet_radius : float or array_like
        Magnet radius r_m [m].
    gap_thickness : float or array_like
        Gap (coil) thickness t_m [m].
    wire_diameter : float or array_like
        Wire diameter d [m].
    alpha : float
        Geometric scale factor α [-].

    Returns
    -------
    numpy.ndarray
        P [W].
    """
    return np.asarray(current) ** 2 * resistivity * 16 * alpha ** 3 * np.asarray(pole_length) * np.asarray(
        gap_thickness) * (np.asarray(magnet_radius) + np.asarray(gap_thickness) / 2) / np.asarray(
        wire_diameter) ** 4


def moving_mass(magnet_density, magnet_radius, magnet_length, alpha=1.0):
    """m_a = rho_m pi alpha^3 r_m^2 l_m [kg], Eq. (2.5).

    Parameters
    ----------
    magnet_density : float or array_like
        Magnet density ρ_m [kg/m³].
    magnet_radius : float or array_like
        Magnet radius r_m [m].
    magnet_length : float or array_like
        Magnet length l_m [m].
    alpha : float
        Geometric scale factor α [-].

    Returns
    -------
    numpy.ndarray
        m_a [kg].
    """
    return np.asarray(magnet_density) * math.pi * alpha ** 3 * np.asarray(magnet_radius) ** 2 * np.asarray(
        magnet_length)


def beta_from_constants(force_constant, resistance, mass):
    """beta = K_t / (sqrt(R) sqrt(m_a)) [sqrt(Hz)], Eq. (2.7).

    Parameters
    ----------
    force_constant : float or array_like
        Force constant K_t [N/A].
    resistance : float or array_like
        Coil resistance R [Ω], > 0.
    mass : float or array_like
        Moving mass m_a [kg], > 0.

    Returns
    -------
    numpy.ndarray
        β [sqrt(Hz)].

    Raises
    ------
    NanoposError
        If ``resistance`` or ``mass`` is not positive.
    """
    kt, R, m = (np.asarray(v, dtype=float) for v in (force_constant, resistance, mass))
    if np.any(R <= 0) or np.any(m <= 0):
        raise NanoposError("resistance and moving mass must be positive")
    return kt / np.sqrt(R * m)


def beta_closed_form(remanence, magnet_length, pole_length, magnet_radius, gap_thickness,
                     resistivity, magnet_density, copper_fill=LUMPED_FILL):
    """beta [sqrt(Hz)] from Eq. (2.6); independent of alpha, d and i.

    Parameters
    ----------
    remanence : float or array_like
        Magnet remanence B_r [T].
    magnet_length : float or array_like
        Magnet length l_m [m].
    pole_length : float or array_like
        Pole (coil) length l_p [m].
    magnet_radius : float or array_like
        Magnet radius r_m [m].
    gap_thickness : float or array_like
        Gap (coil) thickness t_m [m].
    resistivity : float
        Coil resistivity ρ_c [Ω·m].
    magnet_density : float or array_like
        Magnet density ρ_m [kg/m³].
    copper_fill : float
        Copper fill factor [-] (β scales with sqrt(fill/LUMPED_FILL)).

    Returns
    -------
    numpy.ndarray
        β [sqrt(Hz)] (broadcast shape).
    """
    lm, lp, rm, tm = (np.asarray(v, dtype=float) for v in (magnet_length, pole_length, magnet_radius,
                                                            gap_thickness))
    den = lm * lp / rm ** 2 + np.log1p(tm / rm)
    root = np.sqrt(math.pi * lm * lp * tm / (4 * resistivity * magnet_density * rm ** 2 * (rm + tm / 2)))
    return np.asarray(remanence) / den * root * np.sqrt(copper_fill / LUMPED_FILL)


def beta_lumped(remanence, magnet_length, pole_length, magnet_radius, gap_thickness, resistivity,
                magnet_density, alpha=1.0, wire_diameter=0.455e-3, current=1.0, copper_fill=LUMPED_FILL):
    """beta = F / sqrt(P m_a) [sqrt(Hz)] composed from Eqs. (2.1)-(2.5) step by step.

    Parameters
    ----------
    remanence : float or array_like
        Magnet remanence B_r [T].
    magnet_length : float or array_like
        Magnet length l_m [m].
    pole_length : float or array_like
        Pole (coil) length l_p [m].
    magnet_radius : float or array_like
        Magnet radius r_m [m].
    gap_thickness : float or array_like
        Gap (coil) thickness t_m [m].
    resistivity : float
        Coil resistivity ρ_c [Ω·m].
    magnet_density : float or array_like
        Magnet density ρ_m [kg/m³].
    alpha : float
        Geometric scale factor α [-].
    wire_diameter : float or array_like
        Wire diameter d [m].
    current : float or array_like
        Coil current i [A].
    copper_fill : float
        Copper fill factor [-] (β scales with sqrt(fill/LUMPED_FILL)).

    Returns
    -------
    numpy.ndarray
        β [sqrt(Hz)].
    """
    fm = magnetomotive_force(remanence, magnet_length, alpha)
    phi = flux(fm, magnet_reluctance(magnet_length, magnet_radius, alpha),
               gap_reluctance(pole_length, magnet_radius, gap_thickness, alpha))
    F = actuator_force(current, phi, gap_thickness, wire_diameter, alpha)
    P = coil_power(current, resistivity, pole_length, magnet_radius, gap_thickness, wire_diameter, alpha)
    m = moving_mass(magnet_density, magnet_radius, magnet_length, alpha)
    return F / np.sqrt(P * m) * np.sqrt(copper_fill / LUMPED_FILL)


def beta_scaling_spread(alphas, **kw) -> float:
    """Relative spread (max - min)/mean of beta_lumped over scale factors ``alphas`` (Eq. 2.6: 0).

    Parameters
    ----------
    alphas : float or array_like
        Geometric scale factors α [-].
    **kw
        The other keyword arguments of :func:`beta_lumped` (SI units).

    Returns
    -------
    float
        Relative spread [-].
    """
    b = np.array([beta_lumped(alpha=a, **kw) for a in np.atleast_1d(alphas)])
    return float((b.max() - b.min()) / b.mean())


def beta_map(magnet_radius, gap_thickness, magnet_length, pole_length, remanence=1.45,
             resistivity=1.72e-8, magnet_density=7500.0, copper_fill=LUMPED_FILL):
    """beta [sqrt(Hz)] on a grid of magnet radius x coil thickness [m] (Fig. 2.6 analog).

    Returns an array of shape (len(gap_thickness), len(magnet_radius)).

    Parameters
    ----------
    magnet_radius : array_like
        Magnet radii r_m [m], shape (R,).
    gap_thickness : array_like
        Coil (gap) thicknesses t_m [m], shape (T,).
    magnet_length : float
        Magnet length l_m [m].
    pole_length : float
        Pole (coil) length l_p [m].
    remanence : float
        Magnet remanence B_r [T].
    resistivity : float
        Coil resistivity ρ_c [Ω·m].
    magnet_density : float
        Magnet density ρ_m [kg/m³].
    copper_fill : float
        Copper fill factor [-].

    Returns
    -------
    numpy.ndarray
        β [sqrt(Hz)], shape (T, R).
    """
    R, T = np.meshgrid(np.asarray(magnet_radius, dtype=float), np.asarray(gap_thickness, dtype=float))
    return beta_closed_form(remanence, magnet_length, pole_length, R, T, resistivity, magnet_density,
                            copper_fill)


def min_magnet_length(stroke: float, coil_separation: float) -> float:
    """l_m >= 2 Delta_0 + l_g [m], Eq. (2.10).

    Parameters
    ----------
    stroke : float
        Stroke Δ0 (one side) [m].
    coil_separation : float
        Coil separation l_g [m].

    Returns
    -------
    float
        Smallest magnet length [m].
    """
    return 2 * stroke + coil_separation


def min_coil_length(stroke: float, magnet_radius) -> float:
    """l_c >= 2 Delta_0 + r_m [m], Eq. (2.11) (flux path width ~ magnet radius).

    Parameters
    ----------
    stroke : float
        Stroke Δ0 (one side) [m].
    magnet_radius : float or array_like
        Magnet radius r_m [m].

    Returns
    -------
    float or numpy.ndarray
        Smallest coil length [m].
    """
    return 2 * stroke + np.asarray(magnet_radius)


def check_outer_radius(max_outer_radius: float | None, smallest: float) -> None:
    """Refuse a radial size limit [m] that is not positive or below ``smallest`` (r_m + t_c + rest, m).

    Parameters
    ----------
    max_outer_radius : float or None
        Radial size limit [m]; None: no limit (nothing checked).
    smallest : float
        Smallest outer radius of the designs considered [m].

    Raises
    ------
    NanoposError
        If the limit is not a positive finite length or is below ``smallest``.
    """
    if max_outer_radius is None:
        return
    if not (math.isfinite(max_outer_radius) and max_outer_radius > 0):
        raise NanoposError(f"max outer radius must be a positive length in metres (or none), got {max_outer_radius:g}")
    if max_outer_radius < smallest:
        raise NanoposError(
            f"max outer radius {max_outer_radius*1e3:.4g} mm is below the smallest design considered: "
            f"r_m + t_c + gap + bobbin + back iron >= {smallest*1e3:.4g} mm "
            f"(short by {(smallest-max_outer_radius)*1e3:.4g} mm)")


@dataclass(frozen=True)
class ProportionOptimum:
    """Result of :func:`optimise_proportions` (lengths in metres).

    Attributes
    ----------
    magnet_radius : float
        Optimal magnet radius r_m [m].
    coil_thickness : float
        Optimal coil thickness t_c [m].
    coil_length : float
        Optimal coil length l_c [m].
    magnet_length : float
        Magnet length l_m [m] used (given, or the smallest of Eq. 2.10).
    beta : float
        Lumped beta at the optimum [sqrt(Hz)] (Eq. 2.6).
    active : tuple of str
        Names of the constraints active at the optimum (e.g. ``"coil length (Eq. 2.11)"``,
        ``"outer radius"``, ``"magnet radius bound"``, ``"coil thickness bound"``).
    """

    magnet_radius: float
    coil_thickness: float
    coil_length: float
    magnet_length: float
    beta: float
    active: tuple[str, ...]


def optimise_proportions(stroke: float = 5e-3, coil_separation: float = 10e-3, magnet_length: float | None = None,
                         radius_bounds=(3e-3, 30e-3), thickness_bounds=(2e-3, 30e-3),
                         max_outer_radius: float | None = 36.8e-3, non_coil_radial: float = 9.1e-3,
                         remanence: float = 1.45, resistivity: float = 1.72e-8, magnet_density: float = 7500.0,
                         copper_fill: float = LUMPED_FILL) -> ProportionOptimum:
    """Maximise the lumped beta (Eq. 2.6) over (r_m, t_c, l_c) under the design constraints.

    Constraints: l_m = max(given, 2 Delta_0 + l_g) (Eq. 2.10); l_c >= 2 Delta_0 + r_m (Eq. 2.11);
    r_m + t_c + ``non_coil_radial`` (gap + bobbin + back iron) <= ``max_outer_radius``.
    The coil length plays the role of l_p.  Returns the optimum and the active constraints.

    Parameters
    ----------
    stroke : float
        Stroke Δ0 (one side) [m].
    coil_separation : float
        Coil separation l_g [m].
    magnet_length : float, optional
        Magnet length l_m [m]; default the smallest of Eq. (2.10).
    radius_bounds : tuple of float
        (min, max) magnet radius [m].
    thickness_bounds : tuple of float
        (min, max) coil thickness [m].
    max_outer_radius : float or None
        Radial size limit [m]; None: no limit.
    non_coil_radial : float
        Radial size of gap, bobbin and back iron [m].
    remanence : float
        Magnet remanence B_r [T].
    resistivity : float
        Coil resistivity ρ_c [Ω·m].
    magnet_density : float
        Magnet density ρ_m [kg/m³].
    copper_fill : float
        Copper fill factor [-].

    Returns
    -------
    ProportionOptimum
        r_m, t_c, l_c, l_m [m], β [sqrt(Hz)] and the active constraints.

    Raises
    ------
    NanoposError
        If a length is negative or not finite, stroke and separation are both zero, the
        magnet is shorter than Eq. (2.10) allows, the radius limit is too small, or the coil
        would have to exceed 200 mm.
    """
    from scipy.optimize import minimize

    for name, v in (("stroke", stroke), ("coil separation", coil_separation)):
        if not (math.isfinite(v) and v >= 0):
            raise NanoposError(f"{name} must be a non-negative length in metres, got {v:g}")
    if stroke == 0 and coil_separation == 0:
        raise NanoposError("stroke and coil separation cannot both be zero (Eq. 2.10 then gives l_m = 0)")
    if magnet_length is not None and not (math.isfinite(magnet_length) and magnet_length > 0):
        raise NanoposError(f"magnet length must be a positive length in metres, got {magnet_length:g}")
    check_outer_radius(max_outer_radius, radius_bounds[0] + thickness_bounds[0] + non_coil_radial)
    if 2 * stroke + radius_bounds[0] > 0.2:
        raise NanoposError(f"stroke +/-{stroke*1e3:.4g} mm needs a coil longer than 200 mm (Eq. 2.11: "
                           f"l_c >= 2*Delta_0 + r_m), outside the search range")

    lm_min = min_magnet_length(stroke, coil_separation)
    if magnet_length is None:
        magnet_length = lm_min
    elif magnet_length < lm_min * (1 - 1e-9):
        raise NanoposError(
            f"magnet length {magnet_length*1e3:.4g} mm is too short for a +/-{stroke*1e3:.4g} mm stroke: Eq. (2.10) "
            f"needs l_m >= 2*Delta_0 + l_g = {lm_min*1e3:.4g} mm (short by {(lm_min-magnet_length)*1e3:.4g} mm)")
    scale = 1e-3

    def neg_beta(p):
        rm, tc, lc = p * scale
        return -float(beta_closed_form(remanence, magnet_length, lc, rm, tc, resistivity, magnet_density,
                                       copper_fill))

    cons = [{"type": "ineq", "fun": lambda p: p[2] - (2 * stroke + p[0] * scale) / scale}]
    if max_outer_radius is not None:
        cons.append({"type": "ineq",
                     "fun": lambda p: (max_outer_radius - non_coil_radial) / scale - p[0] - p[1]})
    bounds = [tuple(b / scale for b in radius_bounds), tuple(b / scale for b in thickness_bounds),
              ((2 * stroke + radius_bounds[0]) / scale, 200.0)]
    best = None
    for r0 in (0.3, 0.6):
        x0 = np.array([radius_bounds[0] + r0 * (radius_bounds[1] - radius_bounds[0]),
                       thickness_bounds[0] + 0.3 * (thickness_bounds[1] - thickness_bounds[0]), 0.0]) / scale
        x0[2] = (2 * stroke) / scale + x0[0] + 5
        if max_outer_radius is not None and x0[0] + x0[1] > (max_outer_radius - non_coil_radial) / scale:
            x0[1] = max(bounds[1][0], (max_outer_radius - non_coil_radial) / scale - x0[0] - 1)
        res = minimize(neg_beta, x0, method="SLSQP", bounds=bounds, constraints=cons,
                       options={"ftol": 1e-12, "maxiter": 500})
        if best is None or res.fun < best.fun:
            best = res
    rm, tc, lc = best.x * scale
    active = []
    if abs(lc - (2 * stroke + rm)) < 1e-6:
        active.append("coil length (Eq. 2.11)")
    if max_outer_radius is not None and abs(rm + tc + non_coil_radial - max_outer_radius) < 1e-6:
        active.append("outer radius")
    for name, v, (lo, hi) in (("magnet radius", rm, radius_bounds), ("coil thickness", tc, thickness_bounds)):
        if abs(v - lo) < 1e-6 or abs(v - hi) < 1e-6:
            active.append(f"{name} bound")
    return ProportionOptimum(float(rm), float(tc), float(lc), float(magnet_length), float(-best.fun), tuple(active))
