"""Loading parameter sets from ``params/data/*.toml``.

File layout (one file per parameter set)::

    [meta]
    name = "single_axis"
    description = "..."

    [param.coil_resistance]          # scalar parameter, SI value
    value = 44.3
    unit = "ohm"
    source = "Table 2.1"
    note = "optional remark"

    [tf.P]                           # a transfer function as printed
    source = "Eq. (3.1)"
    input = "amplifier command"      # what the printed TF maps from / to
    input_unit = "V"
    output = "stage position"
    output_unit = "um"
    gain = 1.28e10
    num = [[1, 5.63, 3.34e5]]        # factors, highest power first
    den = [[1, 333.1], [1, 150.50, 3.31e4], [1, 12.43, 3.87e5]]
    to_si = 1e-6                     # multiply the printed TF by this to get SI units
    si_unit = "m/V"
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from nanopos.errors import NanoposError

_DATA_PACKAGE = "nanopos.params.data"


@dataclass(frozen=True)
class Parameter:
    """One scalar parameter: SI value, unit and provenance.

    Attributes
    ----------
    name : str
        Key of the parameter in its set (the ``[param.NAME]`` table).
    value : float
        The value, in SI units.
    unit : str
        Unit of ``value`` as written in the file (e.g. ``"ohm"``).
    source : str
        Provenance: table, equation or section of the thesis, or a stated assumption
        (``"user override"`` for a value set by :meth:`ParameterSet.with_values`).
    note : str
        Optional remark; empty if none.
    """

    name: str
    value: float
    unit: str
    source: str
    note: str = ""


@dataclass(frozen=True)
class TransferFunctionSpec:
    """A transfer function as printed in the thesis, with its units and provenance.

    Attributes
    ----------
    name : str
        Key of the transfer function in its set (the ``[tf.NAME]`` table).
    source : str
        Provenance (equation of the thesis, e.g. ``"Eq. (3.1)"``).
    gain : float
        Leading gain of the printed factored form, in the printed units.
    num, den : tuple of tuple of float
        Numerator / denominator factors as printed, each a tuple of polynomial coefficients
        (highest power first); the transfer function is ``gain * prod(num) / prod(den)``.
    input, output : str
        What the printed transfer function maps from / to (e.g. ``"amplifier command"``).
    input_unit, output_unit : str
        Printed units of the input / output (e.g. ``"V"``, ``"um"``).
    to_si : float
        Factor that converts the printed transfer function to SI units (default 1.0).
    si_unit : str
        Unit of the SI transfer function (e.g. ``"m/V"``).
    note : str
        Optional remark; empty if none.
    """

    name: str
    source: str
    gain: float
    num: tuple[tuple[float, ...], ...]
    den: tuple[tuple[float, ...], ...]
    input: str = ""
    input_unit: str = ""
    output: str = ""
    output_unit: str = ""
    to_si: float = 1.0
    si_unit: str = ""
    note: str = ""

    def polynomials(self) -> tuple[np.ndarray, np.ndarray]:
        """Numerator and denominator coefficients (highest power first), printed units."""
        num = np.array([self.gain], dtype=float)
        for f in self.num:
            num = np.polymul(num, np.asarray(f, dtype=float))
        den = np.array([1.0])
        for f in self.den:
            den = np.polymul(den, np.asarray(f, dtype=float))
        return num, den

    def as_tf(self, si: bool = True):
        """The transfer function as a :class:`control.TransferFunction`.

        ``si=True`` (default) scales it by ``to_si`` so that it maps SI input to SI output;
        ``si=False`` returns it exactly as printed (e.g. volt to micrometre).
        """
        import control

        num, den = self.polynomials()
        if si:
            num = num * self.to_si
        return control.tf(num, den)

    def as_ss(self, si: bool = True):
        """The transfer function as a well-conditioned :class:`control.StateSpace`.

        Built as a cascade of the printed first/second-order factors (each numerator factor
        paired with a denominator factor of at least its order), not from the expanded
        polynomials: for Eq. (5.2) (11th order, coefficients up to 1e30) a companion-form
        realisation is too ill-conditioned to sample at 10 kHz.
        """
        import control

        gain = self.gain * (self.to_si if si else 1.0)
        dens = sorted(self.den, key=len, reverse=True)
        used = [False] * len(dens)
        sections = []
        for nf in sorted(self.num, key=len, reverse=True):
            for j, df in enumerate(dens):
                if not used[j] and len(df) >= len(nf):
                    used[j] = True
                    sections.append((nf, df))
                    break
            else:
                raise ValueError(f"transfer function '{self.name}' is improper; cannot build a state space")
        sections += [((1.0,), df) for j, df in enumerate(dens) if not used[j]]
        sys = control.ss([], [], [], [[gain]])
        for nf, df in sections:
            sys = control.ss(control.tf(list(nf), list(df))) * sys
        return sys


@dataclass
class ParameterSet:
    """A named set of parameters and transfer functions loaded from one TOML file.

    Attributes
    ----------
    name : str
        Name of the set (``[meta] name``, else the file's name).
    description : str
        ``[meta] description``; empty if none.
    params : dict of str to Parameter
        The scalar parameters by key.
    tfs : dict of str to TransferFunctionSpec
        The transfer functions by key.
    raw : dict
        The whole parsed TOML document (for sections other than ``param``/``tf``).
    """

    name: str
    description: str
    params: dict[str, Parameter] = field(default_factory=dict)
    tfs: dict[str, TransferFunctionSpec] = field(default_factory=dict)
    raw: dict[str, Any] = field(default_factory=dict)

    def __getitem__(self, key: str) -> Parameter:
        try:
            return self.params[key]
        except KeyError:
            known = ", ".join(sorted(self.params)) or "(none)"
            raise NanoposError(
                f"parameter set '{self.name}' has no parameter '{key}'; known: {known}"
            ) from None

    def value(self, key: str) -> float:
        """SI value of parameter ``key``."""
        return self[key].value

    def tf(self, key: str) -> TransferFunctionSpec:
        try:
            return self.tfs[key]
        except KeyError:
            known = ", ".join(sorted(self.tfs)) or "(none)"
            raise NanoposError(
                f"parameter set '{self.name}' has no transfer function '{key}'; known: {known}"
            ) from None

    def section(self, key: str) -> dict[str, Any]:
        """A raw TOML table other than ``param``/``tf`` (e.g. a mechanism description)."""
        if key not in self.raw:
            raise NanoposError(f"parameter set '{self.name}' has no section '{key}'")
        return self.raw[key]

    def with_values(self, **overrides: float) -> "ParameterSet":
        """A copy with some scalar values replaced (provenance marked as overridden)."""
        new = dict(self.params)
        for k, v in overrides.items():
            p = self[k]
            if not math.isfinite(float(v)):
                raise NanoposError(f"parameter '{k}' must be a finite number, got {v!r}")
            new[k] = Parameter(k, float(v), p.unit, "user override", f"thesis value {p.value} ({p.source})")
        return ParameterSet(self.name, self.description, new, dict(self.tfs), dict(self.raw))


def _parse(name: str, data: dict[str, Any]) -> ParameterSet:
    meta = data.get("meta", {})
    ps = ParameterSet(meta.get("name", name), meta.get("description", ""), raw=data)
    for key, entry in data.get("param", {}).items():
        if "value" not in entry or "unit" not in entry or "source" not in entry:
            raise NanoposError(f"parameter '{key}' in set '{name}' needs value, unit and source")
        ps.params[key] = Parameter(
            key, float(entry["value"]), entry["unit"], entry["source"], entry.get("note", "")
        )
    for key, entry in data.get("tf", {}).items():
        ps.tfs[key] = TransferFunctionSpec(
            name=key,
            source=entry["source"],
            gain=float(entry["gain"]),
            num=tuple(tuple(float(c) for c in f) for f in entry.get("num", [])),
            den=tuple(tuple(float(c) for c in f) for f in entry.get("den", [])),
            input=entry.get("input", ""),
            input_unit=entry.get("input_unit", ""),
            output=entry.get("output", ""),
            output_unit=entry.get("output_unit", ""),
            to_si=float(entry.get("to_si", 1.0)),
            si_unit=entry.get("si_unit", ""),
            note=entry.get("note", ""),
        )
    return ps


def available() -> list[str]:
    """Names of the bundled parameter sets."""
    files = resources.files(_DATA_PACKAGE)
    return sorted(p.name[:-5] for p in files.iterdir() if p.name.endswith(".toml"))


def load(name_or_path: str | Path) -> ParameterSet:
    """Load a bundled parameter set by name, or a user's TOML file by path."""
    p = Path(name_or_path)
    if p.suffix == ".toml" and p.exists():
        with p.open("rb") as fh:
            try:
                return _parse(p.stem, tomllib.load(fh))
            except tomllib.TOMLDecodeError as exc:
                raise NanoposError(f"{p}: not valid TOML ({exc})") from None
    name = str(name_or_path)
    res = resources.files(_DATA_PACKAGE) / f"{name}.toml"
    if not res.is_file():
        raise NanoposError(
            f"unknown parameter set '{name}'; bundled sets: {', '.join(available())}"
        )
    with res.open("rb") as fh:
        return _parse(name, tomllib.load(fh))


def load_model_tf(path: str | Path, name: str = "fit"):
    """The SI transfer function ``[tf.NAME]`` of a model TOML file (as written by ``nanopos identify``).

    Refuses a missing or non-regular file, invalid TOML, a missing table and non-finite or
    improper models with a one-line :class:`NanoposError`.

    Parameters
    ----------
    path : str or Path
        The model file; must be an existing ``.toml`` file.
    name : str, default "fit"
        Name of the ``[tf.NAME]`` table to read.

    Returns
    -------
    control.TransferFunction
        The transfer function scaled to SI units (``to_si`` applied).

    Raises
    ------
    NanoposError
        If the file, the table or the model is missing, malformed, non-finite or improper.
    """
    p = Path(path)
    if p.suffix != ".toml" or not p.is_file():
        raise NanoposError(f"{p}: model file must be an existing .toml file (as written by nanopos identify)")
    try:
        spec = load(p).tf(name)
        tf = spec.as_tf(True)
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        if isinstance(exc, NanoposError):
            raise
        raise NanoposError(f"{p}: malformed model [tf.{name}] ({type(exc).__name__}: {exc})") from None
    num, den = (np.asarray(v[0][0], float) for v in (tf.num, tf.den))
    if not (np.all(np.isfinite(num)) and np.all(np.isfinite(den)) and np.any(den != 0)):
        raise NanoposError(f"{p}: [tf.{name}] needs finite coefficients and a non-zero denominator")
    if np.trim_zeros(num, "f").size > np.trim_zeros(den, "f").size:
        raise NanoposError(f"{p}: [tf.{name}] has more zeros than poles (improper)")
    return tf


def model_delay_s(path: str | Path) -> float:
    """The fitted pure delay [s] of a model TOML file (``[identify] delay_s``; 0 when absent).

    :func:`load_model_tf` returns the rational part only; this is the delay the fit found beside
    it (the hold's half sample, any computation delay the recording went through and the
    amplifier/transport lag, docs/identify.md).

    Parameters
    ----------
    path : str or Path
        The model file (as written by ``nanopos identify``).

    Returns
    -------
    float
        The delay [s], >= 0.

    Raises
    ------
    NanoposError
        If the file is unreadable or ``delay_s`` is not a finite, non-negative number.
    """
    from nanopos.validate import load_toml

    ident = load_toml(Path(path), "model file").get("identify", {})
    d = ident.get("delay_s", 0.0) if isinstance(ident, dict) else 0.0
    if isinstance(d, bool) or not isinstance(d, (int, float)) or not math.isfinite(d) or d < 0:
        raise NanoposError(f"{path}: [identify] delay_s must be a non-negative number of seconds, got {d!r}")
    return float(d)
