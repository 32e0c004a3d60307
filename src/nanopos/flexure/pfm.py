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
    """In-plane second moment of area I = H T^3 / 12 of one beam [m^4] (H, T in m).

    Parameters
    ----------
    height : float or array_like
        Beam height H (out of plane) [m].
    thickness : float or array_like
        Beam thickness T (in plane) [m].

    Returns
    -------
    numpy.ndarray
        I [m^4] (broadcast shape).

    Raises
    ------
    NanoposError
        If a dimensional input is not positive and finite.
    """
    h = _positive("beam height", height)
    t = _positive("beam thickness", thickness)
    return h * t**3 / 12.0


def bending_stiffness_scale(youngs_modulus, height, thickness, length):
    """EI/L^3 of one beam [N/m], the stiffness scale of Eqs. (4.1)-(4.7).

    Parameters
    ----------
    youngs_modulus : float or array_like
        Young's modulus E [Pa].
    height : float or array_like
        Beam height H (out of plane) [m].
    thickness : float or array_like
        Beam thickness T (in plane) [m].
    length : float or array_like
        Beam length L [m].

    Returns
    -------
    numpy.ndarray
        EI/L³ [N/m] (broadcast shape).

    Raises
    ------
    NanoposError
        If a dimensional input is not positive and finite.
    """
    e = _positive("Young's modulus", youngs_modulus)
    length = _positive("beam length", length)
    return e * second_moment_of_area(height, thickness) / length**3


def transverse_compliance(p, a=BCM_A, i=BCM_I):
    """Non-dimensional transverse (DoF) compliance c_y = 1 / (2 (a - i p)), Eq. (4.1).

    ``p`` is the non-dimensional axial force (tension positive).  With i < 0 a tensile
    load stiffens the module.

    Parameters
    ----------
    p : float or array_like
        Non-dimensional axial force p = P L²/(E I) [-], tension positive.
    a : float
        BCM coefficient a (default ``BCM_A``), §4.4.1.
    i : float
        BCM coefficient i (default ``BCM_I``), §4.4.1.

    Returns
    -------
    numpy.ndarray
        c_y [-].

    Raises
    ------
    NanoposError
        If the compression reaches the buckling load (a - i·p <= 0).
    """
    p = np.asarray(p, dtype=float)
    den = 2.0 * (a - i * p)
    if np.any(den <= 0):
        raise NanoposError("axial compression beyond the PFM's buckling load: a - i*p must stay > 0")
    return 1.0 / den


def axial_compliance(y, thickness_over_length, r=BCM_R):
    """Non-dimensional axial (DoC) compliance c_x = (T^2/(12 L^2) + r y^2) / 2, Eq. (4.2).

    First term: elastic stretching of the two beams; second: elastokinematic part.

    Parameters
    ----------
    y : float or array_like
        Non-dimensional transverse displacement Y/L [-].
    thickness_over_length : float or array_like
        T/L [-].
    r : float
        BCM coefficient r (default ``BCM_R``), §4.4.1.

    Returns
    -------
    numpy.ndarray
        c_x [-].
    """
    y = np.asarray(y, dtype=float)
    tl = np.asarray(thickness_over_length, dtype=float)
    return 0.5 * (tl**2 / 12.0 + r * y**2)


def rotational_compliance(y, thickness_over_length, length_over_half_spacing, r=BCM_R):
    """Non-dimensional rotational (DoC) compliance c_theta = (L/W)^2 c_x, Eq. (4.3).

    ``length_over_half_spacing`` is L/W with W the half-spacing between the two beams.

    Parameters
    ----------
    y : float or array_like
        Non-dimensional transverse displacement Y/L [-].
    thickness_over_length : float or array_like
        T/L [-].
    length_over_half_spacing : float or array_like
        L/W [-].
    r : float
        BCM coefficient r (default ``BCM_R``), §4.4.1.

    Returns
    -------
    numpy.ndarray
        c_θ [-].
    """
    lw = np.asarray(length_over_half_spacing, dtype=float)
    return lw**2 * axial_compliance(y, thickness_over_length, r)


def kinematic_axial_error(y, i=BCM_I):
    """Non-dimensional kinematic axial error e_x = i y^2, Eq. (4.2)/(4.4).

    Parameters
    ----------
    y : float or array_like
        Non-dimensional transverse displacement Y/L [-].
    i : float
        BCM coefficient i (default ``BCM_I``), §4.4.1.

    Returns
    -------
    numpy.ndarray
        e_x [-].
    """
    y = np.asarray(y, dtype=float)
    return i * y**2


def pfm_transverse_displacement(f, p, a=BCM_A, i=BCM_I):
    """y = c_y(p) f, Eq. (4.1) (non-dimensional).

    Parameters
    ----------
    f : float or array_like
        Non-dimensional transverse force F L²/(E I) [-].
    p : float or array_like
        Non-dimensional axial force P L²/(E I) [-], tension positive.
    a : float
        BCM coefficient a (default ``BCM_A``), §4.4.1.
    i : float
        BCM coefficient i (default ``BCM_I``), §4.4.1.

    Returns
    -------
    numpy.ndarray
        y = Y/L [-].

    Raises
    ------
    NanoposError
        If the compression reaches the buckling load.
    """
    return transverse_compliance(p, a, i) * np.asarray(f, dtype=float)


