"""Symmetric double-parallelogram (DP) flexure bearing of the single-axis stage, §2.3.3.

The bearing is two DPFMs in parallel (one each side of the motion stage); each DPFM is two
PFMs in series through a secondary stage; each PFM is two beams (thickness T in-plane,
width W out-of-plane, length L, spacing B).  Models:

* motion stiffness: 12 EI/L^3 per beam, Eq. (4.1) with p = 0 (k_PFM = 2 a EI/L^3, k_DPFM =
  a EI/L^3, Eq. (4.7)); bearing = 2 k_DPFM;
* yield-limited stroke: a fixed-guided beam deflected by d carries sigma = 3 E T d / L^2;
  each PFM takes half the stage stroke;
* natural frequency with the moving masses (stage, actuator mover, secondary stages that
  move half as far: effective mass m_s/4 each);
* in-plane off-axis (bearing-direction, "X") stiffness versus stroke from the beam constraint
  model: elastic + elastokinematic axial compliance of the PFMs (Eq. 4.2) in series with the
  DPFM's kinematic compliance 2 i^2 D^2/(k_PFM L^2): an axial load is taken up by a
  transverse shift of the secondary stage (the linearised Eq. (4.9) with the secondary free);
* out-of-plane ("Z") stiffness: guided-beam bending about the strong axis plus the torsion the
  Z load causes through the in-plane S-shaped deflection (energy method, the torque arm is the
  deflected centre line, the redundant end torque minimising the energy).  This part is not in
  the beam constraint model (which is planar) and is an engineering estimate;
* snap-in check: the smallest off-axis stiffness over the stroke against the actuator's
  negative (destabilising) stiffness, passed in as a number.

Parameters flow explicitly: material, design safety factor, secondary-stage mass and the
actuator's negative stiffness come from the bearing parameter set ``ps``; the design stroke,
the stage mass and the actuator moving mass have their one home in the MMA set ``mma_ps``
(``stroke``, ``stage_mass``, ``thesis_moving_mass``).  Both default to the bundled thesis sets.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from nanopos import params
from nanopos.errors import NanoposError
from nanopos.flexure import pfm as _pfm

N_BEAMS_PER_PFM = 2


def _pos(name: str, value: float, allow_zero: bool = False) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise NanoposError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(v) or v < 0 or (v == 0 and not allow_zero):
        raise NanoposError(f"{name} must be {'>= 0' if allow_zero else '> 0'} (SI units), got {value!r}")
    return v


def beam_motion_stiffness(youngs_modulus, width, thickness, length):
    """Fixed-guided beam transverse stiffness 12 E I / L^3 [N/m], I = W T^3/12 (Eq. 4.1, p = 0).

    Parameters
    ----------
    youngs_modulus : float or array_like
        Young's modulus E [Pa].
    width : float or array_like
        Beam width W (out of plane) [m].
    thickness : float or array_like
        Beam thickness T (in plane) [m].
    length : float or array_like
        Beam length L [m].

    Returns
    -------
    numpy.ndarray
        Stiffness of one beam [N/m].

    Raises
    ------
    NanoposError
        If an input is not positive and finite.
    """
    return 12.0 * _pfm.bending_stiffness_scale(youngs_modulus, width, thickness, length)


def dp_motion_stiffness(youngs_modulus, width, thickness, length):
    """Symmetric DP bearing motion stiffness [N/m]: 2 DPFMs x (2 PFMs in series) x 2 beams = 2 k_beam.

    Parameters
    ----------
    youngs_modulus : float or array_like
        Young's modulus E [Pa].
    width : float or array_like
        Beam width W (out of plane) [m].
    thickness : float or array_like
        Beam thickness T (in plane) [m].
    length : float or array_like
        Beam length L [m].

    Returns
    -------
    numpy.ndarray
        Motion stiffness of the bearing [N/m].

    Raises
    ------
    NanoposError
        If an input is not positive and finite.
    """
    return 2.0 * beam_motion_stiffness(youngs_modulus, width, thickness, length)


def beam_bending_stress(youngs_modulus, thickness, length, beam_deflection):
    """Peak bending stress of a fixed-guided beam, sigma = 3 E T d / L^2 [Pa].

    Parameters
    ----------
    youngs_modulus : float or array_like
        Young's modulus E [Pa].
    thickness : float or array_like
        Beam thickness T (in plane) [m].
    length : float or array_like
        Beam length L [m].
    beam_deflection : float or array_like
        Transverse deflection d of the beam [m] (sign ignored).

    Returns
    -------
    numpy.ndarray
        σ [Pa].
    """
    return 3.0 * np.asarray(youngs_modulus) * np.asarray(thickness) * np.abs(beam_deflection) / np.asarray(length) ** 2


def safety_factor(yield_strength, youngs_modulus, thickness, length, stroke):
    """Yield safety factor at a stage stroke [m] (each PFM deflects stroke/2).

    Parameters
    ----------
    yield_strength : float or array_like
        Yield strength [Pa].
    youngs_modulus : float or array_like
        Young's modulus E [Pa].
    thickness : float or array_like
        Beam thickness T (in plane) [m].
    length : float or array_like
        Beam length L [m].
    stroke : float or array_like
        Stage stroke [m].

    Returns
    -------
    numpy.ndarray
        Yield strength / peak stress [-].
    """
    return yield_strength / beam_bending_stress(youngs_modulus, thickness, length, np.asarray(stroke) / 2.0)


def yield_limited_stroke(yield_strength, youngs_modulus, thickness, length, safety=4.0):
    """Largest stage stroke [m] (one side) keeping ``safety`` against yield.

    Parameters
    ----------
    yield_strength : float or array_like
        Yield strength [Pa].
    youngs_modulus : float or array_like
        Young's modulus E [Pa].
    thickness : float or array_like
        Beam thickness T (in plane) [m].
    length : float or array_like
        Beam length L [m].
    safety : float
        Safety factor against yield [-].

    Returns
    -------
    float or numpy.ndarray
        Stroke [m].
    """
    return 2.0 * yield_strength * length**2 / (safety * 3.0 * youngs_modulus * thickness)


def dp_natural_frequency(stiffness, stage_mass, moving_mass=0.0, secondary_mass=0.0, n_secondary=2):
    """sqrt(k / m_eff) / 2 pi [Hz], m_eff = stage + mover + n_secondary * m_secondary / 4.

    Parameters
    ----------
    stiffness : float or array_like
        Motion stiffness k [N/m].
    stage_mass : float
        Motion-stage mass [kg].
    moving_mass : float
        Actuator moving mass [kg].
    secondary_mass : float
        Mass of each secondary stage [kg].
    n_secondary : int
        Number of secondary stages.

    Returns
    -------
    float or numpy.ndarray
        Natural frequency [Hz].
    """
    m_eff = stage_mass + moving_mass + n_secondary * secondary_mass / 4.0
    return np.sqrt(stiffness / m_eff) / (2.0 * np.pi)


def dpfm_bearing_x_stiffness(youngs_modulus, width, thickness, length, stroke, i=_pfm.BCM_I,
                             r=_pfm.BCM_R, a=_pfm.BCM_A):
    """In-plane bearing-direction stiffness of one DPFM at stage displacement ``stroke`` [N/m].

    Series of: the two PFMs' axial stiffness EI/(c_x L^3) at deflection stroke/2 (Eq. 4.2)
    and the kinematic term k_PFM L^2 / (2 i^2 D^2) (D = stroke, secondary stage free).

    Parameters
    ----------
    youngs_modulus : float or array_like
        Young's modulus E [Pa].
    width : float or array_like
        Beam width W (out of plane) [m].
    thickness : float or array_like
        Beam thickness T (in plane) [m].
    length : float or array_like
        Beam length L [m].
    stroke : float or array_like
        Stage displacement D [m] (sign ignored).
    i : float
        BCM coefficient i (default ``BCM_I``), §4.4.1.
    r : float
        BCM coefficient r (default ``BCM_R``), §4.4.1.
    a : float
        BCM coefficient a (default ``BCM_A``), §4.4.1.

    Returns
    -------
    numpy.ndarray
        Stiffness [N/m].

    Raises
    ------
    NanoposError
        If a beam dimension or the modulus is not positive and finite.
    """
    d = np.abs(np.asarray(stroke, dtype=float))
    k_ax = _pfm.pfm_axial_stiffness(youngs_modulus, width, thickness, length, d / 2.0, r)
    k_pfm = 2.0 * a * _pfm.bending_stiffness_scale(youngs_modulus, width, thickness, length)
    with np.errstate(divide="ignore"):
        inv_kin = np.where(d > 0, 2.0 * i**2 * d**2 / (k_pfm * length**2), 0.0)
    return 1.0 / (2.0 / k_ax + inv_kin)


def beam_z_stiffness(youngs_modulus, shear_modulus, width, thickness, length, beam_deflection):
    """Out-of-plane stiffness of one guided beam deflected in-plane by ``beam_deflection`` [N/m].

    1/k = L^3/(12 E I_z) + (17/140) d^2 L / (G J), I_z = T W^3/12, J = W T^3/3 (1 - 0.63 T/W).
    The 17/140 factor is the integral of (y(s) - mean y)^2 for the S-shape y = d (3 s^2 - 2 s^3).

    Parameters
    ----------
    youngs_modulus : float or array_like
        Young's modulus E [Pa].
    shear_modulus : float or array_like
        Shear modulus G [Pa].
    width : float or array_like
        Beam width W (out of plane) [m].
    thickness : float or array_like
        Beam thickness T (in plane) [m].
    length : float or array_like
        Beam length L [m].
    beam_deflection : float or array_like
        In-plane deflection d of the beam [m].

    Returns
    -------
    numpy.ndarray
        Out-of-plane stiffness [N/m].
    """
    Iz = thickness * width**3 / 12.0
    J = width * thickness**3 / 3.0 * (1.0 - 0.63 * thickness / width)
    d = np.asarray(beam_deflection, dtype=float)
    return 1.0 / (length**3 / (12.0 * youngs_modulus * Iz) + (17.0 / 140.0) * d**2 * length / (shear_modulus * J))


@dataclass(frozen=True)
class DPBearing:
    """Result of :func:`dp_bearing` (SI units).

    Attributes
    ----------
    motion_stiffness : float
        Stiffness of the bearing along its motion axis [N/m].
    stroke : float
        Design stroke, one side [m].
    max_beam_stress : float
        Largest bending stress in a beam at the stroke [Pa].
    safety_factor : float
        Yield strength over the stress at the stroke [-].
    stroke_at_design_safety : float
        Stroke allowed by the design safety factor [m].
    natural_frequency : float
        Natural frequency along the motion axis with the moving masses [Hz].
    moving_mass : float
        Effective moving mass [kg]: stage + actuator + a quarter of each of the two
        secondary stages.
    offaxis_x_stiffness : float
        In-plane off-axis stiffness of the bearing (both DPFMs) at the stroke [N/m].
    offaxis_z_stiffness : float
        Out-of-plane (z) stiffness at the stroke [N/m].
    offaxis_x_stiffness_centre : float
        In-plane off-axis stiffness at zero displacement [N/m].
    offaxis_z_stiffness_centre : float
        Out-of-plane (z) stiffness at zero displacement [N/m].
    negative_stiffness : float
        The actuator's destabilising off-axis stiffness [N/m] (a positive number).
    snap_in_margin : float
        Smallest off-axis stiffness (x or z, at the centre and at the stroke) over
        ``negative_stiffness`` [-]; inf when that is zero.
    snap_in_stable : bool
        True when ``snap_in_margin`` > 1.
    """

    motion_stiffness: float            # N/m
    stroke: float                      # m (design stroke, one side)
    max_beam_stress: float             # Pa at the stroke
    safety_factor: float               # yield / stress at the stroke
    stroke_at_design_safety: float     # m, stroke allowed by the design safety factor
    natural_frequency: float           # Hz with the moving masses
    moving_mass: float                 # kg effective
    offaxis_x_stiffness: float         # N/m at the stroke (bearing, both DPFMs)
    offaxis_z_stiffness: float         # N/m at the stroke
    offaxis_x_stiffness_centre: float  # N/m at zero displacement
    offaxis_z_stiffness_centre: float  # N/m at zero displacement
    negative_stiffness: float          # N/m, actuator's destabilising off-axis stiffness
    snap_in_margin: float              # min off-axis stiffness over the stroke / negative stiffness
    snap_in_stable: bool

    def as_dict(self) -> dict:
        """The fields by their attribute names (SI units, see the class).

        Returns
        -------
        dict
            Field name to value.
        """
        return asdict(self)

    def as_unit_dict(self) -> dict:
        """The fields with their unit in each key (``motion_stiffness_n_per_m``, ``stroke_m``, ...).

        Returns
        -------
        dict
            Python floats (float64) in SI units, dimensionless ratios without a suffix
            (``safety_factor``, ``snap_in_margin``), and ``snap_in_stable`` (bool).
        """
        return {f"{k}_{UNITS[k]}" if UNITS[k] else k: (v if isinstance(v, bool) else float(v))
                for k, v in asdict(self).items()}


#: unit suffix of each :class:`DPBearing` field in :meth:`DPBearing.as_unit_dict` ("": dimensionless)
UNITS = {"motion_stiffness": "n_per_m", "stroke": "m", "max_beam_stress": "pa", "safety_factor": "",
         "stroke_at_design_safety": "m", "natural_frequency": "hz", "moving_mass": "kg",
         "offaxis_x_stiffness": "n_per_m", "offaxis_z_stiffness": "n_per_m",
         "offaxis_x_stiffness_centre": "n_per_m", "offaxis_z_stiffness_centre": "n_per_m",
         "negative_stiffness": "n_per_m", "snap_in_margin": "", "snap_in_stable": ""}


def offaxis_stiffness_curve(displacement, thickness, width, length, youngs_modulus=None, shear_modulus=None,
                            ps: "params.ParameterSet | None" = None):
    """(k_x, k_z) of the whole bearing [N/m] at stage displacement(s) [m].

    Beam thickness, width and length in metres; ``youngs_modulus`` and ``shear_modulus`` [Pa]
    default to those of the bearing set ``ps`` (default: the bundled ``bearing``, Al 6061-T6).

    Parameters
    ----------
    displacement : float or array_like
        Stage displacement(s) [m].
    thickness : float
        Beam thickness T [m].
    width : float
        Beam width W (out of plane) [m].
    length : float
        Beam length L [m].
    youngs_modulus : float, optional
        Young's modulus [Pa]; default from ``ps``.
    shear_modulus : float, optional
        Shear modulus [Pa]; default from ``ps``.
    ps : ParameterSet, optional
        Bearing parameter set (default: the bundled ``bearing``).

    Returns
    -------
    k_x : numpy.ndarray
        In-plane bearing-direction stiffness [N/m], shape of ``displacement``.
    k_z : numpy.ndarray
        Out-of-plane stiffness [N/m], same shape.
    """
    if youngs_modulus is None or shear_modulus is None:
        p = params.resolve(ps, "bearing")
        youngs_modulus = p.value("youngs_modulus") if youngs_modulus is None else youngs_modulus
        shear_modulus = p.value("shear_modulus") if shear_modulus is None else shear_modulus
    d = np.asarray(displacement, dtype=float)
    kx = 2.0 * dpfm_bearing_x_stiffness(youngs_modulus, width, thickness, length, d)
    kz_beam = beam_z_stiffness(youngs_modulus, shear_modulus, width, thickness, length, np.abs(d) / 2.0)
    # per PFM 2 beams in parallel, 2 PFMs in series per DPFM, 2 DPFMs in parallel
    kz = 2.0 * kz_beam
    return kx, kz


_FROM_BEARING = {"youngs_modulus": "youngs_modulus", "shear_modulus": "shear_modulus",
                 "yield_strength": "yield_strength", "design_safety": "safety_factor_design",
                 "secondary_mass": "secondary_stage_mass", "negative_stiffness": "mma_negative_stiffness"}
_FROM_MMA = {"stroke": "stroke", "stage_mass": "stage_mass", "moving_mass": "thesis_moving_mass"}


def dp_bearing(thickness: float, width: float, length: float, spacing: float, *,
               youngs_modulus: float | None = None, shear_modulus: float | None = None,
               yield_strength: float | None = None, stroke: float | None = None,
               design_safety: float | None = None, stage_mass: float | None = None,
               moving_mass: float | None = None, secondary_mass: float | None = None,
               negative_stiffness: float | None = None, ps: "params.ParameterSet | None" = None,
               mma_ps: "params.ParameterSet | None" = None) -> DPBearing:
    """Design figures of a symmetric DP flexure bearing (§2.3.3), all SI.

    Parameters
    ----------
    thickness, width, length, spacing : float
        Beam thickness T, out-of-plane width W, length L and the beam spacing B of each
        parallelogram [m]; B must exceed T (it sets the rotational stiffness, Eq. (4.3), not
        the figures returned here).
    youngs_modulus, shear_modulus, yield_strength : float, optional
        Material [Pa]; default: the bearing set ``ps``.
    design_safety : float, optional
        Safety factor against yield for the allowed stroke [-]; default: ``ps``.
    secondary_mass : float, optional
        Mass of each DPFM's secondary stage [kg]; default: ``ps``.
    negative_stiffness : float, optional
        The actuator's destabilising off-axis stiffness [N/m] (a positive number), e.g. 1.3e3
        from §2.3.3 or an MMA model's value; default: ``ps``.
    stroke, stage_mass, moving_mass : float, optional
        Design stroke (one side) [m], motion-stage mass [kg] and actuator moving mass [kg];
        default: the MMA set ``mma_ps`` (``stroke``, ``stage_mass``, ``thesis_moving_mass``).
    ps : ParameterSet, optional
        Bearing parameter set (default: the bundled thesis set ``bearing``).
    mma_ps : ParameterSet, optional
        MMA parameter set (default: the bundled thesis set ``mma``).

    Returns
    -------
    DPBearing
    """
    given = dict(youngs_modulus=youngs_modulus, shear_modulus=shear_modulus, yield_strength=yield_strength,
                 design_safety=design_safety, secondary_mass=secondary_mass,
                 negative_stiffness=negative_stiffness, stroke=stroke, stage_mass=stage_mass,
                 moving_mass=moving_mass)
    if any(given[k] is None for k in _FROM_BEARING):
        bp = params.resolve(ps, "bearing")
        given.update({k: bp.value(key) for k, key in _FROM_BEARING.items() if given[k] is None})
    if any(given[k] is None for k in _FROM_MMA):
        mp = params.resolve(mma_ps, "mma")
        given.update({k: mp.value(key) for k, key in _FROM_MMA.items() if given[k] is None})
    youngs_modulus, shear_modulus, yield_strength = (given["youngs_modulus"], given["shear_modulus"],
                                                     given["yield_strength"])
    design_safety, secondary_mass, negative_stiffness = (given["design_safety"], given["secondary_mass"],
                                                         given["negative_stiffness"])
    stroke, stage_mass, moving_mass = given["stroke"], given["stage_mass"], given["moving_mass"]
    T = _pos("thickness", thickness)
    W = _pos("width", width)
    L = _pos("length", length)
    B = _pos("spacing", spacing)
    E = _pos("youngs_modulus", youngs_modulus)
    G = _pos("shear_modulus", shear_modulus)
    sy = _pos("yield_strength", yield_strength)
    d = _pos("stroke", stroke)
    sf_d = _pos("design_safety", design_safety)
    ms = _pos("stage_mass", stage_mass)
    mm = _pos("moving_mass", moving_mass, allow_zero=True)
    msec = _pos("secondary_mass", secondary_mass, allow_zero=True)
    kneg = _pos("negative_stiffness", negative_stiffness, allow_zero=True)
    if B <= T:
        raise NanoposError(f"spacing ({B:g} m) must exceed the beam thickness ({T:g} m)")
    if T >= L / 10:
        raise NanoposError(f"thickness ({T:g} m) must be well below length/10 ({L / 10:g} m) for the beam model")
    if d / 2.0 > _pfm.BCM_MAX_DEFLECTION_RATIO * L:
        raise NanoposError(f"stroke {d:g} m deflects each beam by {d / 2:g} m, beyond the beam constraint "
                           f"model's 10 % of L ({0.1 * L:g} m)")
    k = float(dp_motion_stiffness(E, W, T, L))
    sigma = float(beam_bending_stress(E, T, L, d / 2.0))
    sf = sy / sigma
    fn = float(dp_natural_frequency(k, ms, mm, msec, n_secondary=2))
    kx, kz = offaxis_stiffness_curve(np.array([0.0, d]), T, W, L, E, G)
    kmin = float(min(kx.min(), kz.min()))
    margin = kmin / kneg if kneg > 0 else math.inf
    return DPBearing(k, d, sigma, float(sf), float(yield_limited_stroke(sy, E, T, L, sf_d)), fn,
                     ms + mm + 2 * msec / 4.0, float(kx[1]), float(kz[1]), float(kx[0]), float(kz[0]),
                     kneg, float(margin), bool(margin > 1.0))


def thesis_bearing(ps: "params.ParameterSet | None" = None, mma_ps: "params.ParameterSet | None" = None,
                   **overrides) -> DPBearing:
    """:func:`dp_bearing` of a bearing parameter set (§2.3.3); keyword overrides allowed.

    Parameters
    ----------
    ps : ParameterSet, optional
        Bearing set: beam geometry [m], material [Pa], design safety factor, secondary-stage
        mass [kg], actuator negative stiffness [N/m] (default: the bundled thesis ``bearing``).
    mma_ps : ParameterSet, optional
        MMA set: design stroke [m], stage mass [kg], actuator moving mass [kg] (default: the
        bundled thesis ``mma``).
    **overrides
        Any :func:`dp_bearing` keyword, SI.

    Returns
    -------
    DPBearing
    """
    p = params.resolve(ps, "bearing")
    kw = dict(thickness=p.value("beam_thickness"), width=p.value("beam_width"), length=p.value("beam_length"),
              spacing=p.value("beam_spacing"))
    kw.update(overrides)
    return dp_bearing(**kw, ps=p, mma_ps=mma_ps)
