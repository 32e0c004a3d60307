"""Negative radial (off-axis) stiffness of the magnet in the back iron, §2.3.3 (3-D effect).

Two engines:

* ``engine="fe"`` (default, about a second): second-order perturbation of the magnet/iron
  energy with a Fourier-mode (m = 1) scalar-potential FE solve in the (r, z) plane,
  :func:`nanopos.actuator.magnetics.radial_stiffness_fe`;
* ``engine="mmr"`` (minutes, cached): a genuinely 3-D moment method,
  magpylib-material-response (MMR): the
back-iron tube is meshed into cylinder-segment cells of susceptibility chi = mu_r - 1, the
magnet (polarisation B_r along z) polarises them (``apply_demag``, the magnet itself kept
rigid, chi = 0), and magpylib-force integrates the force of the polarised iron on the
meshed magnet.  With the magnet displaced radially by ``offset`` the iron pulls it further
off axis; by symmetry F_x(-e) = -F_x(e), so k_r = -F_x(offset)/offset [N/m] (negative:
destabilising).  Slow (seconds to minutes per state); results are cached as JSON.
"""

from __future__ import annotations

import json
import time
import warnings
from dataclasses import asdict, dataclass

import numpy as np

from nanopos.actuator.geometry import MMAGeometry
from nanopos.errors import NanoposError

# iron cells (circumferential, radial, axial) used by default (see docs/thesis-notes.md (Chapter II section) for the mesh study)
DEFAULT_CELLS = (24, 2, 10)


@dataclass(frozen=True)
class MMRForce:
    """Force [N] on the magnet from the polarised back iron (magpylib-material-response).

    Attributes
    ----------
    force : tuple of float
        Force (F_x, F_y, F_z) on the magnet [N].
    position : tuple of float
        Magnet centre (x, y, z) [m].
    cells : tuple of int
        (circumferential, radial, axial) numbers of back-iron cells.
    magnet_cells : int
        Number of cells the magnet is meshed into for the force integration.
    seconds : float
        Wall-clock time of the computation [s].
    """

    force: tuple[float, float, float]
    position: tuple[float, float, float]  # magnet centre [m]
    cells: tuple[int, int, int]           # (circumferential, radial, axial) iron cells
    magnet_cells: int
    seconds: float


def mmr_force(geometry: MMAGeometry, position=(0.0, 0.0, 0.0), cells=DEFAULT_CELLS, magnet_cells: int = 200,
              use_cache: bool = True) -> MMRForce:
    """Force [N] on the magnet centred at ``position`` [m] (zero coil current), MMR engine.

    Parameters
    ----------
    geometry : MMAGeometry
        Actuator geometry [m] and materials.
    position : tuple of float
        Magnet centre (x, y, z) [m]; the radial offset must be below the magnet-iron
        clearance (coil outer radius minus magnet radius). Default: centred.
    cells : tuple of int
        (circumferential, radial, axial) back-iron cells, each >= 1 (default ``DEFAULT_CELLS``).
    magnet_cells : int
        Magnet mesh cells for the force integration, >= 8 (default 200).
    use_cache : bool
        Read and write the JSON result cache (default True).

    Returns
    -------
    MMRForce

    Raises
    ------
    NanoposError
        If ``cells``, ``magnet_cells`` or ``position`` is invalid, or the optional
        magpylib-material-response / magpylib-force packages are missing.
    """
    from nanopos.actuator.profile import _write_json_atomic, cache_dir

    g = geometry
    cells = tuple(int(c) for c in cells)
    if len(cells) != 3 or min(cells) < 1:
        raise NanoposError("cells must be three positive integers (circumferential, radial, axial)")
    if magnet_cells < 8:
        raise NanoposError("magnet_cells must be >= 8")
    pos = tuple(float(p) for p in position)
    gap = g.coil_outer_radius - g.magnet_radius
    if np.hypot(pos[0], pos[1]) >= gap:
        raise NanoposError(f"radial offset must be below the magnet-iron clearance {gap*1e3:.3g} mm")
    key = f"mmr-{g.key()}-{pos}-{cells}-{magnet_cells}".replace(" ", "")
    path = cache_dir() / (key.replace("(", "").replace(")", "").replace(",", "_") + ".json")
    if use_cache and path.is_file():
        try:
            d = json.loads(path.read_text(encoding="utf-8"))
            return MMRForce(tuple(d["force"]), tuple(d["position"]), tuple(d["cells"]), d["magnet_cells"],
                            d["seconds"])
        except (OSError, ValueError, KeyError):
            pass
    import magpylib as magpy

    try:
        import magpylib_material_response as mmr
        from magpylib_force import getFT
        from magpylib_material_response.demag import apply_demag
        from magpylib_material_response.meshing import mesh_Cylinder
    except ImportError:
        raise NanoposError("the radial stiffness needs magpylib-material-response and magpylib-force "
                           "(pip install 'nanopos[test]')") from None

    mmr.disable_logging()
    t0 = time.perf_counter()
    tube = magpy.magnet.CylinderSegment(
        dimension=(g.coil_outer_radius, g.outer_radius, g.back_iron_length, 0, 360), polarization=(0, 0, 0))
    kids = list(mesh_Cylinder(tube, cells).children)
    magnet = magpy.magnet.Cylinder(polarization=(0, 0, g.remanence),
                                   dimension=(2 * g.magnet_radius, g.magnet_length), position=pos)
    coll = magpy.Collection(magnet, *kids, override_parent=True)
    chi = g.iron_relative_permeability - 1.0
    apply_demag(coll, susceptibility=[0.0] + [chi] * len(kids), inplace=True)
    iron = magpy.Collection(*kids, override_parent=True)
    magnet.meshing = int(magnet_cells)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        F, _ = getFT(iron.sources_all, magnet, anchor=pos)
    res = MMRForce(tuple(float(f) for f in np.ravel(F)), pos, cells, int(magnet_cells), time.perf_counter() - t0)
    if use_cache:
        try:
            _write_json_atomic(path, asdict(res))
        except OSError:
            pass
    return res


