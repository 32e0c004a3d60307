"""The one place where the bundled thesis parameter sets are resolved as defaults.

Physics, plant and simulation functions take their parameters as arguments
(``ps: ParameterSet | None = None``); when the caller passes nothing they fall back to the
thesis' bundled set through :func:`bundled` — never through a file read of their own.
The sets are parsed once per process and shared; :class:`ParameterSet` users must not
mutate them (use :meth:`ParameterSet.with_values` for a what-if copy).
"""

from __future__ import annotations

from functools import lru_cache

from nanopos.params.core import ParameterSet, load


@lru_cache(maxsize=None)
def _cached(name: str) -> ParameterSet:
    return load(name)


def bundled(name: str) -> ParameterSet:
    """The bundled thesis parameter set ``name`` (e.g. ``"driver"``, ``"mma"``), parsed once."""
    return _cached(str(name))


def resolve(ps: ParameterSet | None, name: str) -> ParameterSet:
    """``ps`` if given, else the bundled thesis set ``name`` (the default of every model).

    Parameters
    ----------
    ps : ParameterSet or None
        The caller's parameter set; None selects the bundled one.
    name : str
        Name of the bundled thesis set (e.g. ``"driver"``, ``"mma"``), used when ``ps`` is None.

    Returns
    -------
    ParameterSet
        ``ps``, or the shared bundled set ``name`` (which must not be mutated).
    """
    return ps if ps is not None else bundled(name)
