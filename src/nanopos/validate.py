"""Validation at the boundary: numbers, sizes and input files checked before any numerics.

Every check raises :class:`~nanopos.errors.NanoposError` with one line that names the
option, key or file, says what is allowed (with its unit) and shows the value given, e.g.
``--width must be a length in (0, 1] m, got 1e+308``.  The CLI and the public library
entry points share these helpers, so both refuse the same inputs with the same words.

This module sits at the bottom of the layering (it imports only :mod:`nanopos.errors`).
"""

from __future__ import annotations

import math
import os
import stat
from pathlib import Path
from typing import Any

from nanopos.errors import NanoposError

#: Largest input file read per format [bytes].  A CSV is parsed into Python floats (about
#: 50 bytes of memory per byte of text in the worst case); HDF5/MAT datasets are read into
#: memory by the identification reader; TOML descriptions are small by nature.
MAX_FILE_BYTES = {"csv": 512 * 2**20, "hdf5": 4 * 2**30, "mat": 4 * 2**30, "toml": 8 * 2**20}
#: Deepest nesting of tables/arrays accepted in a description (the bundled ones use 4).
MAX_NESTING = 16


def _fmt(value: Any) -> str:
    return f"{value:g}" if isinstance(value, float) else repr(value)


def _as_float(name: str, value: Any, unit: str) -> float:
    if isinstance(value, bool):
        raise NanoposError(f"{name} must be a number{_in(unit)}, got {value!r}")
    try:
        x = float(value)
    except (TypeError, ValueError, OverflowError):
        raise NanoposError(f"{name} must be a number{_in(unit)}, got {value!r}") from None
    return x


def _in(unit: str) -> str:
    return f" [{unit}]" if unit else ""


def finite(name: str, value: Any, unit: str = "") -> float:
    """``value`` as a finite float, or a one-line error naming ``name``.

    Parameters
    ----------
    name : str
        Option or key as the user wrote it (``--width``, ``[learning] gain``).
    value : number
        The value to check.
    unit : str
        SI unit shown in the message (``m``, ``Hz``); empty for a pure number.

    Returns
    -------
    float
    """
    x = _as_float(name, value, unit)
    if not math.isfinite(x):
        raise NanoposError(f"{name} must be a finite number{_in(unit)}, got {_fmt(x)}")
    return x


def in_range(name: str, value: Any, lo: float, hi: float, unit: str = "", *, what: str = "a number",
             lo_open: bool = False, hi_open: bool = False) -> float:
    """``value`` as a finite float within ``lo .. hi``, or a one-line error.

    Parameters
    ----------
    name : str
        Option or key in the message.
    value : number
        The value to check.
    lo, hi : float
        Allowed range (``-inf``/``inf`` for none on that side).
    unit : str
        SI unit in the message.
    what : str
        Noun for the value (``a length``, ``a frequency``).
    lo_open, hi_open : bool
        Exclude the lower / upper end.

    Returns
    -------
    float
    """
    x = _as_float(name, value, unit)
    ok = math.isfinite(x) and (x > lo if lo_open else x >= lo) and (x < hi if hi_open else x <= hi)
    if not ok:
        raise NanoposError(f"{name} must be {what} {_range_text(lo, hi, unit, lo_open, hi_open)}, got {_fmt(x)}")
    return x


def _range_text(lo: float, hi: float, unit: str, lo_open: bool, hi_open: bool) -> str:
    """``in (0, 1] m``, ``> 0 Hz (finite)``, ``<= 5 V (finite)``."""
    u = f" {unit}" if unit else ""
    if math.isinf(lo) and math.isinf(hi):
        return f"(finite{', in ' + unit if unit else ''})"
    if math.isinf(hi):
        return f"{'>' if lo_open else '>='} {lo:g}{u} (finite)"
    if math.isinf(lo):
        return f"{'<' if hi_open else '<='} {hi:g}{u} (finite)"
    return f"in {'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}{u}"


def positive(name: str, value: Any, unit: str = "", hi: float = math.inf, what: str = "a number") -> float:
    """A finite value in ``(0, hi]`` (see :func:`in_range`).

    Parameters
    ----------
    name : str
        Option or key in the message.
    value : number
        The value to check.
    unit : str
        SI unit in the message; empty for a pure number.
    hi : float, default inf
        Inclusive upper bound (``inf`` for none).
    what : str
        Noun for the value (``a length``, ``a frequency``).

    Returns
    -------
    float
    """
    return in_range(name, value, 0.0, hi, unit, what=what, lo_open=True)


