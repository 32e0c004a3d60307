"""Iron-free MMA force constant with magpylib (instant layer and FE cross-check), §2.3.1.

The magnet is a magpylib ``Cylinder`` (analytic field of a uniformly polarised cylinder,
polarisation B_r along z).  The Lorentz force on the coils is integrated directly,
F_coil,z = -int J 2 pi r B_r(r, z) dA over each coil cross-section (Gauss-Legendre
quadrature); the magnet feels the opposite force.  This is an independent route from the
FE reciprocity formula: with the back iron's mu_r set to 1 the two must agree.
"""

from __future__ import annotations

import math

import numpy as np

from nanopos.actuator.geometry import MMAGeometry


def force_constant_ironfree(geometry: MMAGeometry, turns_per_coil: float, x, order: int = 10) -> np.ndarray:
    """K_t(x) [N/A] of the iron-free MMA for magnet positions ``x`` [m] (magpylib field).

    Sign convention as :func:`nanopos.actuator.magnetics.coil_solve`: positive current
    (upper coil +phi, lower coil -phi) pushes the magnet to +z.

    Parameters
    ----------
    geometry : MMAGeometry
        Actuator geometry [m] and magnet remanence [T]; the back iron is ignored.
    turns_per_coil : float
        Turns per coil [-].
    x : float or array_like
        Magnet positions [m] along z.
    order : int
        Number of Gauss-Legendre points per direction over each coil cross-section (default 10).

    Returns
    -------
    numpy.ndarray, shape (len(x),)
        Force constant K_t(x) [N/A].
    """
    import magpylib as magpy

    g = geometry
    x = np.atleast_1d(np.asarray(x, dtype=float))
    mag = magpy.magnet.Cylinder(polarization=(0.0, 0.0, g.remanence),
                                dimension=(2 * g.magnet_radius, g.magnet_length))
    t, w = np.polynomial.legendre.leggauss(order)
    rc0, rc1 = g.coil_inner_radius, g.coil_outer_radius
    rq = 0.5 * (rc1 - rc0) * t + 0.5 * (rc1 + rc0)
    wr = 0.5 * (rc1 - rc0) * w
    area = g.coil_thickness * g.coil_length
    J = turns_per_coil / area  # A/m^2 per ampere
    total = np.zeros_like(x)
    for sign, (z0, z1) in zip((-1.0, 1.0), g.coil_z_ranges):
        zq = 0.5 * (z1 - z0) * t + 0.5 * (z1 + z0)
        wz = 0.5 * (z1 - z0) * w
        R, Z = np.meshgrid(rq, zq, indexing="ij")
        W = np.outer(wr, wz)
        # observer points relative to the magnet at each x: shape (nx, nq, 3)
        pts = np.zeros((x.size, R.size, 3))
        pts[:, :, 0] = R.ravel()
        pts[:, :, 2] = Z.ravel()[None, :] - x[:, None]
        B = mag.getB(pts.reshape(-1, 3)).reshape(x.size, R.size, 3)
        br = B[:, :, 0]  # observers on the +x axis: B_x is the radial component
        total += sign * J * np.sum(2 * math.pi * R.ravel()[None, :] * br * W.ravel()[None, :], axis=1)
    return total