def radial_stiffness(geometry: MMAGeometry, offset: float = 0.5e-3, cells=DEFAULT_CELLS, magnet_cells: int = 200,
                     use_cache: bool = True, engine: str = "fe", mesh: str | float = "coarse") -> float:
    """Radial stiffness [N/m] of the centred magnet (negative: destabilising).

    ``engine="mmr"``: k_r = -F_x(offset)/offset from magpylib-material-response (``cells``,
    ``magnet_cells``); ``engine="fe"``: the m = 1 FE perturbation (``mesh``; ``offset`` unused).

    Parameters
    ----------
    geometry : MMAGeometry
        Actuator geometry [m] and materials.
    offset : float
        Radial magnet offset e [m] for the MMR engine, in (0, 5e-3) (default 0.5e-3).
    cells : tuple of int
        (circumferential, radial, axial) back-iron cells (MMR engine).
    magnet_cells : int
        Magnet mesh cells (MMR engine, default 200).
    use_cache : bool
        Use the JSON result cache (MMR engine, default True).
    engine : {"fe", "mmr"}
        Computation engine (default ``"fe"``, about a second, as the module docstring and
        ``nanopos design mma --radial`` use; ``"mmr"`` takes minutes).
    mesh : str or float
        Mesh preset or maximum element size [m] (FE engine, default ``"coarse"``).

    Returns
    -------
    float
        Radial stiffness k_r [N/m].

    Raises
    ------
    NanoposError
        If ``engine`` is unknown, ``offset`` is out of range, or MMR-only arguments (``offset``,
        ``cells``, ``magnet_cells``, ``use_cache``) are given with ``engine="fe"``.
    """
    if engine == "fe":
        from nanopos.actuator.magnetics import radial_stiffness_fe

        given = [k for k, v, d in (("offset", offset, 0.5e-3), ("cells", tuple(cells), DEFAULT_CELLS),
                                   ("magnet_cells", magnet_cells, 200), ("use_cache", use_cache, True)) if v != d]
        if given:
            raise NanoposError(f"{', '.join(given)} apply to engine='mmr' (the moment method); the default "
                               "engine 'fe' takes mesh only: pass engine='mmr' or drop them")

        return radial_stiffness_fe(geometry, mesh)
    if engine != "mmr":
        raise NanoposError(f"unknown radial-stiffness engine '{engine}'; choose fe or mmr")
    if not (0 < offset < 5e-3):
        raise NanoposError("offset must be in (0, 5 mm) (metres)")
    r = mmr_force(geometry, (offset, 0.0, 0.0), cells, magnet_cells, use_cache)
    return -r.force[0] / offset
