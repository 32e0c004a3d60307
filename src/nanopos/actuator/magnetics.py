"""Axisymmetric magnetostatics of the MMA with scikit-fem (the runtime engine), §2.3.1.

Formulation.  With the flux function psi = r A_phi (B_r = -(1/r) dpsi/dz,
B_z = (1/r) dpsi/dr) the magnetostatic problem curl(nu (B - B_rem)) = J in the (r, z)
half plane has the weak form

    int (nu / r) grad(psi) . grad(v) dr dz = int J_phi v dr dz + int nu B_rem dv/dr dr dz

(the last term is the axially magnetised magnet, nu = 1/(mu0 mu_r)).  P2 triangles on a
tensor mesh whose lines follow every material boundary, linear iron, psi = 0 on the axis
and on a far truncation boundary.

Forces.  The magnet (mu_r = 1, Eq. (2.1) assumption 3) is an amperian current sheet
K = B_rem/mu0 on its side r = r_m.  For that sheet the axial force in a field psi is

    F_z = 2 pi K [psi(r_m, z_top) - psi(r_m, z_bot)],

(from F_z = -int K B_r dS).  By reciprocity (linear media) the same expression with the
field psi_1 of the coils at 1 A gives the force constant at every magnet position x from
one coil-only solve: K_t(x) = 2 pi K [psi_1(r_m, x + l_m/2) - psi_1(r_m, x - l_m/2)].  The
zero-current magnet/back-iron (reluctance) force F0(x) needs a magnet-only solve per
position; the magnet's self field is removed by subtracting the same solve with the iron
set to mu_r = 1 on the same mesh (its net self force is zero).

Coil inductance: L = 2 pi int J_1 psi_1 dr dz (twice the field energy at 1 A).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from nanopos.actuator.geometry import MMAGeometry
from nanopos.errors import NanoposError

MU0 = 4e-7 * math.pi  # H/m

# mesh presets: (max element size in the device as a fraction of the magnet radius, growth)
MESH_PRESETS = {"coarse": 0.16, "medium": 0.08, "fine": 0.04}


def _axis_nodes(breaks, h: float, lo: float, hi: float, growth: float = 1.3) -> np.ndarray:
    """1-D node coordinates [m]: spacing <= h between breakpoints, geometric growth outside."""
    b = np.unique(np.round(np.asarray(breaks, dtype=float), 12))
    pts = [b[0]]
    for a, c in zip(b[:-1], b[1:]):
        n = max(1, int(math.ceil((c - a) / h - 1e-9)))
        pts.extend(np.linspace(a, c, n + 1)[1:])
    out = list(pts)
    # grow towards hi
    x, step = out[-1], h
    while x < hi:
        step *= growth
        x = min(hi, x + step)
        if hi - x < 0.3 * step:
            x = hi
        out.append(x)
    # grow towards lo
    x, step = out[0], h
    left = []
    while x > lo:
        step *= growth
        x = max(lo, x - step)
        if x - lo < 0.3 * step:
            x = lo
        left.append(x)
    return np.unique(np.array(left[::-1] + out))


def _build_mesh(g: MMAGeometry, h: float, magnet_centers=()):
    from skfem import MeshTri

    rc, ro = g.coil_inner_radius, g.coil_outer_radius
    R_far = max(8 * g.outer_radius, 4 * g.back_iron_length)
    Z_far = R_far
    rbreaks = [0.0, g.magnet_radius, rc, ro, g.outer_radius]
    (l0, l1), (u0, u1) = g.coil_z_ranges
    zbreaks = [l0, l1, u0, u1, -g.back_iron_length / 2, g.back_iron_length / 2]
    for x in magnet_centers:
        zbreaks += [x - g.magnet_length / 2, x + g.magnet_length / 2]
    zr = max(abs(z) for z in zbreaks)
    r = _axis_nodes(rbreaks, h, 0.0, R_far)
    z = _axis_nodes(zbreaks + [-zr, zr], h, -Z_far, Z_far)
    return MeshTri.init_tensor(r, z)


def _materials(g: MMAGeometry, iron_mu_r: float, x, magnet_center):
    """nu [m/H], coil current density per ampere-turn sign, magnet indicator at points x."""
    r, z = x[0], x[1]
    iron = (r > g.coil_outer_radius) & (r < g.outer_radius) & (np.abs(z) < g.back_iron_length / 2)
    nu = np.where(iron, 1.0 / (MU0 * iron_mu_r), 1.0 / MU0)
    (l0, l1), (u0, u1) = g.coil_z_ranges
    in_r = (r > g.coil_inner_radius) & (r < g.coil_outer_radius)
    sign = np.where(in_r & (z > u0) & (z < u1), 1.0, 0.0) - np.where(in_r & (z > l0) & (z < l1), 1.0, 0.0)
    if magnet_center is None:
        mag = np.zeros_like(r)
    else:
        mag = ((r < g.magnet_radius) & (np.abs(z - magnet_center) < g.magnet_length / 2)).astype(float)
    return nu, sign, mag


def _solve(g: MMAGeometry, mesh, iron_mu_r: float, turns_per_coil: float, current: float,
           magnet_center: float | None):
    """Assemble and solve for psi [Wb/rad]; returns (basis, psi)."""
    from skfem import Basis, BilinearForm, ElementTriP2, LinearForm, condense, solve
    from skfem.helpers import dot, grad

    basis = Basis(mesh, ElementTriP2(), intorder=4)
    area = g.coil_thickness * g.coil_length
    j_per_sign = turns_per_coil * current / area  # A/m^2
    br = g.remanence

    @BilinearForm
    def a(u, v, w):
        nu, _, _ = _materials(g, iron_mu_r, w.x, magnet_center)
        return nu / w.x[0] * dot(grad(u), grad(v))

    @LinearForm
    def rhs(v, w):
        _, sign, mag = _materials(g, iron_mu_r, w.x, magnet_center)
        return sign * j_per_sign * v + mag * (br / MU0) * grad(v)[0]

    A = a.assemble(basis)
    b = rhs.assemble(basis)
    D = basis.get_dofs().all()
    psi = solve(*condense(A, b, D=D))
    return basis, psi


def _probe(basis, psi, r, z) -> np.ndarray:
    pts = np.vstack([np.broadcast_to(r, np.shape(z)).ravel(), np.ravel(z)]).astype(float)
    return basis.probes(pts) @ psi


def mesh_size(geometry: MMAGeometry, mesh: str | float = "coarse") -> float:
    """Maximum element size [m] in the device region for a preset or an explicit size.

    Parameters
    ----------
    geometry : MMAGeometry
        Actuator geometry [m] and materials.
    mesh : str or float
        Mesh preset (a key of ``MESH_PRESETS``) or the maximum element size [m] in the device
        region, in (0, magnet_radius].

    Returns
    -------
    float
        Element size [m] (a preset is a multiple of the magnet radius).

    Raises
    ------
    NanoposError
        If ``mesh`` is an unknown preset or a size outside (0, magnet_radius].
    """
    if isinstance(mesh, str):
        if mesh not in MESH_PRESETS:
            raise NanoposError(f"unknown mesh preset '{mesh}'; choose from {', '.join(MESH_PRESETS)}")
        return MESH_PRESETS[mesh] * geometry.magnet_radius
    h = float(mesh)
    if not (math.isfinite(h) and 0 < h <= geometry.magnet_radius):
        raise NanoposError(f"mesh size must be in (0, magnet_radius] metres, got {mesh!r}")
    return h


@dataclass(frozen=True)
class CoilSolution:
    """Coil-only FE solve at 1 A: K_t(x) by reciprocity and the inductance.

    Attributes
    ----------
    geometry : MMAGeometry
        Actuator geometry [m] and materials that was solved.
    turns_per_coil : float
        Turns per coil [-].
    x : numpy.ndarray, shape (N,)
        Magnet positions [m].
    force_constant : numpy.ndarray, shape (N,)
        Force constant K_t(x) [N/A] at ``x``.
    inductance : float
        Inductance of both coils in series [H].
    peak_iron_flux_density_per_amp : float
        Peak |B| in the back iron per ampere of coil current [T/A] (saturation check).
    n_dofs : int
        Number of degrees of freedom of the FE solve.
    """

    geometry: MMAGeometry
    turns_per_coil: float
    x: np.ndarray          # magnet positions [m]
    force_constant: np.ndarray  # K_t(x) [N/A]
    inductance: float      # [H]
    peak_iron_flux_density_per_amp: float  # [T/A]
    n_dofs: int


def coil_solve(geometry: MMAGeometry, turns_per_coil: float, x=None, mesh: str | float = "coarse",
               iron: bool = True) -> CoilSolution:
    """K_t(x) [N/A] over magnet positions ``x`` [m] and inductance [H] from one FE solve.

    Reciprocity (module docstring): K_t(x) = 2 pi (B_r/mu0) [psi_1(r_m, x + l_m/2) -
    psi_1(r_m, x - l_m/2)], psi_1 the field of both coils in series at 1 A.  ``iron=False``
    sets the back iron to mu_r = 1 (the iron-free case, cf. :mod:`nanopos.actuator.ironfree`).
    Sign convention: positive current pushes the magnet towards +z.

    Parameters
    ----------
    geometry : MMAGeometry
        Actuator geometry [m] and materials.
    turns_per_coil : float
        Turns per coil [-], > 0.
    x : array_like, optional
        Magnet positions [m]; default 41 points over ±5 mm.
    mesh : str or float
        Mesh preset (a key of ``MESH_PRESETS``) or the maximum element size [m] in the device
        region, in (0, magnet_radius].
    iron : bool
        Model the back iron (False: μ_r = 1).

    Returns
    -------
    CoilSolution
        K_t(x) [N/A], inductance [H], peak iron |B| per ampere [T/A] and the DoF count.

    Raises
    ------
    NanoposError
        If ``turns_per_coil`` is not positive or ``mesh`` is invalid.
    """
    g = geometry
    if not (math.isfinite(turns_per_coil) and turns_per_coil > 0):
        raise NanoposError(f"turns per coil must be positive, got {turns_per_coil!r}")
    x = np.linspace(-5e-3, 5e-3, 41) if x is None else np.atleast_1d(np.asarray(x, dtype=float))
    h = mesh_size(g, mesh)
    m = _build_mesh(g, h)
    mu = g.iron_relative_permeability if iron else 1.0
    basis, psi = _solve(g, m, mu, turns_per_coil, 1.0, None)
    K = g.remanence / MU0
    top = _probe(basis, psi, g.magnet_radius, x + g.magnet_length / 2)
    bot = _probe(basis, psi, g.magnet_radius, x - g.magnet_length / 2)
    kt = 2 * math.pi * K * (top - bot)
    # inductance: L = 2 pi int J psi dr dz at 1 A
    from skfem import Functional

    area = g.coil_thickness * g.coil_length
    psi_field = basis.interpolate(psi)

    @Functional
    def linkage(w):
        _, sign, _ = _materials(g, mu, w.x, None)
        return sign * (turns_per_coil / area) * w["psi"]

    L = 2 * math.pi * linkage.assemble(basis, psi=psi_field)
    # peak |B| in the iron per ampere (saturation check)
    bmax = _peak_iron_b(g, basis, psi)
    return CoilSolution(g, turns_per_coil, x, kt, float(L), bmax, basis.N)


def _peak_iron_b(g: MMAGeometry, basis, psi) -> float:
    rr = np.linspace(g.coil_outer_radius, g.outer_radius, 7)[1:-1]
    zz = np.linspace(-g.back_iron_length / 2, g.back_iron_length / 2, 41)[1:-1]
    R, Z = np.meshgrid(rr, zz)
    d = 1e-6
    p = lambda r, z: _probe(basis, psi, r.ravel(), z.ravel())
    br = -(p(R, Z + d) - p(R, Z - d)) / (2 * d) / R.ravel()
    bz = (p(R + d, Z) - p(R - d, Z)) / (2 * d) / R.ravel()
    return float(np.max(np.hypot(br, bz)))


def reluctance_force(geometry: MMAGeometry, x, mesh: str | float = "coarse") -> np.ndarray:
    """Zero-current axial force F0(x) [N] on the magnet from the back iron, per position [m].

    One magnet-only solve with iron and one with mu_r = 1 on the same mesh per position;
    F0 = 2 pi K [dpsi(r_m, z_top) - dpsi(r_m, z_bot)], dpsi the iron's contribution.
    Positive F0 points to +z (a force towards the centre is negative for x > 0).

    Parameters
    ----------
    geometry : MMAGeometry
        Actuator geometry [m] and materials.
    x : float or array_like
        Magnet positions [m].
    mesh : str or float
        Mesh preset (a key of ``MESH_PRESETS``) or the maximum element size [m] in the device
        region, in (0, magnet_radius].

    Returns
    -------
    numpy.ndarray
        F0 [N], shape (len(x),).

    Raises
    ------
    NanoposError
        If ``mesh`` is an unknown preset or a size outside (0, magnet_radius].
    """
    g = geometry
    x = np.atleast_1d(np.asarray(x, dtype=float))
    h = mesh_size(g, mesh)
    K = g.remanence / MU0
    out = np.empty_like(x)
    for k, xc in enumerate(x):  # one FE solve per magnet position (a handful), not per sample
        m = _build_mesh(g, h, magnet_centers=(xc,))
        bi, psi_i = _solve(g, m, g.iron_relative_permeability, 1.0, 0.0, xc)
        ba, psi_a = _solve(g, m, 1.0, 1.0, 0.0, xc)
        zt, zb = xc + g.magnet_length / 2, xc - g.magnet_length / 2
        dt = _probe(bi, psi_i, g.magnet_radius, np.array([zt])) - _probe(ba, psi_a, g.magnet_radius, np.array([zt]))
        db = _probe(bi, psi_i, g.magnet_radius, np.array([zb])) - _probe(ba, psi_a, g.magnet_radius, np.array([zb]))
        out[k] = 2 * math.pi * K * (dt[0] - db[0])
    return out


def magnet_field_peak_iron(geometry: MMAGeometry, mesh: str | float = "coarse") -> float:
    """Peak |B| [T] in the back iron due to the centred magnet alone (saturation check).

    Parameters
    ----------
    geometry : MMAGeometry
        Actuator geometry [m] and materials.
    mesh : str or float
        Mesh preset (a key of ``MESH_PRESETS``) or the maximum element size [m] in the device
        region, in (0, magnet_radius].

    Returns
    -------
    float
        Peak flux density [T].

    Raises
    ------
    NanoposError
        If ``mesh`` is an unknown preset or a size outside (0, magnet_radius].
    """
    g = geometry
    m = _build_mesh(g, mesh_size(g, mesh), magnet_centers=(0.0,))
    b, psi = _solve(g, m, g.iron_relative_permeability, 1.0, 0.0, 0.0)
    return _peak_iron_b(g, b, psi)


# ---------------------------------------------------------------- radial stiffness (Fourier mode m = 1)
def _outer_dofs(basis, mesh):
    rmax, zmax, zmin = mesh.p[0].max(), mesh.p[1].max(), mesh.p[1].min()
    tol = 1e-9
    return basis.get_dofs(lambda x: (x[0] > rmax - tol) | (x[1] > zmax - tol) | (x[1] < zmin + tol)).all()


def _scalar_solve(g: MMAGeometry, mesh, iron_mu_r: float, mode: int, load=None, magnet_center: float = 0.0):
    """Magnetic scalar potential phi [A] (H = -grad phi) of Fourier mode ``mode`` in (r, z).

    Weak form of div(mu grad phi) = div(mu0 M) for phi(r, z) cos(m theta):
    c_m int mu (grad u . grad v + m^2 u v / r^2) r dr dz = load(v), c_0 = 2 pi, c_1 = pi.
    ``mode=0``: load = 2 pi B_r int_magnet dv/dz r dr dz (magnet at ``magnet_center``).
    ``mode=1``: ``load`` is a callable basis -> vector (point loads).
    """
    from skfem import Basis, BilinearForm, ElementTriP2, LinearForm, condense, solve
    from skfem.helpers import dot, grad

    basis = Basis(mesh, ElementTriP2(), intorder=4)
    m2 = float(mode) ** 2
    cm = 2 * math.pi if mode == 0 else math.pi

    @BilinearForm
    def a(u, v, w):
        nu, _, _ = _materials(g, iron_mu_r, w.x, None)
        mu = 1.0 / nu
        return cm * mu * (dot(grad(u), grad(v)) + m2 * u * v / w.x[0] ** 2) * w.x[0]

    A = a.assemble(basis)
    if mode == 0:
        @LinearForm
        def rhs(v, w):
            _, _, mag = _materials(g, iron_mu_r, w.x, magnet_center)
            return 2 * math.pi * g.remanence * mag * grad(v)[1] * w.x[0]

        b = rhs.assemble(basis)
        D = _outer_dofs(basis, mesh)
    else:
        b = load(basis)
        D = basis.get_dofs().all()
    return basis, solve(*condense(A, b, D=D))


def _corner_loads(g: MMAGeometry, zc: float = 0.0):
    zt, zb = zc + g.magnet_length / 2, zc - g.magnet_length / 2
    pts = np.array([[g.magnet_radius, g.magnet_radius], [zt, zb]])
    c = g.remanence * math.pi * g.magnet_radius

    def load(basis):
        P = basis.probes(pts).tocsr()
        return c * np.asarray((P[0] - P[1]).toarray()).ravel()

    return load, pts, c


def magnet_energy(geometry: MMAGeometry, magnet_center: float, mesh: str | float = "coarse") -> float:
    """Interaction energy [J] of the magnet with the back iron, U = 1/2 b A^-1 b (iron minus iron-free).

    Scalar-potential (m = 0) form; -dU/dx is the reluctance force F0 (a check of the formulation).

    Parameters
    ----------
    geometry : MMAGeometry
        Actuator geometry [m] and materials.
    magnet_center : float
        Axial magnet position [m].
    mesh : str or float
        Mesh preset (a key of ``MESH_PRESETS``) or the maximum element size [m] in the device
        region, in (0, magnet_radius].

    Returns
    -------
    float
        U [J].

    Raises
    ------
    NanoposError
        If ``mesh`` is an unknown preset or a size outside (0, magnet_radius].
    """
    g = geometry
    m = _build_mesh(g, mesh_size(g, mesh), magnet_centers=(magnet_center,))
    out = []
    for mu in (g.iron_relative_permeability, 1.0):
        basis, phi = _scalar_solve(g, m, mu, 0, magnet_center=magnet_center)
        from skfem import LinearForm
        from skfem.helpers import grad

        @LinearForm
        def rhs(v, w):
            _, _, mag = _materials(g, mu, w.x, magnet_center)
            return 2 * math.pi * g.remanence * mag * grad(v)[1] * w.x[0]

        out.append(0.5 * float(rhs.assemble(basis) @ phi))
    return out[0] - out[1]


def radial_stiffness_fe(geometry: MMAGeometry, mesh: str | float = "coarse") -> float:
    """Radial stiffness k_r = d^2U/de^2 [N/m] of the centred magnet (negative: destabilising).

    Second-order perturbation of U = 1/2 b A^-1 b for a lateral magnet offset e (rigid magnet,
    mu_r = 1, linear iron): the offset adds a cos(theta) (m = 1) source at the magnet's side,
    b_1(v) = B_r pi r_m [v(r_m, z_t) - v(r_m, z_b)], and an m = 0 second-order source whose
    action on the axisymmetric solution is b_2(phi_0) = B_r (pi r_m / 2) [d_r phi_0(r_m, z_t) -
    d_r phi_0(r_m, z_b)].  k_r = b_1(A_1^-1 b_1) + 2 b_2(phi_0), iron minus iron-free on the same
    mesh (the free-space value is zero by translation invariance; the subtraction removes the
    singular self terms).  A 3-D result from two 2-D solves; cross-checked against
    magpylib-material-response in tests/design.

    Parameters
    ----------
    geometry : MMAGeometry
        Actuator geometry [m] and materials.
    mesh : str or float
        Mesh preset (a key of ``MESH_PRESETS``) or the maximum element size [m] in the device
        region, in (0, magnet_radius].

    Returns
    -------
    float
        k_r [N/m].

    Raises
    ------
    NanoposError
        If ``mesh`` is an unknown preset or a size outside (0, magnet_radius].
    """
    g = geometry
    m = _build_mesh(g, mesh_size(g, mesh), magnet_centers=(0.0,))
    load, pts, c = _corner_loads(g)
    h = 1e-3 * g.magnet_radius
    total = []
    for mu in (g.iron_relative_permeability, 1.0):
        b1, phi1 = _scalar_solve(g, m, mu, 1, load=load)
        P = b1.probes(pts)
        k1 = c * float((P @ phi1)[0] - (P @ phi1)[1])
        b0, phi0 = _scalar_solve(g, m, mu, 0)
        dr = (_probe(b0, phi0, pts[0] + h, pts[1]) - _probe(b0, phi0, pts[0] - h, pts[1])) / (2 * h)
        k2 = g.remanence * (math.pi * g.magnet_radius / 2) * float(dr[0] - dr[1])
        total.append(k1 + 2 * k2)
    return total[0] - total[1]