def pfm_axial_displacement(y, p, thickness_over_length, r=BCM_R, i=BCM_I):
    """x = c_x(y) p + i y^2, Eq. (4.2) (non-dimensional).

    The simplified constraint of Eq. (4.4) is this relation with c_x -> 0.

    Parameters
    ----------
    y : float or array_like
        Non-dimensional transverse displacement Y/L [-].
    p : float or array_like
        Non-dimensional axial force P L²/(E I) [-].
    thickness_over_length : float or array_like
        T/L [-].
    r : float
        BCM coefficient r (default ``BCM_R``), §4.4.1.
    i : float
        BCM coefficient i (default ``BCM_I``), §4.4.1.

    Returns
    -------
    numpy.ndarray
        x = X/L [-].
    """
    return axial_compliance(y, thickness_over_length, r) * np.asarray(p, dtype=float) + kinematic_axial_error(y, i)


def pfm_rotation(y, f, p, m, thickness_over_length, length_over_half_spacing,
                 a=BCM_A, r=BCM_R, c=BCM_C, h=BCM_H):
    """Stage rotation Theta = c_theta (m - (c/a) f - h y p), Eq. (4.3) [rad].

    Eq. (4.5) (Theta ~ 0) is the limit c_theta -> 0.

    Parameters
    ----------
    y : float or array_like
        Non-dimensional transverse displacement Y/L [-].
    f : float or array_like
        Non-dimensional transverse force F L²/(E I) [-].
    p : float or array_like
        Non-dimensional axial force P L²/(E I) [-].
    m : float or array_like
        Non-dimensional moment M L/(E I) [-].
    thickness_over_length : float or array_like
        T/L [-].
    length_over_half_spacing : float or array_like
        L/W [-].
    a : float
        BCM coefficient a (default ``BCM_A``), §4.4.1.
    r : float
        BCM coefficient r (default ``BCM_R``), §4.4.1.
    c : float
        BCM coefficient c (default ``BCM_C``), §4.4.1.
    h : float
        BCM coefficient h (default ``BCM_H``), §4.4.1.

    Returns
    -------
    numpy.ndarray
        Θ [rad].
    """
    ct = rotational_compliance(y, thickness_over_length, length_over_half_spacing, r)
    y = np.asarray(y, dtype=float)
    return ct * (np.asarray(m, dtype=float) - (c / a) * np.asarray(f, dtype=float) - h * y * np.asarray(p, dtype=float))


def kinematic_axial_error_m(transverse_displacement, length, i=BCM_I):
    """Dimensional kinematic axial error X = i Y^2 / L [m], Eq. (4.4) (Y, L in m).

    Parameters
    ----------
    transverse_displacement : float or array_like
        Transverse displacement Y [m].
    length : float or array_like
        Beam length L [m].
    i : float
        BCM coefficient i (default ``BCM_I``), §4.4.1.

    Returns
    -------
    numpy.ndarray
        X [m].

    Raises
    ------
    NanoposError
        If ``length`` is not positive and finite.
    """
    length = _positive("beam length", length)
    y = np.asarray(transverse_displacement, dtype=float)
    return i * y**2 / length


def pfm_transverse_stiffness(youngs_modulus, height, thickness, length, axial_force=0.0,
                             a=BCM_A, i=BCM_I):
    """Transverse stiffness of a PFM (two beams) 2 (a - i p) EI/L^3 [N/m], Eq. (4.1).

    ``axial_force`` [N] is the axial load on the stage, tension positive.

    Parameters
    ----------
    youngs_modulus : float or array_like
        Young's modulus E [Pa].
    height : float or array_like
        Beam height H (out of plane) [m].
    thickness : float or array_like
        Beam thickness T (in plane) [m].
    length : float or array_like
        Beam length L [m].
    axial_force : float or array_like
        Axial force P on the stage [N], tension positive.
    a : float
        BCM coefficient a (default ``BCM_A``), §4.4.1.
    i : float
        BCM coefficient i (default ``BCM_I``), §4.4.1.

    Returns
    -------
    numpy.ndarray
        Transverse stiffness [N/m].

    Raises
    ------
    NanoposError
        If a dimensional input is not positive and finite, or the compression reaches the
        buckling load.
    """
    scale = bending_stiffness_scale(youngs_modulus, height, thickness, length)
    ei = scale * np.asarray(length, dtype=float) ** 3
    p = np.asarray(axial_force, dtype=float) * np.asarray(length, dtype=float) ** 2 / ei
    return scale / transverse_compliance(p, a, i)


def pfm_axial_stiffness(youngs_modulus, height, thickness, length, transverse_displacement=0.0,
                        r=BCM_R):
    """Axial (DoC) stiffness of a PFM EI / (c_x L^3) [N/m] at a transverse deflection [m], Eq. (4.2).

    Parameters
    ----------
    youngs_modulus : float or array_like
        Young's modulus E [Pa].
    height : float or array_like
        Beam height H (out of plane) [m].
    thickness : float or array_like
        Beam thickness T (in plane) [m].
    length : float or array_like
        Beam length L [m].
    transverse_displacement : float or array_like
        Transverse deflection Y [m].
    r : float
        BCM coefficient r (default ``BCM_R``), §4.4.1.

    Returns
    -------
    numpy.ndarray
        Axial stiffness [N/m].

    Raises
    ------
    NanoposError
        If a dimensional input is not positive and finite.
    """
    length = _positive("beam length", length)
    scale = bending_stiffness_scale(youngs_modulus, height, thickness, length)
    y = np.asarray(transverse_displacement, dtype=float) / length
    return scale / axial_compliance(y, np.asarray(thickness, dtype=float) / length, r)
