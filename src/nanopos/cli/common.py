"""Small helpers shared by the CLI verbs: JSON output, one-line errors, key=value parsing."""

from __future__ import annotations

import json
import math
import sys
from typing import Any

import numpy as np
import typer

from nanopos.errors import ActuatorLimitError, NanoposError
from nanopos.fileio import json_safe as _json_safe


def _default(o: Any):
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, complex):
        return {"re": o.real, "im": o.imag}
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def emit_json(obj: Any) -> None:
    """Print ``obj`` as JSON on stdout (numpy scalars/arrays converted).

    JSON has no NaN or infinity: a non-finite number (an infinite DC gain of a model with a
    pole at s = 0, a snap-in margin with no negative stiffness, ...) is written as ``null``,
    so the output is always valid JSON.
    """
    typer.echo(json.dumps(_json_safe(obj), indent=2, default=_default, allow_nan=False))


def with_unit_keys(obj: Any, units: dict[str, str]) -> Any:
    """``obj`` with each dict key found in ``units`` renamed ``key_<unit>`` (recursively; lists
    of dicts too).  ``units`` maps a key to its unit suffix (``"hz"``, ``"n_per_a"``); a key
    mapped to "" (dimensionless) or absent keeps its name."""
    if isinstance(obj, dict):
        return {(f"{k}_{units[k]}" if units.get(k) else k): with_unit_keys(v, units) for k, v in obj.items()}
    if isinstance(obj, list):
        return [with_unit_keys(v, units) for v in obj]
    return obj


def fail(message: str, code: int = 2) -> None:
    """Print ``nanopos: error: message`` on stderr and exit with ``code``."""
    typer.echo(f"nanopos: error: {message}", err=True)
    raise typer.Exit(code)


def parse_assignments(items: list[str] | None, what: str = "KEY=VALUE") -> dict[str, float]:
    """Parse ``["m2=10", "m4=-5"]`` into ``{"m2": 10.0, "m4": -5.0}`` with clear errors."""
    out: dict[str, float] = {}
    for item in items or []:
        if "=" not in item:
            raise NanoposError(f"expected {what}, got '{item}'")
        k, v = item.split("=", 1)
        try:
            val = float(v)
        except ValueError:
            raise NanoposError(f"value of '{k}' must be a number, got '{v}'") from None
        if not math.isfinite(val):
            raise NanoposError(f"value of '{k}' must be finite, got '{v}'")
        out[k.strip()] = val
    return out


def is_tty() -> bool:
    return sys.stderr.isatty()


SYSTEM_HELP = "System description TOML (from `nanopos init`) or a bundled name: single-axis, xy."
SET_HELP = "What-if: KEY=VALUE in SI units, e.g. axis.x.flexure.stiffness=4e3 (repeatable)."


CONTROLLER_HELP = "Controller file (from `nanopos control shape`) replacing the system's feedback controller."


def load_cli_system(system: str | None, sets: list[str] | None, default: str, controller=None):
    """The system named on the command line (``--system``) with ``--set`` overrides applied and,
    with ``--controller FILE``, its feedback controller (every axis) replaced."""
    from nanopos.system import load_controller_file, load_system, with_controller
    from nanopos.system.loader import check_controller_rate

    overrides = parse_assignments(sets, "KEY=VALUE (e.g. axis.x.flexure.stiffness=4e3)")
    s = load_system(system if system else default, overrides)
    if controller is None:
        return s
    spec = load_controller_file(controller)
    check_controller_rate(controller, spec, s.rate_hz)
    return with_controller(s, spec)


def is_bundled(system: str | None) -> bool:
    """True for no ``--system`` or a bundled thesis name (those run on the thesis twins)."""
    from nanopos.system import BUNDLED

    return system is None or str(system).replace("_", "-") in BUNDLED


#: What a command line user can do when a run on the twin exceeds an actuator limit, by command
#: (the longest matching prefix of the command words wins).  The library's hint names the Python
#: argument ``on_limit``, which no command has under that name.
LIMIT_HINTS: dict[tuple[str, ...], str] = {
    ("identify",): "lower --u-max [V] or --bound-um [um] of the chirp",
    ("ilc", "run"): "give a smaller --amplitude-mm, or --diameter-mm for a circle",
    ("simulate",): "reduce --amplitude, --size or --diameter, or pass --on-limit warn to simulate anyway",
}


def command_words(argv: list[str]) -> tuple[str, ...]:
    """The verb words of a command line: the arguments before the first option, e.g.
    ``("ilc", "run")`` for ``ilc run --system f.toml``.

    Parameters
    ----------
    argv : list of str
        The arguments after the program name.

    Returns
    -------
    tuple of str
        The leading arguments that do not start with ``-``.
    """
    words = []
    for a in argv:
        if a.startswith("-"):
            break
        words.append(a)
    return tuple(words)


def cli_limit_message(exc: ActuatorLimitError, words: tuple[str, ...]) -> str:
    """The one-line message of an actuator-limit error on the command line.

    Parameters
    ----------
    exc : ActuatorLimitError
        The error (its hint may name the Python argument ``on_limit``).
    words : tuple of str
        The command's verb words (:func:`command_words`).

    Returns
    -------
    str
        ``<what was exceeded> (<what to do with this command's options>)``.
    """
    best = max((k for k in LIMIT_HINTS if words[:len(k)] == k), key=len, default=None)
    hint = LIMIT_HINTS[best] if best is not None else "reduce the amplitude of the experiment"
    return str(exc.with_hint(hint))