def integer(name: str, value: Any, lo: int, hi: int, what: str = "an integer") -> int:
    """``value`` as an int within ``lo .. hi`` (inclusive), or a one-line error.

    Parameters
    ----------
    name : str
        Option or key in the message.
    value : int
        The value to check (bool refused).
    lo, hi : int
        Inclusive bounds.
    what : str
        Noun for the value (``a number of grid points``).

    Returns
    -------
    int
    """
    if isinstance(value, bool) or not isinstance(value, int) and not hasattr(value, "__index__"):
        raise NanoposError(f"{name} must be {what} in {lo}..{hi}, got {value!r}")
    v = int(value)
    if not lo <= v <= hi:
        shown = str(v) if len(str(v)) <= 24 else f"{str(v)[:6]}... ({len(str(v))} digits)"
        raise NanoposError(f"{name} must be {what} in {lo}..{hi}, got {shown}")
    return v


def regular_file(path: str | Path, what: str = "input file", max_bytes: int | None = None) -> Path:
    """Refuse, before opening it, anything but an existing regular file of at most ``max_bytes``.

    A FIFO, socket or device would block or never end; a folder is not a file.

    Parameters
    ----------
    path : str or Path
        The file named by the user.
    what : str
        What the file is for (``ILC config``), shown in the message.
    max_bytes : int, optional
        Size cap [bytes] (see :data:`MAX_FILE_BYTES`); None for no cap.

    Returns
    -------
    Path
    """
    p = Path(path)
    try:
        st = os.stat(p)
    except FileNotFoundError:
        raise NanoposError(f"{p}: no such file (expected a {what})") from None
    except OSError as exc:
        raise NanoposError(f"{p}: cannot read the {what} ({exc.strerror or exc})") from None
    if stat.S_ISDIR(st.st_mode):
        raise NanoposError(f"{p} is a folder, not a {what}")
    if not stat.S_ISREG(st.st_mode):
        kind = ("a FIFO (named pipe)" if stat.S_ISFIFO(st.st_mode) else "a socket" if stat.S_ISSOCK(st.st_mode)
                else "a device" if stat.S_ISCHR(st.st_mode) or stat.S_ISBLK(st.st_mode) else "not a regular file")
        raise NanoposError(f"{p} is {kind}; the {what} must be a regular file")
    if max_bytes is not None and st.st_size > max_bytes:
        raise NanoposError(f"{p}: {st.st_size / 2**20:.1f} MiB is larger than the {max_bytes / 2**20:g} MiB "
                           f"accepted for a {what}")
    return p


def nesting(obj: Any, where: str, limit: int = MAX_NESTING) -> None:
    """Refuse tables/arrays nested deeper than ``limit`` (checked without recursion).

    Parameters
    ----------
    obj : dict, list or scalar
        Parsed description (e.g. from TOML).
    where : str
        What it is, for the message.
    limit : int
        Deepest nesting allowed.
    """
    stack = [(obj, 0)]
    while stack:
        o, d = stack.pop()
        if d > limit:
            raise NanoposError(f"{where}: tables/arrays nested more than {limit} deep; a description needs far less")
        if isinstance(o, dict):
            stack.extend((v, d + 1) for v in o.values())
        elif isinstance(o, (list, tuple)):
            stack.extend((v, d + 1) for v in o)


def load_toml(path: str | Path, what: str = "TOML file") -> dict:
    """Parse a TOML file safely: regular file, size cap, UTF-8, nesting bound; one-line errors.

    Parameters
    ----------
    path : str or Path
        The file.
    what : str
        What it is (``mechanism file``), for the messages.

    Returns
    -------
    dict
    """
    import tomllib

    p = regular_file(path, what, MAX_FILE_BYTES["toml"])
    try:
        with p.open("rb") as fh:
            data = tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise NanoposError(f"{p}: not valid TOML ({exc})") from None
    except UnicodeDecodeError:
        raise NanoposError(f"{p}: not valid TOML (the file is not UTF-8 text)") from None
    except RecursionError:
        raise NanoposError(f"{p}: tables/arrays nested too deeply to parse; a {what} needs only a few levels") from None
    except OSError as exc:
        raise NanoposError(f"{p}: cannot read the {what} ({exc.strerror or exc})") from None
    nesting(data, str(p))
    return data
