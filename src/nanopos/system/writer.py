"""Writing a :class:`System` back to annotated TOML (``nanopos init``; what-if snapshots).

Every value is written explicitly (``{ value, unit, source }``), references to bundled
parameter sets resolved, with one comment line per key from the schema, so the file is a
complete, editable starting point for a user's own stage.
"""

from __future__ import annotations

import json

from nanopos.system.schema import SCHEMA, FilterSpec, Section, System


def _s(x: str) -> str:
    return json.dumps(x, ensure_ascii=False)


def _num(v: float) -> str:
    return repr(float(v)) if float(v) != int(v) or abs(v) >= 1e15 else f"{float(v):.1f}"


def _section_lines(title: str, sec: Section, schema: str, annotate: bool) -> list[str]:
    out = [f"[{title}]"]
    for key, spec in SCHEMA[schema].items():
        q = sec.values.get(key)
        if q is None:
            if annotate:
                out.append(f"# {key}: {spec.help} [{spec.unit}] (optional)")
            continue
        if annotate:
            out.append(f"# {spec.help}; {spec.allowed()}")
        note = f", note = {_s(q.note)}" if q.note else ""
        out.append(f"{key} = {{ value = {_num(q.value)}, unit = {_s(q.unit)}, source = {_s(q.source)}{note} }}")
    return out + [""]


def _filter_lines(title: str, f: FilterSpec, annotate: bool) -> list[str]:
    out = [f"[{title}]"]
    if annotate:
        out.append("# kind: tf (factored gain/num/den, highest power first) | zpk | ss | model (file from"
                   " nanopos identify); domain: s | z (z: sampled at the loop rate)")
    out += [f"kind = {_s(f.kind)}", f"domain = {_s(f.domain)}"]
    if f.kind in ("tf", "zpk"):
        out.append(f"gain = {f.gain!r}")
    if f.kind == "tf":
        out.append("num = " + json.dumps([list(x) for x in f.num]))
        out.append("den = " + json.dumps([list(x) for x in f.den]))
    if f.kind == "zpk":
        out += ["zeros = " + json.dumps(list(f.zeros)), "poles = " + json.dumps(list(f.poles))]
    if f.kind == "ss":
        out += [f"{k} = " + json.dumps([list(r) for r in getattr(f, k)]) for k in ("A", "B", "C", "D")]
    if f.kind == "model":
        out += [f"file = {_s(f.file)}", f"name = {_s(f.name)}"]
    if f.to_si != 1.0:
        out.append(f"to_si = {f.to_si!r}   # multiply the printed filter by this for SI units")
    if f.unit:
        out.append(f"unit = {_s(f.unit)}")
    out.append(f"source = {_s(f.source)}")
    return out + [""]


def to_toml(system: System, annotate: bool = True) -> str:
    """The system as TOML text that :func:`nanopos.system.load_system` reads back to an equal system.

    Parameters
    ----------
    system : System
        The system to write.
    annotate : bool, default True
        Add one comment line per key (its meaning and allowed range, from the schema) and
        list the optional keys that are not set.

    Returns
    -------
    str
        The TOML text, ending with a newline; every value written explicitly in SI units as
        ``{ value, unit, source }``.
    """
    lines = [f"# nanopos system description: {system.name}", "# SI units throughout; edit the values, keep the"
             " units.  `nanopos <verb> --system THIS_FILE`.", "",
             "[meta]", f"name = {_s(system.name)}", f"description = {_s(system.description)}",
             "# voltage: the amplifier drives the coil voltage; current: a current loop drives the coil current",
             f"amplifier_mode = {_s(system.amplifier_mode)}", ""]
    for sec in ("loop", "electronics", "limits", "disturbances"):
        lines += _section_lines(sec, getattr(system, sec), sec, annotate)
    for a in system.axes:
        p = f"axis.{a.name}"
        lines += [f"[{p}.actuator]", f"kind = {_s(a.actuator.kind)}   # voice_coil | mma"]
        if a.actuator.design:
            lines.append(f"design = {_s(a.actuator.design)}")
        lines += _section_lines("", a.actuator.values, "actuator", annotate)[1:]
        fl = a.flexure
        lines += [f"[{p}.flexure]", f"kind = {_s(fl.kind)}   # lumped | mechanism"]
        if fl.kind == "mechanism":
            lines += [f"mechanism = {_s(fl.mechanism)}   # mech1 | mech2 | xy | a mechanism .toml file",
                      f"input = {_s(fl.input)}", f"output = {_s(fl.output)}"]
            if fl.thickness is not None:
                lines.append(f"thickness = {fl.thickness!r}")
            lines += _section_lines("", fl.values, "mechanism", annotate)[1:]
        else:
            lines += _section_lines("", fl.values, "flexure", annotate)[1:]
        if a.plant is not None:
            lines += _filter_lines(f"{p}.plant", a.plant, annotate)
        lines += _filter_lines(f"{p}.controller", a.controller, annotate)
        if a.feedforward is not None:
            lines += _filter_lines(f"{p}.feedforward", a.feedforward, annotate)
    return "\n".join(lines).rstrip() + "\n"
