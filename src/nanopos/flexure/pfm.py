"""Parallelogram flexure module (PFM) from the beam constraint model, Eqs. (4.1)-(4.5).

Non-dimensional variables (Awtar's beam constraint model, thesis ref. [96]):
``y = Y/L``, ``x = X/L``, ``f = F L^2/(E I)``, ``p = P L^2/(E I)``, ``m = M L/(E I)``.
``P`` is the axial force on the motion stage (tension positive), ``F`` the transverse force.

All functions are array-in/array-out (numpy broadcasting) and take SI inputs where they
are dimensional.
"""

from __future__ import annotations

import numpy as np

from nanopos.errors import NanoposError

#: Beam constraint model coefficients for a uniform thin beam, §4.4.1 (ref. [96]).
BCM_A = 12.0
BCM_R = 1.0 / 700.0
BCM_I = -0.6
BCM_C = -6.0
BCM_H = -0.1
#: Largest transverse end deflection / beam length for which the BCM (and so Eqs. 4.2-4.4) is
#: stated accurate (§4.4.1: "accurate over a beam deformation within 10% of the beam length" [96]).
BCM_MAX_DEFLECTION_RATIO = 0.1


def _positive(name: str, value) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if not np.all(np.isfinite(arr)) or np.any(arr <= 0):
        raise NanoposError(f"{name} must be a positive finite number (SI units), got {value!r}")
    return arr


def second_moment_of_area(height, thickness):
    """In-plane second moment of area I = H T^3 / 12 of one beam [m^4] (H, T in m)."""
    h = _positive("beam height", height)
    t = _positive("beam thickness", thickness)
    return h * t**3 / 12.0


def bending_stiffness_scale(youngs_modulus, height, thickness, length):
    """EI/L^3 of one beam [N/m], the stiffness scale of Eqs. (4.1)-(4.7)."""
    e = _positive("Young's modulus", youngs_modulus)
    length = _positive("beam length", length)
    return e * second_moment_of_area(height, thickness) / length**3


def transverse_compliance(p, a=BCM_A, i=BCM_I):
    """Non-dimensional transverse (DoF) compliance c_y = 1 / (2 (a - i p)), Eq. (4.1).

    ``p`` is the non-dimensional axial force (tension positive).  With i < 0 a tensile
    load stiffens the module.
    """
    p = np.asarray(p, dtype=float)
    den = 2.0 * (a - i * p)
    if np.any(den <= 0):
        raise NanoposError("axial compression beyond the PFM's buckling load: a - i*p must stay > 0")
    return 1.0 / den


def axial_compliance(y, thickness_over_length, r=BCM_R):
    """Non-dimensional axial (DoC) compliance c_x = (T^2/(12 L^2) + r y^2) / 2, Eq. (4.2).

    First term: elastic stretching of the two beams; second: elastokinematic part.
    """
    y = np.asarray(y, dtype=float)
    tl = np.asarray(thickness_over_length, dtype=float)
    return 0.5 * (tl**2 / 12.0 + r * y**2)


def rotational_compliance(y, thickness_over_length, length_over_half_spacing, r=BCM_R):
    """Non-dimensional rotational (DoC) compliance c_theta = (L/W)^2 c_x, Eq. (4.3).

    ``length_over_half_spacing`` is L/W with W the half-spacing between the two beams.
    """
    lw = np.asarray(length_over_half_spacing, dtype=float)
    return lw**2 * axial_compliance(y, thickness_over_length, r)


def kinematic_axial_error(y, i=BCM_I):
    """Non-dimensional kinematic axial error e_x = i y^2, Eq. (4.2)/(4.4)."""
    y = np.asarray(y, dtype=float)
    return i * y**2


def pfm_transverse_displacement(f, p, a=BCM_A, i=BCM_I):
    """y = c_y(p) f, Eq. (4.1) (non-dimensional)."""
    return transverse_compliance(p, a, i) * np.asarray(f, dtype=float)


def pfm_axial_displacement(y, p, thickness_over_length, r=BCM_R, i=BCM_I):
    """x = c_x(y) p + i y^2, Eq. (4.2) (non-dimensional).

    The simplified constraint of Eq. (4.4) is this relation with c_x -> 0.
    """
    return axial_compliance(y, thickness_over_length, r) * np.asarray(p, dtype=float) + kinematic_axial_error(y, i)


def pfm_rotation(y, f, p, m, thickness_over_length, length_over_half_spacing,
                 a=BCM_A, r=BCM_R, c=BCM_C, h=BCM_H):
    """Stage rotation Theta = c_theta (m - (c/a) f - h y p), Eq. (4.3) [rad].

    Eq. (4.5) (Theta ~ 0) is the limit c_theta -> 0.
    """
    ct = rotational_compliance(y, thickness_over_length, length_over_half_spacing, r)
    y = np.asarray(y, dtype=float)
    return ct * (np.asarray(m, dtype=float) - (c / a) * np.asarray(f, dtype=float) - h * y * np.asarray(p, dtype=float))


def kinematic_axial_error_m(transverse_displacement, length, i=BCM_I):
    """Dimensional kinematic axial error X = i Y^2 / L [m], Eq. (4.4) (Y, L in m)."""
    length = _positive("beam length", length)
    y = np.asarray(transverse_displacement, dtype=float)
    return i * y**2 / length


def pfm_transverse_stiffness(youngs_modulus, height, thickness, length, axial_force=0.0,
                             a=BCM_A, i=BCM_I):
    """Transverse stiffness of a PFM (two beams) 2 (a - i p) EI/L^3 [N/m], Eq. (4.1).

    ``axial_force`` [N] is the axial load on the stage, tension positive.
    """
    scale = bending_stiffness_scale(youngs_modulus, height, thickness, length)
    ei = scale * np.asarray(length, dtype=float) ** 3
    p = np.asarray(axial_force, dtype=float) * np.asarray(length, dtype=float) ** 2 / ei
    return scale / transverse_compliance(p, a, i)


def pfm_axial_stiffness(youngs_modulus, height, thickness, length, transverse_displacement=0.0,
                        r=BCM_R):
    """Axial (DoC) stiffness of a PFM EI / (c_x L^3) [N/m] at a transverse deflection [m], Eq. (4.2)."""
    length = _positive("beam length", length)
    scale = bending_stiffness_scale(youngs_modulus, height, thickness, length)
    y = np.asarray(transverse_displacement, dtype=float) / length
    return scale / axial_compliance(y, np.asarray(thickness, dtype=float) / length, r)
