"""MMA design summary from the FE engine, cached force-stroke curves, and the twin's API.

:func:`mma_design` evaluates an MMA geometry and coil against the drive limits (Eqs.
(2.3)-(2.7), (2.10), Fig. 2.9) with the axisymmetric FE solve of
:mod:`nanopos.actuator.magnetics`.  The curves K_t(x) [N/A] and F0(x) [N] are cached as
JSON (never pickle) under ``$NANOPOS_CACHE_DIR`` (default ``$XDG_CACHE_HOME/nanopos`` or
``~/.cache/nanopos``) keyed by a hash of the geometry, turns and mesh, and in memory.

:func:`mma_force_profile` is what the digital twin uses: it returns K_t(x), F0(x), R and L
from the source named in the MMA parameter set ([twin] source = "thesis" | "fe"; default:
the bundled ``mma``).
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy.interpolate import CubicSpline

from nanopos import params as _params
from nanopos.actuator import coil as _coil
from nanopos.actuator import magnetics as _mag
from nanopos.actuator import mma as _lumped
from nanopos.actuator.geometry import MMAGeometry
from nanopos.actuator.tradeoff import resolve_driver_rating
from nanopos.errors import NanoposError

SOURCES = ("fe", "thesis")
_MEMORY: dict[str, dict[str, Any]] = {}
_CACHE_VERSION = 1


def cache_dir() -> Path:
    """Folder of the on-disk curve cache (``$NANOPOS_CACHE_DIR`` or the user cache dir)."""
    env = os.environ.get("NANOPOS_CACHE_DIR")
    if env:
        return Path(env) / "mma"
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "nanopos" / "mma"


def _write_json_atomic(path: Path, obj: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            json.dump(obj, fh)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def fe_curves(geometry: MMAGeometry, turns_per_coil: float, mesh: str | float = "coarse",
              n_kt: int = 41, n_f0: int = 6, use_cache: bool = True) -> dict[str, Any]:
    """FE curves over the magnet's full allowed stroke +/-(l_m - l_g)/2 (Eq. 2.10).

    Returns a dict with ``x_kt`` [m], ``kt`` [N/A] (one coil solve, reciprocity),
    ``x_f0`` [m] and ``f0`` [N] (``n_f0`` magnet solves for x >= 0, mirrored: F0 is odd),
    ``inductance`` [H], ``iron_b_per_amp`` [T/A] and ``iron_b_magnet`` [T].

    Parameters
    ----------
    geometry : MMAGeometry
        Actuator geometry [m] and materials; must leave a stroke (l_m > l_g).
    turns_per_coil : float
        Turns per coil [-].
    mesh : str or float
        FE mesh preset (a key of ``MESH_PRESETS``) or maximum element size [m] (default ``"coarse"``).
    n_kt : int
        Number of K_t positions over the full stroke (default 41).
    n_f0 : int
        Number of magnet-only solves for x >= 0 (default 6).
    use_cache : bool
        Use the in-memory and on-disk JSON cache (default True).

    Returns
    -------
    dict
        ``x_kt`` (shape (n_kt,)) [m], ``kt`` (shape (n_kt,)) [N/A], ``x_f0`` and ``f0``
        (shape (2 n_f0 - 1,)) [m], [N], ``inductance`` [H], ``iron_b_per_amp`` [T/A],
        ``iron_b_magnet`` [T] and ``n_dofs`` (FE degrees of freedom).

    Raises
    ------
    NanoposError
        If the magnet is not longer than the coil separation (no stroke, Eq. 2.10).
    """
    xmax = geometry.max_stroke()
    if xmax <= 0:
        raise NanoposError(
            f"magnet length {geometry.magnet_length*1e3:.4g} mm leaves no stroke with a coil separation of "
            f"{geometry.coil_separation*1e3:.4g} mm (Eq. 2.10 needs l_m > l_g)")
    key = f"{geometry.key()}-{turns_per_coil:.6g}-{mesh}-{n_kt}-{n_f0}-v{_CACHE_VERSION}"
    if use_cache and key in _MEMORY:
        return _MEMORY[key]
    path = cache_dir() / f"{key}.json"
    if use_cache and path.is_file():
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
            data = {k: (np.asarray(v) if isinstance(v, list) else v) for k, v in data.items()}
            _MEMORY[key] = data
            return data
        except (OSError, ValueError):
            pass  # a corrupt cache entry is recomputed
    x_kt = np.linspace(-xmax, xmax, n_kt)
    sol = _mag.coil_solve(geometry, turns_per_coil, x=x_kt, mesh=mesh)
    xp = np.linspace(0.0, xmax, n_f0)
    fp = _mag.reluctance_force(geometry, xp, mesh=mesh)
    fp[0] = 0.0  # exactly zero by symmetry at the centre
    x_f0 = np.concatenate([-xp[:0:-1], xp])
    f0 = np.concatenate([-fp[:0:-1], fp])
    data = {"x_kt": x_kt, "kt": sol.force_constant, "x_f0": x_f0, "f0": f0,
            "inductance": sol.inductance, "iron_b_per_amp": sol.peak_iron_flux_density_per_amp,
            "iron_b_magnet": float(_mag.magnet_field_peak_iron(geometry, mesh=mesh)), "n_dofs": int(sol.n_dofs)}
    _MEMORY[key] = data
    if use_cache:
        try:
            _write_json_atomic(path, {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in data.items()})
        except OSError:
            pass  # an unwritable cache folder only costs time
    return data


@dataclass(frozen=True)
class MMADesign:
    """Evaluated MMA design (SI units).  See :func:`mma_design`.

    Attributes
    ----------
    geometry : MMAGeometry
        Actuator geometry [m] and materials.
    wire_diameter : float
        Bare wire diameter [m].
    copper_fill : float
        Copper fill factor [-].
    turns_per_coil : float
        Turns per coil [-].
    resistance : float
        Coil resistance R [ohm] (all coils in series).
    inductance : float
        Coil inductance L [H] (FE).
    electrical_time_constant : float
        Electrical time constant tau_e = L/R [s].
    force_constant : float
        K_t at x = 0 [N/A].
    force_constant_min : float
        Smallest K_t over +/- stroke [N/A].
    nonuniformity : float
        (K_t(0) - min K_t)/K_t(0) over +/- stroke [-].
    actuator_constant : float
        K_t/sqrt(R) [N/sqrt(W)].
    moving_mass : float
        Moving (magnet) mass m_a [kg].
    beta : float
        beta = K_t/sqrt(R m_a) [sqrt(Hz)] (FE).
    beta_lumped : float
        Eq. (2.6) with the same fill [sqrt(Hz)].
    max_current : float
        Largest continuous current [A], min(sqrt(P/R), V/R).
    max_voltage_at_power : float
        Voltage at the power limit, sqrt(P R) [V].
    force_at_max_current : float
        K_t(0) i_max [N].
    force_at_power_limit : float
        (K_t/sqrt(R)) sqrt(P_max) [N], ignoring the voltage limit.
    reluctance_force_at_stroke : float
        F0(+stroke) [N] (negative: towards the centre).
    peak_iron_flux_density : float
        Peak back-iron flux density, magnet + coil at i_max [T] (upper bound).
    stroke : float
        Design stroke Delta_0 (one side) [m].
    power_limit : float
        Drive power limit P [W].
    voltage_limit : float or None
        Drive voltage limit V [V]; None: no voltage limit.
    warnings : tuple of str
        Design warnings (coil shorter than Eq. 2.11, iron saturation).
    curves : dict
        The FE curves of :func:`fe_curves`.
    """

    geometry: MMAGeometry
    wire_diameter: float
    copper_fill: float
    turns_per_coil: float
    resistance: float
    inductance: float
    electrical_time_constant: float
    force_constant: float          # K_t at x = 0 [N/A]
    force_constant_min: float      # smallest K_t over +/- stroke [N/A]
    nonuniformity: float           # (K_t(0) - min K_t)/K_t(0) over +/- stroke [-]
    actuator_constant: float       # K_t/sqrt(R) [N/sqrt(W)]
    moving_mass: float             # [kg]
    beta: float                    # [sqrt(Hz)]
    beta_lumped: float             # Eq. (2.6) with the same fill [sqrt(Hz)]
    max_current: float             # [A], min(sqrt(P/R), V/R)
    max_voltage_at_power: float    # sqrt(P R) [V]
    force_at_max_current: float    # K_t(0) i_max [N]
    force_at_power_limit: float    # (K_t/sqrt(R)) sqrt(P_max) [N], ignoring the voltage limit
    reluctance_force_at_stroke: float  # F0(+stroke) [N] (negative: towards the centre)
    peak_iron_flux_density: float  # magnet + coil at i_max [T] (upper bound)
    stroke: float
    power_limit: float
    voltage_limit: float | None
    warnings: tuple[str, ...] = ()
    curves: dict[str, Any] = field(default_factory=dict, repr=False)

    def summary(self) -> dict[str, float | str | list]:
        """A JSON-ready dict in SI units."""
        out: dict[str, Any] = {k: getattr(self, k) for k in (
            "wire_diameter", "copper_fill", "turns_per_coil", "resistance", "inductance",
            "electrical_time_constant", "force_constant", "force_constant_min", "nonuniformity",
            "actuator_constant", "moving_mass", "beta", "beta_lumped", "max_current", "max_voltage_at_power",
            "force_at_max_current", "force_at_power_limit", "reluctance_force_at_stroke",
            "peak_iron_flux_density", "stroke", "power_limit", "voltage_limit")}
        out["electrical_corner_frequency"] = 1.0 / (2 * math.pi * self.electrical_time_constant)
        out["warnings"] = list(self.warnings)
        return out


def mma_design(geometry: MMAGeometry | None = None, wire_diameter: float | None = None,
               copper_fill: float | None = None, stroke: float | None = None, power_limit: float | None = None,
               voltage_limit: float | None = None, resistivity: float | None = None,
               driver_rating: float | None = None, mesh: str | float = "coarse",
               use_cache: bool = True, ps: "_params.ParameterSet | None" = None,
               driver_ps: "_params.ParameterSet | None" = None) -> MMADesign:
    """Evaluate an MMA: coil (turns, R, L, tau_e), K_t(x) and F0(x) by FE, K_t/sqrt(R), beta,
    current/voltage/force at the drive limits.

    Parameters
    ----------
    geometry : MMAGeometry, optional
        Default: the geometry of ``ps``.
    wire_diameter, copper_fill, stroke, resistivity : float, optional
        Bare wire diameter [m], copper fill [-], design stroke [m] (one side), copper
        resistivity [ohm m]; default: the values of ``ps``.
    power_limit, voltage_limit : float, optional
        Drive limits [W], [V]; default: ``power_rating`` and ``supply_voltage_limit`` of
        ``driver_ps``.
    driver_rating : float, optional
        Power above which the design is refused [W]; default: ``power_rating`` of ``driver_ps``.
    mesh : str or float
        FE mesh preset or element size.
    use_cache : bool
        Use the curve cache.
    ps : ParameterSet, optional
        MMA parameter set (default: the bundled thesis set ``mma``).
    driver_ps : ParameterSet, optional
        Driver parameter set (default: the bundled thesis set ``driver``).

    Returns
    -------
    MMADesign

    Raises
    ------
    NanoposError
        Negative sizes, coils that do not fit the back iron, a wire that does not fit the
        winding window, a stroke beyond Eq. (2.10), a power above the driver rating.
    """
    ps = _params.resolve(ps, "mma")
    dr = _params.resolve(driver_ps, "driver")
    driver_rating = resolve_driver_rating(driver_rating, dr)
    g = geometry or MMAGeometry.from_params(ps)
    d = ps.value("wire_diameter") if wire_diameter is None else float(wire_diameter)
    f = ps.value("copper_fill") if copper_fill is None else float(copper_fill)
    s = ps.value("stroke") if stroke is None else float(stroke)
    P = dr.value("power_rating") if power_limit is None else float(power_limit)
    V = dr.value("supply_voltage_limit") if voltage_limit is None else voltage_limit
    rho = ps.value("copper_resistivity") if resistivity is None else float(resistivity)
    n_coils = int(ps.value("n_coils"))
    if not (math.isfinite(P) and P > 0):
        raise NanoposError(f"power limit must be a positive number of watts, got {P!r}")
    if P > driver_rating * (1 + 1e-12):
        raise NanoposError(f"power {P:g} W is above the driver rating of {driver_rating:g} W "
                           f"(by {P - driver_rating:g} W); §2.3 limits the MMA to the driver rating")
    if V is not None and not (math.isfinite(V) and V > 0):
        raise NanoposError(f"voltage limit must be a positive number of volts, got {V!r}")
    if not (math.isfinite(rho) and rho > 0):
        raise NanoposError(f"resistivity must be positive (ohm m), got {rho!r}")
    g.check_stroke(s)
    if not (math.isfinite(d) and d > 0):
        raise NanoposError(f"wire diameter must be a positive length in metres, got {d!r}")
    N = float(_coil.coil_turns(d, g.coil_thickness, g.coil_length, f))
    if N < 1:
        raise NanoposError(f"a {d*1e3:.3g} mm wire gives {N:.2g} turns in the winding window; need at least 1")
    R = float(_coil.coil_resistance(N, d, g.coil_inner_radius, g.coil_thickness, n_coils, rho))
    curves = fe_curves(g, N, mesh=mesh, use_cache=use_cache)
    kt_s = CubicSpline(curves["x_kt"], curves["kt"])
    f0_s = CubicSpline(curves["x_f0"], curves["f0"])
    xs = np.linspace(-s, s, 201)
    kt0 = float(kt_s(0.0))
    ktmin = float(np.min(kt_s(xs)))
    L = float(curves["inductance"])
    tau, _ = _coil.electrical_time_constant(L, R)
    m = g.magnet_mass
    imax = float(_coil.max_continuous_current(R, P, V))
    warnings = []
    lc_min = float(_lumped.min_coil_length(s, g.magnet_radius))
    if g.coil_length < lc_min:
        warnings.append(f"coil length {g.coil_length*1e3:.3g} mm is below Eq. (2.11) 2*Delta_0 + r_m = "
                        f"{lc_min*1e3:.3g} mm: expect a larger force drop at the stroke ends")
    bpk = float(curves["iron_b_magnet"] + curves["iron_b_per_amp"] * imax)
    sat = ps.value("iron_saturation")
    if bpk > sat:
        warnings.append(f"peak back-iron flux density {bpk:.2f} T exceeds saturation {sat:.2f} T: the linear-iron "
                        f"FE overestimates the force")
    lp = g.coil_length
    beta_l = float(_lumped.beta_closed_form(g.remanence, g.magnet_length, lp, g.magnet_radius, g.coil_thickness,
                                            rho, g.magnet_density, f))
    return MMADesign(
        geometry=g, wire_diameter=d, copper_fill=f, turns_per_coil=N, resistance=R, inductance=L,
        electrical_time_constant=float(tau), force_constant=kt0, force_constant_min=ktmin,
        nonuniformity=(kt0 - ktmin) / kt0, actuator_constant=kt0 / math.sqrt(R), moving_mass=m,
        beta=kt0 / math.sqrt(R * m), beta_lumped=beta_l, max_current=imax,
        max_voltage_at_power=math.sqrt(P * R), force_at_max_current=kt0 * imax,
        force_at_power_limit=kt0 / math.sqrt(R) * math.sqrt(P), reluctance_force_at_stroke=float(f0_s(s)),
        peak_iron_flux_density=bpk, stroke=s, power_limit=P, voltage_limit=V, warnings=tuple(warnings),
        curves=curves)


# ------------------------------------------------------------------ twin API
@dataclass(frozen=True)
class MMAForceProfile:
    """Force-stroke model of the MMA for the digital twin: F(x, i) = F0(x) + K_t(x) i.

    ``x`` is the magnet (stage) position [m] from the centre of the stroke, ``i`` the coil
    current [A].  ``source`` says where the numbers come from; ``provenance`` explains each.

    Attributes
    ----------
    source : str
        Where the constants come from: ``"fe"`` or ``"thesis"``.
    x_range : tuple of float
        (lowest, highest) modelled magnet position [m]; positions outside are refused.
    resistance : float
        Coil resistance R [ohm].
    inductance : float
        Coil inductance L [H].
    moving_mass : float
        Moving (magnet) mass m_a [kg].
    provenance : dict of str to str
        Origin of each constant, keyed by ``"kt"``, ``"f0"``, ``"resistance"``,
        ``"inductance"``, ``"moving_mass"``.
    """

    source: str
    x_range: tuple[float, float]
    resistance: float     # [ohm]
    inductance: float     # [H]
    moving_mass: float    # [kg]
    _kt: Any = field(repr=False)
    _f0: Any = field(repr=False)
    provenance: dict[str, str] = field(default_factory=dict)

    def _check(self, x) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        lo, hi = self.x_range
        if np.any(x < lo - 1e-12) or np.any(x > hi + 1e-12):
            raise NanoposError(f"magnet position outside the modelled range [{lo*1e3:.3g}, {hi*1e3:.3g}] mm")
        return x

    def kt(self, x):
        """Force constant K_t(x) [N/A]."""
        return self._kt(self._check(x))

    def f0(self, x):
        """Zero-current magnet/back-iron force F0(x) [N] (negative for x > 0: towards the centre)."""
        return self._f0(self._check(x))

    def force(self, x, current):
        """Total axial force [N] on the mover: F0(x) + K_t(x) i.

        Parameters
        ----------
        x : float or array_like
            Magnet position [m], within ``x_range``.
        current : float or array_like
            Coil current i [A] (broadcast against ``x``).

        Returns
        -------
        numpy.ndarray
            Axial force [N].

        Raises
        ------
        NanoposError
            If ``x`` is outside ``x_range``.
        """
        return self.f0(x) + self.kt(x) * np.asarray(current, dtype=float)


def mma_force_profile(source: str | None = None, geometry: MMAGeometry | None = None,
                      mesh: str | float = "coarse", use_cache: bool = True,
                      ps: "_params.ParameterSet | None" = None,
                      driver_ps: "_params.ParameterSet | None" = None) -> MMAForceProfile:
    """The MMA constants the twin uses, from ``source`` = "fe" or "thesis".

    ``ps`` is the MMA parameter set and ``driver_ps`` the driver set (drive limits of the FE
    design); both default to the bundled thesis sets.  ``source=None`` takes the source from
    ``ps`` ([twin] source).
    * "fe": K_t(x) and F0(x) from the FE solve of ``geometry`` (default: thesis design with
      the assumed copper fill), R from the coil model, L from the FE.
    * "thesis": K_t(0) = (K_t/sqrt(R)) sqrt(R) from Table 2.1 (4.5 N/sqrt(W), 44.3 ohm),
      K_t(x) = K_t(0) (1 - u (x/Delta_0)^2) with the Table 2.1 non-uniformity u = 9 % (the
      parabolic shape is an assumption; Fig. 2.7 itself is not available), R and L of
      Table 2.1, m_a = 106 g; F0(x) is the FE curve, since the thesis gives no number for it.

    Parameters
    ----------
    source : {"fe", "thesis"}, optional
        Source of the constants; None: ``[twin] source`` of ``ps`` (``"thesis"`` if unset).
    geometry : MMAGeometry, optional
        Geometry of the FE design; default: the geometry of ``ps``.
    mesh : str or float
        FE mesh preset or maximum element size [m] (default ``"coarse"``).
    use_cache : bool
        Use the FE curve cache (default True).
    ps : ParameterSet, optional
        MMA parameter set (default: the bundled thesis set ``mma``).
    driver_ps : ParameterSet, optional
        Driver parameter set (default: the bundled thesis set ``driver``).

    Returns
    -------
    MMAForceProfile

    Raises
    ------
    NanoposError
        If ``source`` is unknown, or as :func:`mma_design`.
    """
    ps = _params.resolve(ps, "mma")
    if source is None:
        source = str(ps.section("twin").get("source", "thesis"))
    if source not in SOURCES:
        raise NanoposError(f"unknown MMA constants source '{source}'; choose from {', '.join(SOURCES)}")
    des = mma_design(geometry, mesh=mesh, use_cache=use_cache, ps=ps, driver_ps=driver_ps)
    c = des.curves
    x_range = (float(c["x_kt"][0]), float(c["x_kt"][-1]))
    f0 = CubicSpline(c["x_f0"], c["f0"])
    if source == "fe":
        kt = CubicSpline(c["x_kt"], c["kt"])
        return MMAForceProfile("fe", x_range, des.resistance, des.inductance, des.moving_mass, kt, f0, {
            "kt": f"axisymmetric FE (scikit-fem P2, {mesh} mesh), reciprocity, {des.turns_per_coil:.0f} turns/coil",
            "f0": "axisymmetric FE magnet-only solves (iron minus iron-free)",
            "resistance": f"coil model: fill {des.copper_fill:g}, wire {des.wire_diameter*1e3:.3g} mm",
            "inductance": "FE field energy at 1 A", "moving_mass": "magnet volume x assumed density"})
    R = ps.value("thesis_resistance")
    kt0 = ps.value("thesis_actuator_constant") * math.sqrt(R)
    u = ps.value("thesis_nonuniformity")
    s = ps.value("stroke")
    kt = lambda x: kt0 * (1.0 - u * (np.asarray(x) / s) ** 2)  # noqa: E731
    return MMAForceProfile("thesis", x_range, R, ps.value("thesis_inductance"), ps.value("thesis_moving_mass"),
                           kt, f0, {
                               "kt": "Table 2.1: 4.5 N/sqrt(W) x sqrt(44.3 ohm) = %.2f N/A; parabolic 9 %% drop at "
                                     "+/-5 mm (shape assumed)" % kt0,
                               "f0": "FE curve (thesis Fig. 2.8 has no stated number)",
                               "resistance": "Table 2.1 (measured)", "inductance": "Table 2.1",
                               "moving_mass": "Table 2.1"})


def beta_map_fe(magnet_radius, coil_thickness, geometry: MMAGeometry | None = None, copper_fill: float | None = None,
                resistivity: float | None = None, mesh: str | float = "coarse",
                ps: "_params.ParameterSet | None" = None):
    """FE beta [sqrt(Hz)] on a grid of magnet radius x coil thickness [m] (Fig. 2.6 analog).

    Everything else as ``geometry`` (default: the geometry of ``ps``, the MMA parameter set,
    itself defaulting to the bundled thesis set ``mma``).  K_t(0) from one coil solve per
    point; R from the coil model; m_a the magnet mass.  beta does not depend on the wire
    diameter (K_t ~ N, R ~ N), so a nominal wire is used.  Shape (len(thickness), len(radius)).

    Parameters
    ----------
    magnet_radius : float or array_like, shape (Nr,)
        Magnet radii r_m [m].
    coil_thickness : float or array_like, shape (Nt,)
        Coil thicknesses t_c [m].
    geometry : MMAGeometry, optional
        Geometry for all other dimensions; default: the geometry of ``ps``.
    copper_fill : float, optional
        Copper fill factor [-]; default: ``copper_fill`` of ``ps``.
    resistivity : float, optional
        Copper resistivity [ohm m]; default: ``copper_resistivity`` of ``ps``.
    mesh : str or float
        FE mesh preset or maximum element size [m] (default ``"coarse"``).
    ps : ParameterSet, optional
        MMA parameter set (default: the bundled thesis set ``mma``).

    Returns
    -------
    numpy.ndarray, shape (Nt, Nr)
        FE beta [sqrt(Hz)], rows over ``coil_thickness``.
    """
    from dataclasses import replace

    ps = _params.resolve(ps, "mma")
    g0 = geometry or MMAGeometry.from_params(ps)
    f = ps.value("copper_fill") if copper_fill is None else float(copper_fill)
    rho = ps.value("copper_resistivity") if resistivity is None else float(resistivity)
    d = ps.value("wire_diameter")
    rr = np.atleast_1d(np.asarray(magnet_radius, dtype=float))
    tt = np.atleast_1d(np.asarray(coil_thickness, dtype=float))
    out = np.empty((tt.size, rr.size))
    for i, t in enumerate(tt):  # one FE solve per design point
        for j, r in enumerate(rr):
            g = replace(g0, magnet_radius=float(r), coil_thickness=float(t))
            N = float(_coil.coil_turns(d, g.coil_thickness, g.coil_length, f))
            R = float(_coil.coil_resistance(N, d, g.coil_inner_radius, g.coil_thickness, 2, rho))
            kt = float(_mag.coil_solve(g, N, x=[0.0], mesh=mesh).force_constant[0])
            out[i, j] = kt / math.sqrt(R * g.magnet_mass)
    return out


@dataclass(frozen=True)
class FEProportionOptimum:
    """Result of :func:`optimise_proportions_fe` (lengths in metres, beta in sqrt(Hz)).

    Attributes
    ----------
    magnet_radius : float
        Optimal magnet radius r_m [m].
    coil_thickness : float
        Optimal coil thickness t_c [m].
    beta : float
        FE beta at the optimum [sqrt(Hz)].
    beta_design : float
        FE beta of the starting geometry [sqrt(Hz)].
    evaluations : int
        Number of distinct FE beta evaluations.
    active : tuple of str
        Constraints active at the optimum (``"magnet radius (Eq. 2.11)"``, ``"outer radius"``).
    """

    magnet_radius: float
    coil_thickness: float
    beta: float
    beta_design: float
    evaluations: int
    active: tuple[str, ...]


def optimise_proportions_fe(geometry: MMAGeometry | None = None, stroke: float | None = None,
                            max_outer_radius: float | None = 36.8e-3, radius_bounds=(4e-3, 25e-3),
                            thickness_bounds=(3e-3, 25e-3), mesh: str | float = "coarse",
                            ps: "_params.ParameterSet | None" = None) -> FEProportionOptimum:
    """Best (r_m, t_c) for the FE beta at fixed l_m and l_c (the thesis' Fig. 2.6 question).

    Constraints: Eq. (2.11) l_c >= 2 Delta_0 + r_m (so r_m <= l_c - 2 Delta_0), Eq. (2.10) on the
    magnet length (checked), and the radial size r_m + gap + bobbin + t_c + t_s <= ``max_outer_radius``.
    Bounded Nelder-Mead on the FE beta (one coil solve per evaluation) with the radial size as
    a penalty.  ``ps`` is the MMA parameter set (geometry, stroke, coil data; default: the
    bundled thesis set ``mma``).

    Parameters
    ----------
    geometry : MMAGeometry, optional
        Starting geometry (l_m, l_c and the rest are kept); default: the geometry of ``ps``.
    stroke : float, optional
        Stroke Delta_0 (one side) [m]; default: ``stroke`` of ``ps``.
    max_outer_radius : float or None
        Radial size limit [m] (default 36.8e-3); None: no limit.
    radius_bounds : tuple of float
        (min, max) magnet radius [m] (default (4e-3, 25e-3)).
    thickness_bounds : tuple of float
        (min, max) coil thickness [m] (default (3e-3, 25e-3)).
    mesh : str or float
        FE mesh preset or maximum element size [m] (default ``"coarse"``).
    ps : ParameterSet, optional
        MMA parameter set (default: the bundled thesis set ``mma``).

    Returns
    -------
    FEProportionOptimum

    Raises
    ------
    NanoposError
        If the stroke exceeds Eq. (2.10), Eq. (2.11) leaves no magnet radius, or the radius
        limit is too small.
    """
    from scipy.optimize import minimize

    ps = _params.resolve(ps, "mma")
    g0 = geometry or MMAGeometry.from_params(ps)
    s = ps.value("stroke") if stroke is None else float(stroke)
    g0.check_stroke(s)
    r_hi = min(radius_bounds[1], g0.coil_length - 2 * s)
    if r_hi <= radius_bounds[0]:
        raise NanoposError(f"coil length {g0.coil_length*1e3:.3g} mm leaves no magnet radius above "
                           f"{radius_bounds[0]*1e3:.3g} mm under Eq. (2.11) l_c >= 2 Delta_0 + r_m")
    fixed = g0.mechanical_gap + g0.bobbin_wall + g0.back_iron_thickness
    _lumped.check_outer_radius(max_outer_radius, radius_bounds[0] + thickness_bounds[0] + fixed)
    n = [0]
    cache: dict[tuple[float, float], float] = {}

    def beta_at(r, t):
        key = (round(r, 9), round(t, 9))
        if key not in cache:
            n[0] += 1
            cache[key] = float(beta_map_fe([r], [t], g0, mesh=mesh, ps=ps)[0, 0])
        return cache[key]

    def obj(p):
        r, t = p * 1e-3
        pen = 0.0
        if max_outer_radius is not None:
            over = r + t + fixed - max_outer_radius
            if over > 0:
                pen = 1e4 * over
                t = max(thickness_bounds[0], max_outer_radius - fixed - r)
        return -beta_at(r, t) + pen

    x0 = np.array([min(g0.magnet_radius, r_hi), g0.coil_thickness]) * 1e3
    if max_outer_radius is not None and (x0[0] + x0[1]) * 1e-3 + fixed > max_outer_radius:
        x0[1] = (max_outer_radius - fixed) * 1e3 - x0[0]
    res = minimize(obj, x0, method="Nelder-Mead",
                   bounds=[(radius_bounds[0] * 1e3, r_hi * 1e3), (thickness_bounds[0] * 1e3, thickness_bounds[1] * 1e3)],
                   options={"xatol": 0.05, "fatol": 1e-3, "maxfev": 80})
    r, t = res.x * 1e-3
    if max_outer_radius is not None:
        t = min(t, max_outer_radius - fixed - r)
    active = []
    if abs(r - r_hi) < 1e-4 and r_hi < radius_bounds[1]:
        active.append("magnet radius (Eq. 2.11)")
    if max_outer_radius is not None and abs(r + t + fixed - max_outer_radius) < 1e-4:
        active.append("outer radius")
    return FEProportionOptimum(float(r), float(t), beta_at(r, t), beta_at(g0.magnet_radius, g0.coil_thickness),
                               n[0], tuple(active))
