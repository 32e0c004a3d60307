"""Geometry of the moving magnet actuator (MMA) of §2.3.1, validated at construction.

All lengths in metres.  The actuator is axisymmetric about the z axis: a cylindrical,
axially magnetised magnet (radius ``magnet_radius``, length ``magnet_length``) moves
inside a bore; around it sit a bobbin (``mechanical_gap`` + ``bobbin_wall``), two
oppositely wound coils of radial thickness ``coil_thickness`` and axial length
``coil_length`` separated axially by ``coil_separation``, and a tubular back iron of
thickness ``back_iron_thickness`` and length ``back_iron_length``.  The thesis' design has
no pole pieces (§2.3.1).
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import asdict, dataclass, replace

from nanopos import params
from nanopos.errors import NanoposError

_LENGTHS = ("magnet_radius", "magnet_length", "mechanical_gap", "bobbin_wall", "coil_thickness",
            "coil_length", "coil_separation", "back_iron_thickness", "back_iron_length")


@dataclass(frozen=True)
class MMAGeometry:
    """Dimensions [m] and materials of an MMA (defaults: the thesis design, params ``mma``).

    Lengths must be finite, at most 1 m, and positive (``mechanical_gap``, ``bobbin_wall``
    and ``back_iron_thickness`` may be zero); with a back iron the two coils and their
    separation must fit inside ``back_iron_length``.

    Attributes
    ----------
    magnet_radius : float
        Magnet radius r_m [m] (default 12.7e-3).
    magnet_length : float
        Magnet length l_m [m] (default 25.4e-3).
    mechanical_gap : float
        Radial clearance between magnet and bobbin [m] (default 0.5e-3).
    bobbin_wall : float
        Radial bobbin wall thickness [m] (default 1.0e-3).
    coil_thickness : float
        Radial coil thickness t_c [m] (default 15e-3).
    coil_length : float
        Axial length of each coil l_c [m] (default 26e-3).
    coil_separation : float
        Axial gap between the two coils l_g [m] (default 10e-3).
    back_iron_thickness : float
        Radial back-iron thickness [m] (default 7.6e-3; 0: no back iron).
    back_iron_length : float
        Axial back-iron length [m] (default 65e-3).
    remanence : float
        Magnet remanence B_r [T], in (0, 2] (default 1.45).
    iron_relative_permeability : float
        Relative permeability mu_r of the back iron [-], in [1, 1e6] (default 1000).
    magnet_density : float
        Magnet density [kg/m^3], in (0, 30000) (default 7500).
    """

    magnet_radius: float = 12.7e-3
    magnet_length: float = 25.4e-3
    mechanical_gap: float = 0.5e-3
    bobbin_wall: float = 1.0e-3
    coil_thickness: float = 15e-3
    coil_length: float = 26e-3
    coil_separation: float = 10e-3
    back_iron_thickness: float = 7.6e-3
    back_iron_length: float = 65e-3
    remanence: float = 1.45               # T
    iron_relative_permeability: float = 1000.0
    magnet_density: float = 7500.0        # kg/m^3

    def __post_init__(self) -> None:
        for name in _LENGTHS:
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v)):
                raise NanoposError(f"MMA {name} must be a finite length in metres, got {v!r}")
            if v < 0 or (v == 0 and name not in ("mechanical_gap", "bobbin_wall", "back_iron_thickness")):
                raise NanoposError(f"MMA {name} must be positive (metres), got {v:g} m")
            if v > 1.0:
                raise NanoposError(f"MMA {name} = {v:g} m is larger than 1 m; lengths are in metres")
        if not (0 < self.remanence <= 2.0):
            raise NanoposError(f"remanence must be in (0, 2] T, got {self.remanence:g} T")
        if not (1.0 <= self.iron_relative_permeability <= 1e6):
            raise NanoposError(
                f"iron relative permeability must be in [1, 1e6], got {self.iron_relative_permeability:g}")
        if not (0 < self.magnet_density < 30000):
            raise NanoposError(f"magnet density must be in (0, 30000) kg/m^3, got {self.magnet_density:g}")
        span = self.coil_separation + 2 * self.coil_length
        if self.back_iron_thickness > 0 and span > self.back_iron_length * (1 + 1e-12):
            raise NanoposError(
                f"coils do not fit inside the back iron: 2*coil_length + coil_separation = {span*1e3:.3g} mm "
                f"exceeds back_iron_length = {self.back_iron_length*1e3:.3g} mm by "
                f"{(span - self.back_iron_length)*1e3:.3g} mm")

    # --- derived radii -------------------------------------------------------------
    @property
    def coil_inner_radius(self) -> float:
        """Inner radius of the coils [m] (magnet radius + gap + bobbin wall)."""
        return self.magnet_radius + self.mechanical_gap + self.bobbin_wall

    @property
    def coil_outer_radius(self) -> float:
        """Outer radius of the coils = inner radius of the back iron [m]."""
        return self.coil_inner_radius + self.coil_thickness

    @property
    def outer_radius(self) -> float:
        """Outer radius of the back iron [m] (Table 2.1 'radial size')."""
        return self.coil_outer_radius + self.back_iron_thickness

    @property
    def coil_z_ranges(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """Axial extents [m] of the lower (z<0) and upper (z>0) coil."""
        a = self.coil_separation / 2
        b = a + self.coil_length
        return (-b, -a), (a, b)

    @property
    def magnet_volume(self) -> float:
        """Magnet volume [m^3]."""
        return math.pi * self.magnet_radius ** 2 * self.magnet_length

    @property
    def magnet_mass(self) -> float:
        """Magnet (moving) mass [kg], Eq. (2.5) with alpha = 1."""
        return self.magnet_density * self.magnet_volume

    def scaled(self, alpha: float) -> "MMAGeometry":
        """The same proportions scaled by ``alpha`` (all lengths times alpha), §2.2.1.

        Parameters
        ----------
        alpha : float
            Scale factor [-], > 0; materials are unchanged.

        Returns
        -------
        MMAGeometry
        """
        if not (math.isfinite(alpha) and alpha > 0):
            raise NanoposError(f"scale factor alpha must be a positive number, got {alpha!r}")
        return replace(self, **{k: getattr(self, k) * alpha for k in _LENGTHS})

    def max_stroke(self) -> float:
        """Largest stroke Delta_0 [m] this magnet allows, Eq. (2.10): (l_m - l_g)/2."""
        return (self.magnet_length - self.coil_separation) / 2

    def check_stroke(self, stroke: float) -> None:
        """Refuse a stroke longer than the magnet allows (Eq. 2.10: l_m >= 2 Delta_0 + l_g).

        Parameters
        ----------
        stroke : float
            Stroke Delta_0 (one side) [m], >= 0.

        Raises
        ------
        NanoposError
            If ``stroke`` is negative or not finite, or longer than :meth:`max_stroke`.
        """
        if not (math.isfinite(stroke) and stroke >= 0):
            raise NanoposError(f"stroke must be a non-negative length in metres, got {stroke!r}")
        smax = self.max_stroke()
        if stroke > smax * (1 + 1e-9):
            raise NanoposError(
                f"stroke +/-{stroke*1e3:.4g} mm is longer than the magnet allows: Eq. (2.10) l_m >= 2*Delta_0 + l_g "
                f"gives at most +/-{smax*1e3:.4g} mm (exceeded by {(stroke-smax)*1e3:.4g} mm)")

    def key(self) -> str:
        """A stable hash of the geometry (cache key)."""
        blob = json.dumps({k: round(v, 12) for k, v in asdict(self).items()}, sort_keys=True)
        return hashlib.sha256(blob.encode()).hexdigest()[:16]

    @classmethod
    def from_params(cls, ps: "params.ParameterSet | None" = None, **overrides: float) -> "MMAGeometry":
        """The geometry of an MMA parameter set, with keyword overrides [SI].

        Parameters
        ----------
        ps : ParameterSet, optional
            A parameter set with the ``mma`` keys (lengths [m], ``remanence`` [T],
            ``iron_relative_permeability`` [-], ``magnet_density`` [kg/m^3]); default: the
            bundled thesis set ``mma``.
        **overrides : float
            Geometry fields to replace [SI].

        Returns
        -------
        MMAGeometry
        """
        ps = params.resolve(ps, "mma")
        fields = {k: ps.value(k) for k in _LENGTHS}
        for k in ("remanence", "iron_relative_permeability", "magnet_density"):
            fields[k] = ps.value(k)
        unknown = set(overrides) - set(fields)
        if unknown:
            raise NanoposError(f"unknown MMA geometry field(s) {', '.join(sorted(unknown))}; "
                               f"allowed: {', '.join(sorted(fields))}")
        fields.update({k: float(v) for k, v in overrides.items()})
        return cls(**fields)
