"""Reading, validating and modifying system descriptions (TOML -> :class:`System`).

File layout (see ``nanopos init`` for an annotated file)::

    [meta]
    name = "my-stage"
    description = "..."
    amplifier_mode = "voltage"                # voltage | current

    [loop]
    rate = { value = 5000.0, unit = "Hz", source = "controller board" }
    delay_samples = 1                         # a bare number is taken in the canonical unit

    [electronics]  ...  [limits]  ...  [disturbances]  ...

    [axis.x.actuator]
    kind = "voice_coil"                       # voice_coil | mma
    force_constant = { value = 8.0, unit = "N/A", source = "datasheet" }
    ...
    [axis.x.flexure]
    kind = "lumped"                           # lumped | mechanism
    [axis.x.controller]
    kind = "tf"                               # tf | zpk | ss | model
    domain = "s"
    gain = 1.0
    num = [[1.0, 100.0]]
    den = [[1.0, 0.0], [1.0, 2000.0]]

A scalar is either a table ``{value, unit, source[, note]}`` whose unit must be the key's
canonical unit (:data:`nanopos.system.schema.SCHEMA`), or a bare number in that unit.
Unknown keys, wrong units, non-finite or out-of-range values are refused with a one-line
:class:`~nanopos.errors.NanoposError` naming the key path and what is allowed.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import replace
from importlib import resources
from pathlib import Path
from typing import Any, Mapping

from nanopos.errors import NanoposError
from nanopos.system.schema import (ACTUATOR_KINDS, AMPLIFIER_MODES, DOMAINS, FILTER_KINDS, FLEXURE_KINDS,
                                   SCHEMA, Actuator, Axis, FilterSpec, Flexure, Quantity, Section, Spec, System,
                                   section_replace)

_DATA = "nanopos.system.data"
#: the bundled thesis stages (one spelling everywhere: hyphenated)
BUNDLED = {"single-axis": "single-axis.toml", "xy": "xy.toml"}
MAX_AXES = 6


def _quantity(key: str, spec, raw: Any, where: Path | str) -> Quantity:
    if isinstance(raw, Mapping) and "from" in raw:
        return _referenced(key, spec, raw, where)
    if isinstance(raw, Mapping):
        extra = set(raw) - {"value", "unit", "source", "note"}
        if extra:
            raise NanoposError(f"{where}: {key} has unknown field(s) {', '.join(sorted(extra))}; "
                               "allowed: value, unit, source, note")
        if "value" not in raw:
            raise NanoposError(f"{where}: {key} needs a value ({spec.allowed()})")
        unit = raw.get("unit", spec.unit.split("|")[0])
        if unit not in spec.unit.split("|"):
            raise NanoposError(f"{where}: {key} must be given in {spec.unit} (SI), got unit '{unit}'")
        src, note = raw.get("source", "user"), raw.get("note", "")
        if not isinstance(src, str) or not isinstance(note, str):
            raise NanoposError(f"{where}: {key}.source and .note must be strings")
        return Quantity(spec.check(f"{where}: {key}", raw["value"]), unit, src, note)
    return Quantity(spec.check(f"{where}: {key}", raw), spec.unit, "user")


def _split_ref(ref: Any, key: str, where) -> tuple[str, str]:
    if not (isinstance(ref, str) and ref.count(":") == 1):
        raise NanoposError(f"{where}: {key}.from must be 'SET:KEY' naming a bundled parameter set, got {ref!r}")
    return tuple(ref.split(":"))  # type: ignore[return-value]


def _referenced(key: str, spec, raw: Mapping, where) -> Quantity:
    """A value kept in a bundled parameter set (its one home), e.g. ``{from = "driver:power_rating"}``."""
    from nanopos.params import bundled

    if set(raw) - {"from", "note"}:
        raise NanoposError(f"{where}: {key} with 'from' takes no value/unit/source of its own")
    set_name, pkey = _split_ref(raw["from"], key, where)
    p = bundled(set_name)[pkey]
    if p.unit not in spec.unit.split("|"):
        raise NanoposError(f"{where}: {key}.from {raw['from']} is in {p.unit}, the key needs {spec.unit}")
    return Quantity(spec.check(f"{where}: {key}", p.value), p.unit, f"{p.source} [{set_name}.{pkey}]", p.note)


def _check_table(raw: Any, allowed, where, path: str) -> None:
    """``raw`` must be a table whose keys are all in ``allowed`` (one-line error otherwise)."""
    if not isinstance(raw, Mapping):
        raise NanoposError(f"{where}: [{path}] must be a table")
    unknown = set(raw) - set(allowed)
    if unknown:
        raise NanoposError(f"{where}: [{path}] has unknown key(s) {', '.join(sorted(unknown))}; "
                           f"allowed: {', '.join(sorted(allowed))}")


def _section(name: str, raw: Any, where, path: str, schema: str | None = None, allow=()) -> Section:
    schema = schema or name
    specs = SCHEMA[schema]
    raw = {} if raw is None else raw
    _check_table(raw, list(specs) + list(allow), where, path)
    vals = {}
    for key, spec in specs.items():
        if key in raw:
            vals[key] = _quantity(f"{path}.{key}", spec, raw[key], where)
        elif spec.default is not None:
            vals[key] = Quantity(float(spec.default), spec.unit, "default")
    return Section(vals, path)


def _require(sec: Section, keys, where, path: str) -> None:
    missing = [k for k in keys if k not in sec.values]
    if missing:
        specs = SCHEMA[path.split(".")[-1]] if path.split(".")[-1] in SCHEMA else {}
        hint = "; ".join(f"{k}: {specs[k].allowed()}" for k in missing if k in specs)
        raise NanoposError(f"{where}: [{path}] is missing {', '.join(missing)}" + (f" ({hint})" if hint else ""))


def _choice(raw: Mapping, key: str, allowed, where, path: str, default: str | None = None) -> str:
    v = raw.get(key, default)
    if v is None:
        raise NanoposError(f"{where}: [{path}] needs {key} (one of {', '.join(allowed)})")
    if v not in allowed:
        raise NanoposError(f"{where}: {path}.{key} must be one of {', '.join(allowed)}, got {v!r}")
    return v


def _numbers(v: Any, key: str, where, depth: int) -> tuple:
    """Nested lists of finite numbers as nested tuples (depth 1 or 2)."""
    if not isinstance(v, list):
        raise NanoposError(f"{where}: {key} must be a list of numbers" + (" lists" if depth == 2 else ""))
    if depth == 2:
        return tuple(_numbers(r, key, where, 1) for r in v)
    out = []
    for x in v:
        if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
            raise NanoposError(f"{where}: {key} must hold finite numbers only, got {x!r}")
        out.append(float(x))
    return tuple(out)


_FILTER_KEYS = {"kind", "domain", "gain", "num", "den", "zeros", "poles", "A", "B", "C", "D", "to_si", "file",
                "name", "unit", "source", "note"}


def _filter_from(raw: Mapping, where, path: str) -> dict:
    """A transfer function kept in a bundled parameter set: ``from = "single_axis:P"``."""
    from nanopos.params import bundled

    if set(raw) - {"from", "kind", "domain", "note"}:
        raise NanoposError(f"{where}: [{path}] with 'from' takes only kind, domain and note besides it")
    set_name, name = _split_ref(raw["from"], path, where)
    spec = bundled(set_name).tf(name)
    return {"kind": "tf", "domain": raw.get("domain", "s"), "gain": spec.gain, "num": [list(f) for f in spec.num],
            "den": [list(f) for f in spec.den], "to_si": spec.to_si, "unit": spec.si_unit,
            "source": f"{spec.source} [{set_name}.{name}]", "note": raw.get("note", spec.note)}


def _filter(raw: Any, where, path: str, kinds=FILTER_KINDS, base: Path | None = None) -> FilterSpec:
    if not isinstance(raw, Mapping):
        raise NanoposError(f"{where}: [{path}] must be a table")
    if "from" in raw:
        raw = _filter_from(raw, where, path)
    _check_table(raw, _FILTER_KEYS, where, path)
    kind = _choice(raw, "kind", kinds, where, path)
    domain = _choice(raw, "domain", DOMAINS, where, path, "s")
    kw: dict[str, Any] = {"kind": kind, "domain": domain}
    for k in ("gain", "to_si"):
        if k in raw:
            v = raw[k]
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v == 0:
                raise NanoposError(f"{where}: {path}.{k} must be a finite non-zero number, got {v!r}")
            kw[k] = float(v)
    for k in ("file", "name", "unit", "source", "note"):
        if k in raw:
            if not isinstance(raw[k], str):
                raise NanoposError(f"{where}: {path}.{k} must be a string")
            kw[k] = raw[k]
    need = {"tf": ("num", "den"), "zpk": ("poles",), "ss": ("A", "B", "C", "D"), "model": ("file",)}[kind]
    missing = [k for k in need if k not in raw]
    if missing:
        raise NanoposError(f"{where}: [{path}] kind = '{kind}' needs {', '.join(missing)}")
    for k, depth in (("num", 2), ("den", 2), ("zeros", 1), ("poles", 1), ("A", 2), ("B", 2), ("C", 2), ("D", 2)):
        if k in raw:
            kw[k] = _numbers(raw[k], f"{path}.{k}", where, depth)
    if kind == "model":
        f = Path(kw["file"])
        if not f.is_absolute() and base is not None:
            f = base / f
        kw["file"] = str(f)
    if kind == "tf" and not any(any(c != 0 for c in fac) for fac in kw["den"]):
        raise NanoposError(f"{where}: {path}.den must not be zero")
    return FilterSpec(**kw)


def _actuator(raw: Any, where, path: str) -> Actuator:
    if not isinstance(raw, Mapping):
        raise NanoposError(f"{where}: [{path}] must be a table")
    kind = _choice(raw, "kind", ACTUATOR_KINDS, where, path)
    body = {k: v for k, v in raw.items() if k not in ("kind", "design")}
    sec = _section("actuator", body, where, path)
    _require(sec, ("force_constant", "resistance", "inductance"), where, path)
    design = raw.get("design", "")
    if not isinstance(design, str):
        raise NanoposError(f"{where}: {path}.design must be a string (an MMA parameter set name or file)")
    return Actuator(kind, sec, design)


def _flexure(raw: Any, where, path: str, base: Path | None) -> Flexure:
    if not isinstance(raw, Mapping):
        raise NanoposError(f"{where}: [{path}] must be a table")
    kind = _choice(raw, "kind", FLEXURE_KINDS, where, path)
    if kind == "lumped":
        sec = _section("flexure", {k: v for k, v in raw.items() if k != "kind"}, where, path)
        _require(sec, ("mass", "stiffness"), where, path)
        return Flexure(kind, sec)
    strs = ("mechanism", "input", "output")
    body = {k: v for k, v in raw.items() if k not in ("kind", "thickness") + strs}
    sec = _section("mechanism", body, where, path, "mechanism")
    for k in strs:
        if k in raw and not isinstance(raw[k], str):
            raise NanoposError(f"{where}: {path}.{k} must be a string")
    mech = raw.get("mechanism", "")
    if not mech:
        raise NanoposError(f"{where}: [{path}] kind = 'mechanism' needs mechanism (mech1, mech2, xy or a .toml file)")
    if mech.endswith(".toml") and base is not None and not Path(mech).is_absolute():
        mech = str(base / mech)
    th = raw.get("thickness")
    if th is not None:
        th = SCHEMA_THICKNESS.check(f"{where}: {path}.thickness", th)
    return Flexure(kind, sec, mech, raw.get("input", ""), raw.get("output", ""), th)


SCHEMA_THICKNESS = Spec("m", 0.0, 0.1, "beam thickness of the mechanism's flexures", lo_open=True)
_AXIS_KEYS = {"actuator", "flexure", "plant", "controller", "feedforward"}


def check_controller_rate(path, spec: FilterSpec, rate_hz: float | None) -> None:
    """Refuse a z-domain controller file whose ``[design] loop_rate_hz`` is not ``rate_hz``.

    Parameters
    ----------
    path : str or pathlib.Path
        The controller file (its ``[design]`` table is read).
    spec : FilterSpec
        Its ``[controller]`` entry.
    rate_hz : float or None
        The loop rate [Hz] it is to run at; None: not checked.

    Raises
    ------
    NanoposError
        If the entry is in the z domain and the file records another loop rate.
    """
    from nanopos.validate import load_toml

    if spec.domain != "z" or rate_hz is None:
        return
    design = load_toml(Path(path), "controller file").get("design", {})
    fs = design.get("loop_rate_hz") if isinstance(design, dict) else None
    if isinstance(fs, (int, float)) and not isinstance(fs, bool) and abs(fs - rate_hz) > 1e-9 * rate_hz:
        raise NanoposError(f"{path}: a z-domain controller designed at {fs:g} Hz ([design] loop_rate_hz) cannot "
                           f"run at the loop rate {rate_hz:g} Hz: its coefficients hold at {fs:g} Hz only "
                           "(redesign at this rate, or write it in the s domain)")


def is_controller_file(path) -> bool:
    """True for a controller file (a ``[controller]`` table, as ``nanopos control shape --out`` writes).

    Parameters
    ----------
    path : str or pathlib.Path
        A file.

    Returns
    -------
    bool
        True if it is an existing ``.toml`` file with a ``[controller]`` table.
    """
    from nanopos.validate import load_toml

    f = Path(path)
    return f.suffix == ".toml" and f.is_file() and "controller" in load_toml(f, "model file")


def _controller(spec: FilterSpec, rate_hz: float | None = None) -> FilterSpec:
    """``[axis.NAME.controller]``; a ``kind = "model"`` entry naming a controller file is that file's
    controller (a model file of ``nanopos identify`` stays a model entry).  A z-domain controller
    designed at another loop rate (its ``[design] loop_rate_hz``) than the system's ``rate_hz`` is
    refused: its coefficients hold only at the rate they were computed for."""
    if spec.kind != "model" or not is_controller_file(spec.file):
        return spec
    inner = load_controller_file(spec.file)
    check_controller_rate(spec.file, inner, rate_hz)
    if inner.kind == "model" and is_controller_file(inner.file):
        raise NanoposError(f"{spec.file}: a controller file's kind = \"model\" must name a model file "
                           f"(nanopos identify), not another controller file ({inner.file})")
    return inner


def _axis(name: str, raw: Any, where, base: Path | None, rate_hz: float | None = None) -> Axis:
    path = f"axis.{name}"
    _check_table(raw, _AXIS_KEYS, where, path)
    for k in ("actuator", "flexure", "controller"):
        if k not in raw:
            raise NanoposError(f"{where}: [{path}] needs a [{path}.{k}] table")
    plant = raw.get("plant")
    plant = None if plant is None else _filter(plant, where, f"{path}.plant", ("physics",) + FILTER_KINDS, base)
    ff = raw.get("feedforward")
    return Axis(name, _actuator(raw["actuator"], where, f"{path}.actuator"),
                _flexure(raw["flexure"], where, f"{path}.flexure", base),
                _controller(_filter(raw["controller"], where, f"{path}.controller", FILTER_KINDS, base), rate_hz),
                plant if plant is None or plant.kind != "physics" else None,
                None if ff is None else _filter(ff, where, f"{path}.feedforward", FILTER_KINDS, base))


_TOP = {"meta", "loop", "electronics", "limits", "disturbances", "axis"}


def parse_system(data: Mapping[str, Any], where: str = "system", base: Path | None = None) -> System:
    """Build a :class:`System` from a parsed TOML mapping, validating every key.

    Parameters
    ----------
    data : Mapping
        The parsed TOML document (layout in the module docstring; values in SI units).
    where : str, optional
        Name of the source (file path or bundled name) for messages and the default
        ``meta.name``.
    base : pathlib.Path or None, optional
        Directory that relative ``model`` and mechanism ``.toml`` files are resolved against.

    Returns
    -------
    System
        The validated system description.

    Raises
    ------
    NanoposError
        If a table or key is unknown or missing, a unit is not the canonical one, a value is
        not finite or out of range, or there are no or more than :data:`MAX_AXES` axes.
    """
    if not isinstance(data, Mapping):
        raise NanoposError(f"{where}: a system description must be a TOML table")
    unknown = set(data) - _TOP
    if unknown:
        raise NanoposError(f"{where}: unknown top-level table(s) {', '.join(sorted(unknown))}; "
                           f"allowed: {', '.join(sorted(_TOP))}")
    meta = data.get("meta", {})
    if not isinstance(meta, Mapping):
        raise NanoposError(f"{where}: [meta] must be a table")
    mode = _choice(meta, "amplifier_mode", AMPLIFIER_MODES, where, "meta")
    name, desc = meta.get("name", Path(where).stem), meta.get("description", "")
    if not isinstance(name, str) or not isinstance(desc, str):
        raise NanoposError(f"{where}: meta.name and meta.description must be strings")
    loop = _section("loop", data.get("loop"), where, "loop")
    _require(loop, ("rate",), where, "loop")
    el = _section("electronics", data.get("electronics"), where, "electronics")
    _require(el, ("amplifier_gain", "amplifier_bandwidth"), where, "electronics")
    lim = _section("limits", data.get("limits"), where, "limits")
    _require(lim, ("stroke",), where, "limits")
    dist = _section("disturbances", data.get("disturbances"), where, "disturbances")
    axes_raw = data.get("axis")
    if not isinstance(axes_raw, Mapping) or not axes_raw:
        raise NanoposError(f"{where}: needs at least one [axis.NAME] table (e.g. [axis.x.actuator])")
    if len(axes_raw) > MAX_AXES:
        raise NanoposError(f"{where}: at most {MAX_AXES} axes are supported, got {len(axes_raw)}")
    axes = tuple(_axis(str(n), a, where, base, loop["rate"]) for n, a in axes_raw.items())
    return System(name, desc, mode, loop, el, lim, dist, axes, str(where), dict(data))


def _read_toml(p: Path) -> dict:
    from nanopos.validate import load_toml

    if not p.exists():
        raise NanoposError(f"{p}: no such system file")
    return load_toml(p, "system description")


def bundled_text(name: str) -> str:
    """The annotated TOML text of a bundled thesis system (``single-axis`` or ``xy``).

    Parameters
    ----------
    name : str
        Bundled system name (``single_axis`` accepted, see :func:`normalise_name`).

    Returns
    -------
    str
        The TOML text.

    Raises
    ------
    NanoposError
        If ``name`` is not a bundled system.
    """
    key = normalise_name(name)
    return (resources.files(_DATA) / BUNDLED[key]).read_text(encoding="utf-8")


def normalise_name(name: str) -> str:
    """One spelling of the bundled system names: ``single-axis`` (``single_axis`` accepted) or ``xy``.

    Parameters
    ----------
    name : str
        A bundled system name.

    Returns
    -------
    str
        The hyphenated name, a key of :data:`BUNDLED`.

    Raises
    ------
    NanoposError
        If ``name`` is not a bundled system.
    """
    key = str(name).replace("_", "-")
    if key not in BUNDLED:
        raise NanoposError(f"unknown system '{name}'; bundled: {', '.join(BUNDLED)} (or give a .toml file)")
    return key


def load_system(name_or_path: str | Path | System = "single-axis", overrides: Mapping[str, float] | None = None) -> System:
    """A bundled thesis system (``"single-axis"``, ``"xy"``) or a user's system TOML file.

    ``overrides``: dotted keys -> SI values (``{"axis.x.flexure.stiffness": 4e3}``), as the
    CLI's ``--set``.  A :class:`System` passed in is returned (with the overrides applied).

    Parameters
    ----------
    name_or_path : str or pathlib.Path or System, optional
        A bundled name, a path (anything with a suffix is read as a file), or a System.
    overrides : Mapping of str to float, optional
        Dotted keys -> values in the keys' SI units (see :func:`apply_overrides`).

    Returns
    -------
    System
        The validated system, overrides applied.

    Raises
    ------
    NanoposError
        If the name is not bundled, the file does not exist or is invalid, or an override is
        refused.
    """
    if isinstance(name_or_path, System):
        sysd = name_or_path
    else:
        s = str(name_or_path)
        if s.endswith(".toml") or Path(s).suffix:
            p = Path(s)
            sysd = parse_system(_read_toml(p), str(p), p.parent)
        else:
            key = normalise_name(s)
            sysd = parse_system(tomllib.loads(bundled_text(key)), key, None)
    return apply_overrides(sysd, overrides) if overrides else sysd


def _override_one(sysd: System, key: str, value: float) -> System:
    parts = key.split(".")
    src = Quantity(0.0, "", "user override")  # provenance of every overridden value
    if len(parts) == 2 and parts[0] in ("loop", "electronics", "limits", "disturbances"):
        sec_name, k = parts
        spec = SCHEMA[sec_name].get(k)
        if spec is None:
            raise NanoposError(f"--set {key}: [{sec_name}] has no key '{k}'; known: {', '.join(sorted(SCHEMA[sec_name]))}")
        q = Quantity(spec.check(key, value), spec.unit, src.source)
        return replace(sysd, **{sec_name: section_replace(getattr(sysd, sec_name), k, q)})
    if len(parts) == 4 and parts[0] == "axis" and parts[2] in ("actuator", "flexure"):
        _, ax, part, k = parts
        axis = sysd.axis(ax)
        comp = getattr(axis, part)
        schema = part if part == "actuator" or comp.kind == "lumped" else "mechanism"
        if part == "flexure" and k == "thickness" and comp.kind == "mechanism":
            comp = replace(comp, thickness=SCHEMA_THICKNESS.check(key, value))
        else:
            spec = SCHEMA[schema].get(k)
            if spec is None:
                raise NanoposError(f"--set {key}: [axis.{ax}.{part}] ({comp.kind}) has no key '{k}'; "
                                   f"known: {', '.join(sorted(SCHEMA[schema]))}")
            comp = replace(comp, values=section_replace(comp.values, k, Quantity(spec.check(key, value), spec.unit,
                                                                                  src.source)))
        axes = tuple(replace(a, **{part: comp}) if a.name == ax else a for a in sysd.axes)
        return replace(sysd, axes=axes)
    raise NanoposError(f"--set {key}: keys look like loop.rate, limits.power, axis.x.flexure.stiffness, "
                       "axis.x.actuator.force_constant or axis.*.flexure.stiffness (all axes)")


def apply_overrides(sysd: System, overrides: Mapping[str, float]) -> System:
    """Return ``sysd`` with dotted-key overrides applied (each validated against the schema).

    Parameters
    ----------
    sysd : System
        The system.
    overrides : Mapping of str to float
        Dotted keys (``loop.rate``, ``limits.power``, ``axis.x.flexure.stiffness``,
        ``axis.*.actuator.force_constant`` for all axes, ...) -> values in the keys' SI units.

    Returns
    -------
    System
        A new system with the values replaced (source ``user override``).

    Raises
    ------
    NanoposError
        If a key has an unknown form, names an unknown section, axis or key, or a value is
        out of range.
    """
    for key, value in overrides.items():
        parts = key.split(".")
        if len(parts) == 3 and parts[0] == "axis" and parts[1] == "*":
            raise NanoposError(f"--set {key}: name the part too, e.g. axis.*.flexure.stiffness")
        if len(parts) == 4 and parts[0] == "axis" and parts[1] == "*":
            for a in sysd.axes:
                sysd = _override_one(sysd, f"axis.{a.name}.{parts[2]}.{parts[3]}", value)
            continue
        sysd = _override_one(sysd, key, value)
    return sysd


def load_controller_file(path: str | Path) -> FilterSpec:
    """The ``[controller]`` table of a controller file (``nanopos control shape --out``) as a FilterSpec.

    Validated like ``[axis.NAME.controller]`` (same keys, kinds and messages); a ``kind = "model"``
    entry is resolved relative to the file.  Other tables allowed: ``[design]``, ``[meta]``.

    Parameters
    ----------
    path : str or pathlib.Path
        The controller TOML file.

    Returns
    -------
    FilterSpec
        The controller.

    Raises
    ------
    NanoposError
        If the file cannot be read as TOML, has no ``[controller]`` table, has other tables
        than ``controller``, ``design`` and ``meta``, or the controller table is invalid.
    """
    from nanopos.validate import load_toml

    p = Path(path)
    doc = load_toml(p, "controller file")
    if "controller" not in doc:
        raise NanoposError(f"{p}: a controller file needs a [controller] table (kind, domain, gain, num, den, ...)")
    extra = set(doc) - {"controller", "design", "meta"}
    if extra:
        raise NanoposError(f"{p}: unknown table(s) {', '.join(sorted(extra))}; allowed: controller, design, meta")
    return _filter(doc["controller"], p, "controller", base=p.parent)


def with_controller(sysd: System, spec: FilterSpec, axis: str | None = None) -> System:
    """``sysd`` with the feedback controller of ``axis`` (every axis when None) replaced by ``spec``.

    Parameters
    ----------
    sysd : System
        The system.
    spec : FilterSpec
        The new controller (e.g. from :func:`load_controller_file`).
    axis : str or None, optional
        Axis name; None: every axis.

    Returns
    -------
    System
        A new system with the controller replaced.

    Raises
    ------
    NanoposError
        If ``axis`` is not an axis of ``sysd``.
    """
    if axis is not None:
        sysd.axis(axis)
    axes = tuple(replace(a, controller=spec) if axis is None or a.name == axis else a for a in sysd.axes)
    return replace(sysd, axes=axes)
