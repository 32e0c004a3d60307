"""A general lumped-parameter builder for planar mechanisms of rigid stages and PFMs (§4.4).

A mechanism is described as data (a dict, or a TOML file with the same keys, see
``docs/flexure.md``): rigid **stages** (2 planar DoF: X, Y), **PFMs** joining two stages (or a
stage and ``ground``) in a given orientation, **DPFMs** (two PFMs in series through a
secondary stage, folded so that their kinematic errors cancel), linear **springs**,
**rollers** (a stage that may move only along one axis), force **inputs** and displacement
**outputs**.

Physics of one PFM (beam constraint model, Eqs. (4.1)-(4.4)).  With ``u`` the unit vector
along the beams (from the base stage towards the end stage), ``v`` the transverse (DoF)
direction and ``d = r_end - r_base`` the relative displacement:

* transverse spring of stiffness ``k = 2 a EI/L^3`` acting on ``Y = v.d``;
* axial relation ``g = u.d - i Y^2/L - c P = 0``, Eq. (4.2), with ``c = c_x L^3/(EI)`` the
  axial compliance (``model="full"``) or ``c = 0``, the simplified kinematic constraint of
  Eq. (4.4) (``model="simplified"``, the thesis' choice).  The axial force ``P`` is the
  relation's Lagrange multiplier.

Stationarity of this energy gives Eq. (4.1) exactly: ``F = (2 a EI/L^3 - 2 i P/L) Y``;
the load-stiffening is the curvature of the axial relation (geometric stiffness), which the
linearisation keeps unless ``geometric=False``.  By default every stage has the two
translational DoF (Eq. (4.5), Theta ~ 0, as in the thesis).  With ``rotation = true`` stages
get a third DoF (small rotations, inertia given per stage, PFMs attached at offsets): with
``model="simplified"`` the PFM rotation is the rigid relation Theta = 0 (Eq. 4.5), with
``model="full"`` each PFM adds its symmetric (Y, Theta) compliance from Eqs. (4.1) and (4.3).

Everything below is batched: a compiled mechanism is evaluated for ``B`` parameter sets at
once (stage mass factors, PFM stiffness factors, loads) with numpy's stacked linear algebra.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np

from nanopos import validate as _V
from nanopos.errors import NanoposError
from nanopos.flexure import pfm as _pfm

GROUND = "ground"

_BEAM_KEYS = {"length", "thickness", "height", "youngs_modulus"}
_ALLOWED = {
    "stage": {"name", "mass", "position", "inertia"},
    "pfm": {"name", "base", "end", "beam_axis_deg", "stiffness_factor", "attach_base", "attach_end",
            "half_spacing"} | _BEAM_KEYS,
    "dpfm": {"name", "ends", "secondary", "beam_axis_deg", "stiffness_factor", "attach_ends",
             "attach_secondary", "half_spacing"} | _BEAM_KEYS,
    "spring": {"name", "stages", "axis_deg", "stiffness"},
    "roller": {"name", "stage", "free_axis_deg", "free_rotation"},
    "input": {"name", "stage", "axis_deg", "dof"},
    "output": {"name", "stage", "axis_deg", "dof"},
}
_TOP = {"name", "description", "model", "rotation", "beam", "stage", "pfm", "dpfm", "spring", "roller", "input",
        "output", "operating_point", "bcm"}
# physical range of each number (|value| for signed ones; 0 allowed where the key allows it), SI units.
# Checked at build, before any matrix exists: 1e300 kg or a 1 km beam are typing errors, not designs.
_RANGES = {
    "mass": (1e-9, 1e4, "kg"), "inertia": (1e-18, 1e3, "kg m^2"),
    "length": (1e-6, 10.0, "m"), "thickness": (1e-8, 1.0, "m"), "height": (1e-7, 1.0, "m"),
    "youngs_modulus": (1e3, 1e13, "Pa"), "stiffness_factor": (1e-6, 1e6, ""), "half_spacing": (1e-8, 10.0, "m"),
    "stiffness": (1e-6, 1e12, "N/m"), "position": (0.0, 100.0, "m"), "attach_base": (0.0, 100.0, "m"),
    "attach_end": (0.0, 100.0, "m"), "attach_ends": (0.0, 100.0, "m"), "attach_secondary": (0.0, 100.0, "m"),
    "beam_axis_deg": (0.0, 3600.0, "deg"), "axis_deg": (0.0, 3600.0, "deg"), "free_axis_deg": (0.0, 3600.0, "deg"),
    "value": (0.0, 1.0, "m"), "a": (0.0, 1e3, ""), "r": (0.0, 1e3, ""), "i": (0.0, 1e3, ""),
}
#: Most entries per section ([[stage]], [[pfm]], ...): the batched eigen-problems grow as DoF^3.
MAX_ENTRIES = 500
#: Largest ratio of stage masses (beyond it the mass matrix is numerically singular).
MAX_MASS_RATIO = 1e9


def _unit(angle_deg: float) -> np.ndarray:
    a = math.radians(angle_deg)
    v = np.array([math.cos(a), math.sin(a)])
    v[np.abs(v) < 1e-15] = 0.0
    return v


@dataclass(frozen=True)
class PFMElement:
    """One parallelogram flexure module between ``base`` and ``end`` (SI units).

    Attributes
    ----------
    name : str
        Element name (a DPFM ``D`` gives ``D.1`` and ``D.2``).
    base : str
        Base stage name (or ``"ground"``).
    end : str
        End stage name (or ``"ground"``).
    beam_axis_deg : float
        Direction of the beams from base to end [deg].
    length : float
        Beam length L [m].
    thickness : float
        Beam thickness T [m].
    height : float
        Beam height H [m].
    youngs_modulus : float
        Young's modulus E [Pa].
    stiffness_factor : float
        Factor on the transverse stiffness [-] (default 1).
    attach_base : tuple of float
        Attachment offset on the base stage [m] (rotation only; default (0, 0)).
    attach_end : tuple of float
        Attachment offset on the end stage [m] (rotation only; default (0, 0)).
    half_spacing : float
        W, half the beam spacing [m] (Eq. 4.3, rotation only; default 0).
    """

    name: str
    base: str
    end: str
    beam_axis_deg: float
    length: float
    thickness: float
    height: float
    youngs_modulus: float
    stiffness_factor: float = 1.0
    attach_base: tuple[float, float] = (0.0, 0.0)   # attachment offset on the base stage [m] (rotation only)
    attach_end: tuple[float, float] = (0.0, 0.0)    # attachment offset on the end stage [m] (rotation only)
    half_spacing: float = 0.0                       # W, half the beam spacing [m] (Eq. 4.3, rotation only)

    @property
    def stiffness_scale(self) -> float:
        """EI/L^3 of one beam [N/m]."""
        return float(_pfm.bending_stiffness_scale(self.youngs_modulus, self.height, self.thickness, self.length))


@dataclass(frozen=True)
class Mechanism:
    """A validated mechanism description (see module docstring).

    Attributes
    ----------
    name : str
        Mechanism name.
    stages : tuple of (str, float)
        (name, mass [kg]) of the movable stages.
    pfms : tuple of PFMElement
        All PFMs (a DPFM contributes two).
    springs : tuple of (str, str, str, float, float)
        (name, stage a, stage b, axis [deg], stiffness k [N/m]) of the linear springs.
    rollers : tuple of (str, str, float)
        (name, stage, free axis [deg]) of the rollers.
    inputs : tuple of (str, str, float)
        (name, stage, axis [deg]) of the force inputs (axis nan for a rotation input).
    outputs : tuple of (str, str, float)
        (name, stage, axis [deg]) of the displacement outputs (axis nan for a rotation output).
    model : str
        ``"simplified"`` (kinematic axial constraint, Eq. 4.4; default) or ``"full"``.
    operating_point : Mapping
        ``input``, ``output`` and ``value`` [m] of the operating point (may be empty).
    bcm : Mapping of str to float
        Overrides of the beam constraint model coefficients ``a``, ``r``, ``i`` [-].
    description : str
        Free-text description.
    positions : Mapping of str to (float, float)
        Stage positions for drawing only.
    rotation : bool
        3 DoF per stage (x, y, theta) instead of 2 (default False).
    inertias : tuple of float
        Rotational inertia per stage [kg m^2] (rotation only).
    roller_rotation : tuple of str
        Stages whose roller also blocks rotation.
    """

    name: str
    stages: tuple[tuple[str, float], ...]           # (name, mass [kg]) of movable stages
    pfms: tuple[PFMElement, ...]
    springs: tuple[tuple[str, str, str, float, float], ...]  # name, a, b, axis_deg, k [N/m]
    rollers: tuple[tuple[str, str, float], ...]     # name, stage, free axis [deg]
    inputs: tuple[tuple[str, str, float], ...]      # name, stage, axis [deg]
    outputs: tuple[tuple[str, str, float], ...]
    model: str = "simplified"
    operating_point: Mapping[str, Any] = field(default_factory=dict)
    bcm: Mapping[str, float] = field(default_factory=dict)
    description: str = ""
    positions: Mapping[str, tuple[float, float]] = field(default_factory=dict)  # drawing only
    rotation: bool = False                          # 3 DoF per stage (x, y, theta)
    inertias: tuple[float, ...] = ()                # kg m^2 per stage (rotation only)
    roller_rotation: tuple[str, ...] = ()           # stages whose roller also blocks rotation

    @property
    def dof_per_stage(self) -> int:
        """Coordinates per stage: 3 (x, y, theta) with ``rotation``, else 2 (x, y)."""
        return 3 if self.rotation else 2

    @property
    def stage_names(self) -> list[str]:
        """Names of the movable stages, in order."""
        return [s for s, _ in self.stages]

    def stage_index(self, name: str) -> int:
        """Index of the stage ``name``.

        Parameters
        ----------
        name : str
            Stage name.

        Returns
        -------
        int
            Index into :attr:`stage_names`.

        Raises
        ------
        NanoposError
            If there is no such stage.
        """
        try:
            return self.stage_names.index(name)
        except ValueError:
            raise NanoposError(f"mechanism '{self.name}' has no stage '{name}'; stages: "
                               f"{', '.join(self.stage_names)}") from None

    @property
    def n_coords(self) -> int:
        """Number N of stage coordinates (``dof_per_stage`` x number of stages)."""
        return self.dof_per_stage * len(self.stages)

    def coord_names(self) -> list[str]:
        """Names of the stage coordinates, ``"<stage>.x"``, ``"<stage>.y"`` (and ``"<stage>.theta"``).

        Returns
        -------
        list of str
            One name per coordinate (N).
        """
        axes = ("x", "y", "theta") if self.rotation else ("x", "y")
        return [f"{s}.{ax}" for s in self.stage_names for ax in axes]

    def input_index(self, name: str | None) -> int:
        """Index of the input (load) ``name``; None: the first input.

        Parameters
        ----------
        name : str or None
            Input name.

        Returns
        -------
        int
            Index into :attr:`inputs`.

        Raises
        ------
        NanoposError
            If the mechanism has no inputs or none named ``name``.
        """
        return _pick(self.inputs, name, "input", self.name)

    def output_index(self, name: str | None) -> int:
        """Index of the output ``name``; None: the first output.

        Parameters
        ----------
        name : str or None
            Output name.

        Returns
        -------
        int
            Index into :attr:`outputs`.

        Raises
        ------
        NanoposError
            If the mechanism has no outputs or none named ``name``.
        """
        return _pick(self.outputs, name, "output", self.name)


def _pick(items, name, what, mech) -> int:
    if not items:
        raise NanoposError(f"mechanism '{mech}' defines no {what}")
    if name is None:
        return 0
    names = [it[0] for it in items]
    if name not in names:
        raise NanoposError(f"mechanism '{mech}' has no {what} '{name}'; {what}s: {', '.join(names)}")
    return names.index(name)


# ---------------------------------------------------------------------------------------------
# description -> Mechanism (validation with messages naming the element)


def _num(where: str, key: str, value, positive: bool = False, allow_zero: bool = False) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise NanoposError(f"{where}: '{key}' must be a number, got {value!r}") from None
    if not math.isfinite(x):
        raise NanoposError(f"{where}: '{key}' must be finite, got {value!r}")
    if positive and (x < 0 or (x == 0 and not allow_zero)):
        raise NanoposError(f"{where}: '{key}' must be {'>= 0' if allow_zero else '> 0'} (SI units), got {x:g}")
    if key in _RANGES and x != 0:
        lo, hi, unit = _RANGES[key]
        if not lo <= abs(x) <= hi:
            span = f"{lo:g}..{hi:g}" if positive else f"|{key}| <= {hi:g}"
            raise NanoposError(f"{where}: '{key}' = {x:g} {unit} is outside the physical range {span} {unit} "
                               "(SI units)".replace("  ", " "))
    return x


def _check_shape(name: str, description: Mapping[str, Any]) -> None:
    """Bounded nesting and section sizes, checked before anything else is read."""
    _V.nesting(description, f"mechanism '{name}'")
    for section in ("stage", "pfm", "dpfm", "spring", "roller", "input", "output"):
        entries = description.get(section, [])
        if not isinstance(entries, (list, tuple)):
            raise NanoposError(f"mechanism '{name}': [[{section}]] must be an array of tables, got "
                               f"{type(entries).__name__}")
        if len(entries) > MAX_ENTRIES:
            raise NanoposError(f"mechanism '{name}': {len(entries)} [[{section}]] entries; at most {MAX_ENTRIES}")


def _check_mass_ratio(name: str, stages: list[tuple[str, float]]) -> None:
    masses = [m for _, m in stages]
    if max(masses) > MAX_MASS_RATIO * min(masses):
        raise NanoposError(f"mechanism '{name}': stage masses span {min(masses):g}..{max(masses):g} kg, a ratio above "
                           f"{MAX_MASS_RATIO:g}; the mass matrix would be numerically singular")


def _check_keys(kind: str, where: str, entry: Mapping[str, Any]) -> None:
    if not isinstance(entry, Mapping):
        raise NanoposError(f"{where}: expected a table of keys, got {entry!r}")
    if "name" in entry:
        where = f"{kind} '{entry['name']}'"
    extra = set(entry) - _ALLOWED[kind]
    if extra:
        raise NanoposError(f"{where}: unknown key(s) {', '.join(sorted(extra))}; allowed: "
                           f"{', '.join(sorted(_ALLOWED[kind]))}")
    if "name" not in entry:
        raise NanoposError(f"{where}: missing 'name'")


def build(description: Mapping[str, Any]) -> Mechanism:
    """Validate a mechanism description (dict or parsed TOML) and return a :class:`Mechanism`.

    Every error names the offending element, e.g. ``pfm 'A1.2': 'length' must be > 0``.

    Parameters
    ----------
    description : Mapping
        Mechanism description (SI units: lengths [m], masses [kg], moduli [Pa]).

    Returns
    -------
    Mechanism
        The validated mechanism.

    Raises
    ------
    NanoposError
        If the description is not a table or an element is invalid.
    """
    if not isinstance(description, Mapping):
        raise NanoposError("a mechanism description must be a table (dict)")
    name = str(description.get("name", "user"))[:80]
    _check_shape(name, description)
    extra = set(description) - _TOP
    if extra:
        raise NanoposError(f"mechanism '{name}': unknown section(s) {', '.join(sorted(extra))}; "
                           f"allowed: {', '.join(sorted(_TOP))}")
    model = description.get("model", "simplified")
    if model not in ("simplified", "full"):
        raise NanoposError(f"mechanism '{name}': model must be 'simplified' (Eq. 4.4) or 'full' (Eq. 4.2), got {model!r}")
    for section in ("beam", "bcm", "operating_point"):
        if not isinstance(description.get(section, {}), Mapping):
            raise NanoposError(f"mechanism '{name}': [{section}] must be a table of keys, "
                               f"got {description[section]!r}")
    beam = dict(description.get("beam", {}))
    bad = set(beam) - _BEAM_KEYS
    if bad:
        raise NanoposError(f"mechanism '{name}': unknown beam key(s) {', '.join(sorted(bad))}; allowed: "
                           f"{', '.join(sorted(_BEAM_KEYS))}")

    stages: list[tuple[str, float]] = []
    positions: dict[str, tuple[float, float]] = {}
    rotation = description.get("rotation", False)
    if not isinstance(rotation, bool):
        raise NanoposError(f"mechanism '{name}': rotation must be true or false, got {rotation!r}")
    inertias: list[float] = []
    for k, st in enumerate(description.get("stage", [])):
        where = f"stage #{k + 1}"
        _check_keys("stage", where, st)
        sname = str(st["name"])
        where = f"stage '{sname}'"
        if sname == GROUND:
            raise NanoposError(f"{where}: 'ground' is reserved for the fixed frame")
        if sname in (s for s, _ in stages):
            raise NanoposError(f"{where}: duplicate stage name")
        if "mass" not in st:
            raise NanoposError(f"{where}: missing 'mass' [kg]")
        stages.append((sname, _num(where, "mass", st["mass"], positive=True)))
        if rotation:
            if "inertia" not in st:
                raise NanoposError(f"{where}: 'inertia' [kg m^2] is needed when rotation = true")
            inertias.append(_num(where, "inertia", st["inertia"], positive=True))
        if "position" in st:
            pp = st["position"]
            if not isinstance(pp, (list, tuple)) or len(pp) != 2:
                raise NanoposError(f"{where}: 'position' must be [x, y] (drawing only)")
            positions[sname] = (_num(where, "position", pp[0]), _num(where, "position", pp[1]))
    if not stages:
        raise NanoposError(f"mechanism '{name}': no stages defined")
    _check_mass_ratio(name, stages)
    known = {s for s, _ in stages} | {GROUND}

    def ref(where: str, key: str, s) -> str:
        s = str(s)
        if s not in known:
            raise NanoposError(f"{where}: '{key}' refers to unknown stage '{s}'; stages: "
                               f"{', '.join(sorted(known))}")
        return s

    def beam_of(where: str, entry: Mapping[str, Any]) -> dict[str, float]:
        vals = {}
        for key in sorted(_BEAM_KEYS):
            if key in entry:
                vals[key] = _num(where, key, entry[key], positive=True)
            elif key in beam:
                vals[key] = _num(f"mechanism '{name}' beam", key, beam[key], positive=True)
            else:
                raise NanoposError(f"{where}: beam '{key}' not given (set it on the element or in [beam])")
        if vals["thickness"] >= vals["length"] / 10:
            # same slender-beam condition as the DP bearing model (nanopos.flexure.bearing)
            raise NanoposError(f"{where}: beam thickness ({vals['thickness']:g} m) must be well below "
                               f"length/10 ({vals['length'] / 10:g} m) for the beam constraint model")
        return vals

    pfms: list[PFMElement] = []
    names_seen: set[str] = set()

    def point(where, key, value):
        if not isinstance(value, (list, tuple)) or len(value) != 2:
            raise NanoposError(f"{where}: '{key}' must be an offset [x, y] in metres")
        return (_num(where, key, value[0]), _num(where, key, value[1]))

    def add_pfm(where, nm, base, end, axis, entry, rho_base=(0.0, 0.0), rho_end=(0.0, 0.0), w=None):
        if nm in names_seen:
            raise NanoposError(f"{where}: duplicate element name '{nm}'")
        names_seen.add(nm)
        if base == end:
            raise NanoposError(f"{where}: base and end are the same stage '{base}'")
        sf = _num(where, "stiffness_factor", entry.get("stiffness_factor", 1.0), positive=True)
        if w is None:
            w = _num(where, "half_spacing", entry["half_spacing"], positive=True) if "half_spacing" in entry else 0.0
        if rotation and model == "full" and w <= 0:
            raise NanoposError(f"{where}: 'half_spacing' W [m] is needed for the rotational compliance "
                               "(Eq. 4.3) when rotation = true and model = 'full'")
        pfms.append(PFMElement(nm, base, end, axis, stiffness_factor=sf, attach_base=rho_base, attach_end=rho_end,
                               half_spacing=w, **beam_of(where, entry)))

    for k, e in enumerate(description.get("pfm", [])):
        where = f"pfm #{k + 1}"
        _check_keys("pfm", where, e)
        where = f"pfm '{e['name']}'"
        for key in ("base", "end", "beam_axis_deg"):
            if key not in e:
                raise NanoposError(f"{where}: missing '{key}'")
        add_pfm(where, str(e["name"]), ref(where, "base", e["base"]), ref(where, "end", e["end"]),
                _num(where, "beam_axis_deg", e["beam_axis_deg"]), e,
                point(where, "attach_base", e.get("attach_base", (0.0, 0.0))),
                point(where, "attach_end", e.get("attach_end", (0.0, 0.0))))

    for k, e in enumerate(description.get("dpfm", [])):
        where = f"dpfm #{k + 1}"
        _check_keys("dpfm", where, e)
        where = f"dpfm '{e['name']}'"
        for key in ("ends", "secondary", "beam_axis_deg"):
            if key not in e:
                raise NanoposError(f"{where}: missing '{key}'")
        ends = e["ends"]
        if not isinstance(ends, (list, tuple)) or len(ends) != 2:
            raise NanoposError(f"{where}: 'ends' must list two stages, e.g. ends = [\"1\", \"ground\"]")
        sec = ref(where, "secondary", e["secondary"])
        if sec == GROUND:
            raise NanoposError(f"{where}: the secondary stage cannot be ground")
        a, b = ref(where, "ends[0]", ends[0]), ref(where, "ends[1]", ends[1])
        if sec in (a, b) or a == b:
            raise NanoposError(f"{where}: ends and secondary must be three different stages")
        axis = _num(where, "beam_axis_deg", e["beam_axis_deg"])
        # folded DPFM: both PFMs have their base on the secondary stage, beams pointing the
        # same way, so the two kinematic errors cancel for equal deflections (Eq. 4.9)
        ae = e.get("attach_ends", [(0.0, 0.0), (0.0, 0.0)])
        asec = e.get("attach_secondary", [(0.0, 0.0), (0.0, 0.0)])
        if not (isinstance(ae, (list, tuple)) and len(ae) == 2 and isinstance(asec, (list, tuple)) and len(asec) == 2):
            raise NanoposError(f"{where}: 'attach_ends' and 'attach_secondary' must each list two [x, y] offsets")
        hs = e.get("half_spacing", [0.0, 0.0])
        hs = list(hs) if isinstance(hs, (list, tuple)) else [hs, hs]
        if len(hs) != 2:
            raise NanoposError(f"{where}: 'half_spacing' must be one number or two (one per PFM)")
        hs = [_num(where, "half_spacing", h, positive=True, allow_zero=True) for h in hs]
        add_pfm(where, f"{e['name']}.1", sec, a, axis, e, point(where, "attach_secondary", asec[0]),
                point(where, "attach_ends", ae[0]), hs[0])
        add_pfm(where, f"{e['name']}.2", sec, b, axis, e, point(where, "attach_secondary", asec[1]),
                point(where, "attach_ends", ae[1]), hs[1])

    springs = []
    for k, e in enumerate(description.get("spring", [])):
        where = f"spring #{k + 1}"
        _check_keys("spring", where, e)
        where = f"spring '{e['name']}'"
        sts = e.get("stages")
        if not isinstance(sts, (list, tuple)) or len(sts) != 2:
            raise NanoposError(f"{where}: 'stages' must list two stages (one may be \"ground\")")
        a, b = ref(where, "stages[0]", sts[0]), ref(where, "stages[1]", sts[1])
        if a == b:
            raise NanoposError(f"{where}: a spring needs two different stages")
        if "stiffness" not in e or "axis_deg" not in e:
            raise NanoposError(f"{where}: needs 'stiffness' [N/m] and 'axis_deg'")
        springs.append((str(e["name"]), a, b, _num(where, "axis_deg", e["axis_deg"]),
                        _num(where, "stiffness", e["stiffness"], positive=True)))

    rollers = []
    roller_rot: list[str] = []      # stages whose roller guide also blocks rotation
    for k, e in enumerate(description.get("roller", [])):
        where = f"roller #{k + 1}"
        _check_keys("roller", where, e)
        where = f"roller '{e['name']}'"
        if "stage" not in e or "free_axis_deg" not in e:
            raise NanoposError(f"{where}: needs 'stage' and 'free_axis_deg'")
        st = ref(where, "stage", e["stage"])
        if st == GROUND:
            raise NanoposError(f"{where}: ground cannot ride on a roller")
        fr = e.get("free_rotation", False)
        if not isinstance(fr, bool):
            raise NanoposError(f"{where}: 'free_rotation' must be true or false")
        rollers.append((str(e["name"]), st, _num(where, "free_axis_deg", e["free_axis_deg"])))
        if rotation and not fr:
            roller_rot.append(st)

    def ports(kind):
        out = []
        for k, e in enumerate(description.get(kind, [])):
            where = f"{kind} #{k + 1}"
            _check_keys(kind, where, e)
            where = f"{kind} '{e['name']}'"
            dof = e.get("dof", "translation")
            if dof not in ("translation", "rotation"):
                raise NanoposError(f"{where}: 'dof' must be 'translation' or 'rotation', got {dof!r}")
            if dof == "rotation" and not rotation:
                raise NanoposError(f"{where}: a rotation {kind} needs rotation = true")
            if "stage" not in e or (dof == "translation" and "axis_deg" not in e):
                raise NanoposError(f"{where}: needs 'stage' and 'axis_deg'")
            st = ref(where, "stage", e["stage"])
            if st == GROUND:
                raise NanoposError(f"{where}: cannot act on ground")
            ax = math.nan if dof == "rotation" else _num(where, "axis_deg", e["axis_deg"])
            out.append((str(e["name"]), st, ax))
        return tuple(out)

    bcm = dict(description.get("bcm", {}))
    bad = set(bcm) - {"a", "r", "i"}
    if bad:
        raise NanoposError(f"mechanism '{name}': unknown bcm coefficient(s) {', '.join(sorted(bad))}; allowed: a, r, i")

    op = dict(description.get("operating_point", {}))
    bad = set(op) - {"input", "output", "value"}
    if bad:
        raise NanoposError(f"mechanism '{name}': unknown operating_point key(s) {', '.join(sorted(bad))}; "
                           "allowed: input, output, value")
    if ("input" in op) != ("output" in op):
        raise NanoposError(f"mechanism '{name}': operating_point needs both 'input' (the load) and 'output' "
                           "(the coordinate it sets)")
    if "value" in op:
        op["value"] = _num(f"mechanism '{name}' operating_point", "value", op["value"])
    ins, outs = ports("input"), ports("output")
    for key, have in (("input", ins), ("output", outs)):
        if key in op and str(op[key]) not in [n for n, _, _ in have]:
            raise NanoposError(f"mechanism '{name}': operating_point {key} '{op[key]}' is not one of the "
                               f"{key}s: {', '.join(n for n, _, _ in have) or 'none'}")
    mech = Mechanism(name, tuple(stages), tuple(pfms), tuple(springs), tuple(rollers), ins,
                     outs, model, op,
                     {k: _num(f"mechanism '{name}' bcm", k, v) for k, v in bcm.items()}, str(description.get("description", "")), positions,
                     rotation, tuple(inertias), tuple(roller_rot))
    _check_connectivity(mech)
    return mech


def _check_connectivity(mech: Mechanism) -> None:
    used: dict[str, int] = {s: 0 for s in mech.stage_names}
    for e in mech.pfms:
        for s in (e.base, e.end):
            if s != GROUND:
                used[s] += 1
    for _, a, b, _, _ in mech.springs:
        for s in (a, b):
            if s != GROUND:
                used[s] += 1
    for _, s, _ in mech.rollers:
        used[s] += 1
    lonely = [s for s, n in used.items() if n == 0]
    if lonely:
        raise NanoposError(f"mechanism '{mech.name}': stage '{lonely[0]}' has no connection "
                           "(no PFM, DPFM, spring or roller attaches it)")


# ---------------------------------------------------------------------------------------------
# compiled, batched numerics


@dataclass
class Compiled:
    """Arrays of a mechanism, ready for batched evaluation (N = 2 x number of stages).

    With ``rotation`` N is 3 x the number of stages (x, y, theta per stage).

    Attributes
    ----------
    mech : Mechanism
        The source mechanism.
    mass : numpy.ndarray, shape (n_stage,)
        Stage masses [kg].
    W : numpy.ndarray, shape (n_pfm, N)
        Transverse selectors v.d of the PFMs.
    A : numpy.ndarray, shape (n_pfm, N)
        Axial selectors u.d of the PFMs.
    gamma : numpy.ndarray, shape (n_pfm,)
        i/L of each PFM [1/m].
    k_pfm : numpy.ndarray, shape (n_pfm,)
        Transverse stiffness 2 a EI/L^3 (times the element's stiffness factor) [N/m].
    scale : numpy.ndarray, shape (n_pfm,)
        EI/L^3 of one beam [N/m].
    length : numpy.ndarray, shape (n_pfm,)
        Beam lengths L [m].
    t_over_l : numpy.ndarray, shape (n_pfm,)
        Thickness over length T/L [-].
    R : numpy.ndarray, shape (n_roll, N)
        Roller (and, with rotation, rigid-rotation) constraint rows.
    K_spring : numpy.ndarray, shape (N, N)
        Stiffness matrix of the linear springs [N/m].
    B : numpy.ndarray, shape (N, n_in)
        Input (load) directions.
    C : numpy.ndarray, shape (n_out, N)
        Output rows.
    r_coef : float
        BCM axial coefficient r [-].
    full : bool
        True for ``model="full"`` (axial compliance), False for the simplified model.
    Rt : numpy.ndarray or None
        Relative rotation rows, shape (n_pfm, N) (rotation with model ``"full"``; else None).
    lw : numpy.ndarray or None
        L/W of each PFM [-], shape (n_pfm,) (0 where no half spacing is given).
    c_over_a : float
        Ratio of the BCM coefficients c/a [-].
    inertia : numpy.ndarray or None
        Stage inertias [kg m^2], shape (n_stage,) (rotation only; else None).
    dep : numpy.ndarray or None
        Coordinates eliminated by the rigid relations (pivots at q = 0).
    ind : numpy.ndarray or None
        Independent coordinates.
    """

    mech: Mechanism
    mass: np.ndarray          # (n_stage,) kg
    W: np.ndarray             # (n_pfm, N) transverse selectors v.d
    A: np.ndarray             # (n_pfm, N) axial selectors u.d
    gamma: np.ndarray         # (n_pfm,) i/L [1/m]
    k_pfm: np.ndarray         # (n_pfm,) transverse stiffness 2 a EI/L^3 [N/m]
    scale: np.ndarray         # (n_pfm,) EI/L^3 [N/m]
    length: np.ndarray        # (n_pfm,) m
    t_over_l: np.ndarray      # (n_pfm,)
    R: np.ndarray             # (n_roll, N) roller constraint rows
    K_spring: np.ndarray      # (N, N)
    B: np.ndarray             # (N, n_in)
    C: np.ndarray             # (n_out, N)
    r_coef: float
    full: bool
    Rt: np.ndarray | None = None      # (n_pfm, N) relative rotation rows (rotation with model 'full')
    lw: np.ndarray | None = None      # (n_pfm,) L/W
    c_over_a: float = _pfm.BCM_C / _pfm.BCM_A
    inertia: np.ndarray | None = None  # (n_stage,) kg m^2
    dep: np.ndarray | None = None      # coordinates eliminated by the rigid relations (pivots at q = 0)
    ind: np.ndarray | None = None      # independent coordinates

    @property
    def n(self) -> int:
        """Number N of stage coordinates."""
        return self.W.shape[1]

    @property
    def n_pfm(self) -> int:
        """Number of PFMs."""
        return self.W.shape[0]

    @property
    def n_rigid(self) -> int:
        """Number of rigid relations: the rows of ``R``, plus one per PFM in the simplified model."""
        return self.R.shape[0] + (0 if self.full else self.n_pfm)


def _selector(mech: Mechanism, stage: str, direction: np.ndarray, rho=(0.0, 0.0)) -> np.ndarray:
    """Row r with r.q = direction . (displacement of the point at offset rho on ``stage``).

    With rotation the point moves by theta z x rho (small rotations about the stage reference).
    """
    row = np.zeros(mech.n_coords)
    if stage == GROUND:
        return row
    nd = mech.dof_per_stage
    j = mech.stage_index(stage)
    row[nd * j:nd * j + 2] = direction
    if mech.rotation:
        row[nd * j + 2] = -direction[0] * rho[1] + direction[1] * rho[0]
    return row


def _rotation_selector(mech: Mechanism, stage: str) -> np.ndarray:
    row = np.zeros(mech.n_coords)
    if stage != GROUND:
        row[3 * mech.stage_index(stage) + 2] = 1.0
    return row


def _port(mech: Mechanism, stage: str, axis: float) -> np.ndarray:
    return _rotation_selector(mech, stage) if math.isnan(axis) else _selector(mech, stage, _unit(axis))


def _independent_rows(rows, n: int) -> np.ndarray:
    """Keep the linearly independent ones of constant constraint rows (rotations tied in closed loops)."""
    kept: list[np.ndarray] = []
    for r in rows:
        trial = np.array(kept + [r])
        if np.linalg.matrix_rank(trial, tol=1e-9) == len(trial):
            kept.append(r)
    return np.array(kept).reshape(len(kept), n)


def compile_mechanism(mech: Mechanism) -> Compiled:
    """Turn a :class:`Mechanism` into the selector arrays used by the batched numerics.

    Parameters
    ----------
    mech : Mechanism
        The mechanism.

    Returns
    -------
    Compiled
        Selector arrays, masses [kg], PFM stiffnesses [N/m] and lengths [m].
    """
    a_c = mech.bcm.get("a", _pfm.BCM_A)
    i_c = mech.bcm.get("i", _pfm.BCM_I)
    r_c = mech.bcm.get("r", _pfm.BCM_R)
    n = mech.n_coords
    W = np.zeros((len(mech.pfms), n))
    A = np.zeros((len(mech.pfms), n))
    gamma = np.zeros(len(mech.pfms))
    k = np.zeros(len(mech.pfms))
    scale = np.zeros(len(mech.pfms))
    length = np.zeros(len(mech.pfms))
    tl = np.zeros(len(mech.pfms))
    Rt = np.zeros((len(mech.pfms), n))
    lw = np.zeros(len(mech.pfms))
    for j, e in enumerate(mech.pfms):
        u = _unit(e.beam_axis_deg)
        v = np.array([-u[1], u[0]])
        W[j] = _selector(mech, e.end, v, e.attach_end) - _selector(mech, e.base, v, e.attach_base)
        A[j] = _selector(mech, e.end, u, e.attach_end) - _selector(mech, e.base, u, e.attach_base)
        if mech.rotation:
            Rt[j] = _rotation_selector(mech, e.end) - _rotation_selector(mech, e.base)
            lw[j] = e.length / e.half_spacing if e.half_spacing > 0 else 0.0
        gamma[j] = i_c / e.length
        scale[j] = e.stiffness_scale
        k[j] = 2.0 * a_c * scale[j] * e.stiffness_factor
        length[j] = e.length
        tl[j] = e.thickness / e.length
    R = np.zeros((len(mech.rollers), n))
    for j, (_, st, ax) in enumerate(mech.rollers):
        f = _unit(ax)
        R[j] = _selector(mech, st, np.array([-f[1], f[0]]))
    Ks = np.zeros((n, n))
    for _, a, b, ax, kk in mech.springs:
        s = _selector(mech, b, _unit(ax)) - _selector(mech, a, _unit(ax))
        Ks += kk * np.outer(s, s)
    B = np.stack([_port(mech, st, ax) for _, st, ax in mech.inputs], axis=1) if mech.inputs \
        else np.zeros((n, 0))
    C = np.stack([_port(mech, st, ax) for _, st, ax in mech.outputs], axis=0) if mech.outputs \
        else np.zeros((0, n))
    mass = np.array([m for _, m in mech.stages])
    full = mech.model == "full"
    if mech.rotation:
        rot = [_rotation_selector(mech, st) for st in mech.roller_rotation]
        if not full:
            rot += list(Rt)                     # Eq. (4.5): Theta = 0, a rigid relation per PFM
        R = np.concatenate([R, _independent_rows(rot, n)], axis=0)
    cm = Compiled(mech, mass, W, A, gamma, k, scale, length, tl, R, Ks, B, C, r_c, full,
                  Rt if (mech.rotation and full) else None, lw, mech.bcm.get("c", _pfm.BCM_C) / a_c,
                  np.array(mech.inertias) if mech.rotation else None)
    G0 = R if full else np.concatenate([A, R], axis=0)
    if G0.shape[0]:
        import scipy.linalg as sla

        _, rr, piv = sla.qr(G0, mode="economic", pivoting=True)
        d = np.abs(np.diag(rr))
        if G0.shape[0] > n or d[-1] < 1e-9 * d[0]:
            raise NanoposError(f"mechanism '{mech.name}': redundant constraints (rollers/PFMs constrain the "
                               "same motion twice)")
        cm.dep = np.sort(piv[:G0.shape[0]])
        cm.ind = np.sort(piv[G0.shape[0]:])
    return cm


def _batch(x, B: int, shape: tuple[int, ...], name: str) -> np.ndarray:
    arr = np.asarray(1.0 if x is None else x, dtype=float)
    try:
        return np.broadcast_to(arr, (B,) + shape).astype(float)
    except ValueError:
        raise NanoposError(f"{name} must broadcast to {(B,) + shape}, got shape {arr.shape}") from None


def stiffness_matrix(cm: Compiled, k_factor: np.ndarray, q: np.ndarray | None = None) -> np.ndarray:
    """Elastic stiffness K = sum_e k_e w_e w_e^T + springs [N/m], batched (B, N, N).

    With rotation and ``model='full'`` each PFM contributes the inverse of its symmetric
    (Y, Theta) compliance [[1/k, -(c/a) c_theta L^2/EI], [-(c/a) c_theta L^2/EI, c_theta L/EI]]
    (Eqs. 4.1, 4.3), with c_theta evaluated at the deflection in ``q``.

    Parameters
    ----------
    cm : Compiled
        Compiled mechanism (:func:`compile_mechanism`).
    k_factor : numpy.ndarray
        PFM stiffness factors [-], shape (B, n_pfm).
    q : numpy.ndarray, optional
        Stage coordinates [m, rad], shape (B, N), at which c_θ is evaluated; default 0.

    Returns
    -------
    numpy.ndarray
        K [N/m] (rotational entries in N·m/rad), shape (B, N, N).
    """
    kk = k_factor * cm.k_pfm  # (B, n_pfm)
    if cm.Rt is None:
        return np.einsum("be,ei,ej->bij", kk, cm.W, cm.W, optimize=True) + cm.K_spring
    y = np.zeros_like(kk) if q is None else q @ cm.W.T
    cth = cm.lw**2 * _pfm.axial_compliance(y / cm.length, cm.t_over_l, cm.r_coef)
    ei = cm.scale * cm.length**3 * k_factor
    c_yy = 1.0 / kk
    c_yt = -cm.c_over_a * cth * cm.length**2 / ei
    c_tt = cth * cm.length / ei
    det = c_yy * c_tt - c_yt**2
    k_yy, k_yt, k_tt = c_tt / det, -c_yt / det, c_yy / det
    K = (np.einsum("be,ei,ej->bij", k_yy, cm.W, cm.W, optimize=True)
         + np.einsum("be,ei,ej->bij", k_yt, cm.W, cm.Rt, optimize=True)
         + np.einsum("be,ei,ej->bij", k_yt, cm.Rt, cm.W, optimize=True)
         + np.einsum("be,ei,ej->bij", k_tt, cm.Rt, cm.Rt, optimize=True))
    return K + cm.K_spring


def mass_matrix(cm: Compiled, m_factor: np.ndarray) -> np.ndarray:
    """Diagonal mass matrix [kg, kg m^2] (B, N, N) from per-stage mass factors (B, n_stage).

    A mass factor scales a stage's inertia too.

    Parameters
    ----------
    cm : Compiled
        Compiled mechanism (:func:`compile_mechanism`).
    m_factor : numpy.ndarray
        Stage mass factors [-], shape (B, n_stage).

    Returns
    -------
    numpy.ndarray
        M [kg, kg·m²], shape (B, N, N).
    """
    if cm.inertia is not None:
        m = np.stack([m_factor * cm.mass, m_factor * cm.mass, m_factor * cm.inertia], axis=-1).reshape(len(m_factor), -1)
    else:
        m = np.repeat(m_factor * cm.mass, 2, axis=-1)
    out = np.zeros(m.shape + (m.shape[-1],))
    idx = np.arange(m.shape[-1])
    out[:, idx, idx] = m
    return out


def _constraint_parts(cm: Compiled, q: np.ndarray, k_factor: np.ndarray):
    """Relation values g, Jacobians G, compliances c and Hessian weights for all relations.

    Relation order: PFM axial relations (n_pfm), then rollers.
    """
    Bn = q.shape[0]
    y = q @ cm.W.T                                  # (B, n_pfm) transverse deflections [m]
    g_p = q @ cm.A.T - cm.gamma * y**2              # Eq. (4.2)/(4.4) residual
    G_p = cm.A[None] - 2.0 * (cm.gamma * y)[..., None] * cm.W[None]
    if cm.full:
        cx = _pfm.axial_compliance(y / cm.length, cm.t_over_l, cm.r_coef)
        c_p = cx / (cm.scale * k_factor)            # L^3 c_x/(EI) [m/N]
    else:
        c_p = np.zeros_like(y)
    g_r = q @ cm.R.T
    G_r = np.broadcast_to(cm.R, (Bn,) + cm.R.shape)
    g = np.concatenate([g_p, g_r], axis=1)
    G = np.concatenate([G_p, G_r], axis=1)
    c = np.concatenate([c_p, np.zeros_like(g_r)], axis=1)
    return g, G, c


def geometric_stiffness(cm: Compiled, lam: np.ndarray) -> np.ndarray:
    """sum_e lambda_e Hess(g_e) = -2 W^T diag(lambda_e i/L) W [N/m], batched.

    Parameters
    ----------
    cm : Compiled
        Compiled mechanism (:func:`compile_mechanism`).
    lam : numpy.ndarray
        Relation multipliers (PFM axial forces first) [N], shape (B, n_pfm + n_roll).

    Returns
    -------
    numpy.ndarray
        Geometric stiffness [N/m], shape (B, N, N).
    """
    lp = lam[:, :cm.n_pfm] * cm.gamma
    return -2.0 * np.einsum("be,ei,ej->bij", lp, cm.W, cm.W, optimize=True)


@dataclass
class Equilibrium:
    """Static equilibrium (batched): coordinates q [m], relation multipliers (axial forces) [N].

    Attributes
    ----------
    q : numpy.ndarray, shape (B, N)
        Stage coordinates [m] (rotations [rad]).
    lam : numpy.ndarray, shape (B, n_pfm + R.shape[0])
        Lagrange multipliers of the relations (PFM axial forces) [N].
    load_scale : numpy.ndarray, shape (B, k)
        Magnitudes of the operating-point loads [N].
    iterations : int
        Newton iterations used.
    """

    q: np.ndarray
    lam: np.ndarray
    load_scale: np.ndarray    # magnitudes of the operating-point loads [N], (B, k)
    iterations: int


def equilibrium(cm: Compiled, force_dir: np.ndarray, *, force: np.ndarray | None = None,
                target: tuple[np.ndarray, np.ndarray] | None = None,
                k_factor: np.ndarray | None = None, tol: float = 1e-10, max_iter: int = 50) -> Equilibrium:
    """Nonlinear static equilibrium under loads ``F s`` (Newton on the KKT system), batched.

    ``force_dir`` (N,) or (N, k): load directions.  Either ``force`` (B,) or (B, k) [N] gives
    the magnitudes ``s``, or ``target = (rows (N,) or (k, N), values (B,) or (B, k) [m])`` asks
    for the ``s`` that put ``rows . q`` at ``values``.  Solves ``K q - F s + G^T lam = 0``,
    ``g(q) - c lam = 0`` (+ ``rows q = values``).

    Parameters
    ----------
    cm : Compiled
        Compiled mechanism (:func:`compile_mechanism`).
    force_dir : numpy.ndarray
        Load directions F, shape (N,) or (N, k).
    force : numpy.ndarray, optional
        Load magnitudes s [N], shape (B,) or (B, k).
    target : tuple of numpy.ndarray, optional
        (rows, values [m]): output rows and the values they must reach.
    k_factor : numpy.ndarray, optional
        PFM stiffness factors [-], shape (B, n_pfm) or (n_pfm,); default 1.
    tol : float
        Relative step tolerance of the Newton iteration.
    max_iter : int
        Most Newton steps.

    Returns
    -------
    Equilibrium
        q [m], multipliers λ [N], load magnitudes s [N] and the number of iterations.

    Raises
    ------
    NanoposError
        If neither ``force`` nor ``target`` is given, the targets do not match the load
        directions, or the Newton iteration is singular, diverges or does not converge.
    """
    N = cm.n
    if force is None and target is None:
        raise NanoposError("equilibrium needs a force or a target displacement")
    F = np.asarray(force_dir, dtype=float)
    F = F[:, None] if F.ndim == 1 else F
    nk = F.shape[1]
    if target is not None:
        rows = np.atleast_2d(np.asarray(target[0], dtype=float))
        vals = np.asarray(target[1], dtype=float)
        vals = vals.reshape(len(vals), -1) if vals.ndim <= 1 else vals
        if rows.shape[0] != nk or vals.shape[1] != nk:
            raise NanoposError("equilibrium: one target per load direction is needed")
        Bn = vals.shape[0]
    else:
        s0 = np.asarray(force, dtype=float)
        s0 = s0.reshape(len(s0), -1) if s0.ndim <= 1 else s0
        Bn = s0.shape[0]
    kf = _batch(k_factor, Bn, (cm.n_pfm,), "stiffness factors")
    K = stiffness_matrix(cm, kf)
    nrel = cm.n_pfm + cm.R.shape[0]
    q = np.zeros((Bn, N))
    lam = np.zeros((Bn, nrel))
    s = np.zeros((Bn, nk)) if target is not None else s0.copy()
    extra = nk if target is not None else 0
    size = N + nrel + extra
    idx = np.arange(nrel)
    J = np.zeros((Bn, size, size))          # KKT matrix, allocated once; constant blocks set once
    if target is not None:
        J[:, :N, N + nrel:] = -F
        J[:, N + nrel:, :N] = rows
    it = 0
    for it in range(1, max_iter + 1):
        if cm.Rt is not None:
            K = stiffness_matrix(cm, kf, q)
        g, G, c = _constraint_parts(cm, q, kf)
        r1 = np.einsum("bij,bj->bi", K, q) - s @ F.T + np.einsum("bki,bk->bi", G, lam)
        res = [r1, g - c * lam]
        J[:, :N, :N] = K
        if it > 1:
            J[:, :N, :N] += geometric_stiffness(cm, lam)
        J[:, :N, N:N + nrel] = np.swapaxes(G, 1, 2)
        J[:, N:N + nrel, :N] = G
        J[:, N + idx, N + idx] = -c
        if target is not None:
            res.append(q @ rows.T - vals)
        rvec = np.concatenate(res, axis=1)
        try:
            dx = np.linalg.solve(J, -rvec[..., None])[..., 0]
        except np.linalg.LinAlgError:
            raise NanoposError(f"mechanism '{cm.mech.name}': static equilibrium is singular "
                               "(an unconstrained DoF or redundant constraints)") from None
        if not np.all(np.isfinite(dx)):
            raise NanoposError(f"mechanism '{cm.mech.name}': static equilibrium diverged")
        q = q + dx[:, :N]
        lam = lam + dx[:, N:N + nrel]
        if target is not None:
            s = s + dx[:, N + nrel:]
        if it > 1 and np.max(np.abs(dx[:, :N])) <= tol * max(float(np.max(np.abs(q))), 1e-3):
            break
    else:
        raise NanoposError(f"mechanism '{cm.mech.name}': static equilibrium did not converge "
                           f"in {max_iter} Newton steps (operating point beyond the model's range?)")
    return Equilibrium(q, lam, s, it)


@dataclass
class Linearized:
    """Linearised model M z'' + K z = b u, y = c z in independent coordinates (batched).

    ``T`` maps the reduced coordinates z to all stage coordinates q = T z.

    Attributes
    ----------
    M : numpy.ndarray, shape (B, n, n)
        Reduced mass matrix [kg].
    K : numpy.ndarray, shape (B, n, n)
        Reduced stiffness matrix [N/m] (symmetric).
    b : numpy.ndarray, shape (B, n, n_in)
        Input vectors in reduced coordinates.
    c : numpy.ndarray, shape (B, n_out, n)
        Output rows in reduced coordinates.
    T : numpy.ndarray, shape (B, N, n)
        Map from the reduced coordinates z to the stage coordinates q.
    coord_names : list of str
        Names of the reduced coordinates (``"z1"``, ``"z2"``, ...).
    input_names : list of str
        Input names, one per column of ``b``.
    output_names : list of str
        Output names, one per row of ``c``.
    """

    M: np.ndarray     # (B, n, n) kg
    K: np.ndarray     # (B, n, n) N/m
    b: np.ndarray     # (B, n, n_in)
    c: np.ndarray     # (B, n_out, n)
    T: np.ndarray     # (B, N, n)
    coord_names: list[str]
    input_names: list[str]
    output_names: list[str]


def linearize(cm: Compiled, eq: Equilibrium, *, m_factor: np.ndarray | None = None,
              k_factor: np.ndarray | None = None, geometric: bool = True) -> Linearized:
    """Linearise about a static equilibrium; constraints are eliminated by a null-space basis.

    Tangent stiffness: elastic K + geometric sum(lambda Hess g) (dropped if ``geometric`` is
    False) + compliant relations G_c^T diag(1/c) G_c (``model='full'``).

    Parameters
    ----------
    cm : Compiled
        Compiled mechanism (:func:`compile_mechanism`).
    eq : Equilibrium
        Static equilibrium (batched, B members).
    m_factor : numpy.ndarray, optional
        Stage mass factors [-], shape (B, n_stage) or (n_stage,); default 1.
    k_factor : numpy.ndarray, optional
        PFM stiffness factors [-], shape (B, n_pfm) or (n_pfm,); default 1.
    geometric : bool
        Include the geometric stiffness of the multipliers.

    Returns
    -------
    Linearized
        M [kg], K [N/m], b, c and T in reduced coordinates (batched).

    Raises
    ------
    NanoposError
        If a factor has the wrong shape or the constraints are singular at the operating point.
    """
    Bn = eq.q.shape[0]
    kf = _batch(k_factor, Bn, (cm.n_pfm,), "stiffness factors")
    mf = _batch(m_factor, Bn, (len(cm.mass),), "mass factors")
    K = stiffness_matrix(cm, kf, eq.q)
    if geometric:
        K = K + geometric_stiffness(cm, eq.lam)
    g, G, c = _constraint_parts(cm, eq.q, kf)
    if cm.full:
        Gc = G[:, :cm.n_pfm]
        cc = c[:, :cm.n_pfm]
        K = K + np.einsum("bki,bk,bkj->bij", Gc, 1.0 / cc, Gc)
        Gr = G[:, cm.n_pfm:]
    else:
        Gr = G
    N = cm.n
    nr = Gr.shape[1]
    if nr:
        # coordinate partitioning q_dep = -G_dep^-1 G_ind q_ind (pivots chosen at q = 0)
        Gd = Gr[:, :, cm.dep]
        Gi = Gr[:, :, cm.ind]
        try:
            X = -np.linalg.solve(Gd, Gi)
        except np.linalg.LinAlgError:
            raise NanoposError(f"mechanism '{cm.mech.name}': the constraints become singular at this operating "
                               "point") from None
        T = np.zeros((Bn, N, N - nr))
        T[:, cm.dep, :] = X
        T[:, cm.ind, np.arange(N - nr)] = 1.0
    else:
        T = np.broadcast_to(np.eye(N), (Bn, N, N)).copy()
    M = mass_matrix(cm, mf)
    Tt = np.swapaxes(T, 1, 2)
    Mr = Tt @ M @ T
    Kr = Tt @ K @ T
    Kr = 0.5 * (Kr + np.swapaxes(Kr, 1, 2))
    br = Tt @ cm.B
    cr = cm.C @ T
    n = T.shape[2]
    return Linearized(Mr, Kr, br, cr, T, [f"z{j + 1}" for j in range(n)],
                      [n_ for n_, _, _ in cm.mech.inputs], [n_ for n_, _, _ in cm.mech.outputs])


def check_stable(cm: Compiled, lin: Linearized) -> None:
    """Raise a message naming the stage/axis of an unconstrained (zero-stiffness) DoF.

    Parameters
    ----------
    cm : Compiled
        Compiled mechanism (:func:`compile_mechanism`).
    lin : Linearized
        Linearised model (batched).

    Raises
    ------
    NanoposError
        If a batch member's tangent stiffness has a zero or negative eigenvalue (an
        unconstrained DoF, or a PFM buckled by the axial loads).
    """
    w = np.linalg.eigvalsh(lin.K)
    scale = np.max(np.abs(w), axis=1)
    bad = np.nonzero(w[:, 0] <= 1e-9 * scale)[0]
    if bad.size:
        b = bad[0]
        vals, vecs = np.linalg.eigh(lin.K[b])
        full = lin.T[b] @ vecs[:, 0]
        j = int(np.argmax(np.abs(full)))
        names = cm.mech.coord_names()
        if vals[0] < -1e-9 * scale[b]:
            raise NanoposError(f"mechanism '{cm.mech.name}': unstable at this operating point (negative "
                               f"tangent stiffness, mostly along {names[j]}); the axial loads buckle a PFM")
        raise NanoposError(f"mechanism '{cm.mech.name}': unconstrained DoF along {names[j]} (no PFM, "
                           "spring or roller restrains it)")


def direction_vector(mech: Mechanism, stage: str, axis_deg: float) -> np.ndarray:
    """Coordinate selector of ``stage`` along ``axis_deg`` (N,); ``nan`` selects its rotation.

    Parameters
    ----------
    mech : Mechanism
        The mechanism.
    stage : str
        Stage name.
    axis_deg : float
        Direction in the plane [deg]; nan selects the stage's rotation.

    Returns
    -------
    numpy.ndarray
        Selector, shape (N,).

    Raises
    ------
    NanoposError
        If there is no stage named ``stage``.
    """
    if stage not in mech.stage_names:
        mech.stage_index(stage)
    return _port(mech, stage, axis_deg)


def mass_factors(mech: Mechanism, deviations_pct: Mapping[str, float] | None) -> np.ndarray:
    """Per-stage mass factors 1 + delta/100, Eq. (4.18), from {stage: percent}.

    Parameters
    ----------
    mech : Mechanism
        The mechanism.
    deviations_pct : Mapping[str, float] or None
        Mass deviation δ [%] per stage name; None: none.

    Returns
    -------
    numpy.ndarray
        Factors [-], shape (n_stage,).

    Raises
    ------
    NanoposError
        If a stage is unknown or a deviation is not finite and > -100 %.
    """
    f = np.ones(len(mech.stages))
    for st, pct in (deviations_pct or {}).items():
        j = mech.stage_index(str(st))
        if not math.isfinite(pct) or pct <= -100:
            raise NanoposError(f"mass deviation of stage '{st}' must be > -100 %, got {pct}")
        f[j] = 1.0 + pct / 100.0
    return f


def stiffness_factors(mech: Mechanism, deviations_pct: Mapping[str, float] | None) -> np.ndarray:
    """Per-PFM stiffness factors from {pfm name or dpfm name: percent} (times the element's own factor).

    Parameters
    ----------
    mech : Mechanism
        The mechanism.
    deviations_pct : Mapping[str, float] or None
        Stiffness deviation [%] per PFM or DPFM name (a DPFM name applies to both its
        halves); None: none.

    Returns
    -------
    numpy.ndarray
        Factors [-], shape (n_pfm,).

    Raises
    ------
    NanoposError
        If a name matches no PFM or a deviation is not finite and > -100 %.
    """
    names = [e.name for e in mech.pfms]
    f = np.array([e.stiffness_factor for e in mech.pfms])
    for key, pct in (deviations_pct or {}).items():
        hit = [j for j, n in enumerate(names) if n == key or n.rsplit(".", 1)[0] == key]
        if not hit:
            raise NanoposError(f"no PFM or DPFM named '{key}'; PFMs: {', '.join(names)}")
        if not math.isfinite(pct) or pct <= -100:
            raise NanoposError(f"stiffness deviation of '{key}' must be > -100 %, got {pct}")
        f[hit] *= 1.0 + pct / 100.0
    return f


def stages_of(mech: Mechanism, names: Sequence[str]) -> list[int]:
    """Indices of the stages ``names``.

    Parameters
    ----------
    mech : Mechanism
        The mechanism.
    names : sequence of str
        Stage names.

    Returns
    -------
    list of int
        Stage indices, in the order of ``names``.

    Raises
    ------
    NanoposError
        If a name is not a stage of ``mech``.
    """
    return [mech.stage_index(n) for n in names]
