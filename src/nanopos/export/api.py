"""``export_c``: write the C99 header and source of a controller (see docs/export.md)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from nanopos.errors import NanoposError, require
from nanopos.fileio import read_csv_table
from nanopos.export import ccode, numerics
from nanopos.export.realise import Realisation, Source, load_sources, realise

ANTI_WINDUP = ("clamp", "none")
#: Longest ILC table accepted [samples] (10 s at 10 kHz in about 0.4 MB of doubles).
MAX_ILC = 10_000_000


@dataclass
class Exported:
    """What :func:`export_c` wrote: the files, the realisation and its numerics report.

    Attributes
    ----------
    header : Path
        The written ``NAME.h``.
    source : Path
        The written ``NAME.c``.
    name : str
        C identifier prefix and file stem.
    realisation : Realisation
        The exported discrete realisation.
    numerics : dict
        The rounding report of :func:`nanopos.export.numerics.check` (JSON-ready).
    """

    header: Path
    source: Path
    name: str
    realisation: Realisation
    numerics: dict


def _options(in_scale: float, out_scale: float, saturation, anti_windup: str) -> dict:
    for what, v in (("input scale (m per input unit)", in_scale), ("output scale (units per V)", out_scale)):
        require(isinstance(v, (int, float)) and math.isfinite(v) and v != 0,
                f"{what} must be a finite non-zero number, got {v!r}")
    require(anti_windup in ANTI_WINDUP, f"anti_windup must be one of {', '.join(ANTI_WINDUP)}, got {anti_windup!r}")
    sat = None
    if saturation is not None:
        lo, hi = (-abs(float(saturation)), abs(float(saturation))) if np.isscalar(saturation) else \
            tuple(float(v) for v in saturation)
        require(math.isfinite(lo) and math.isfinite(hi) and lo < hi,
                f"saturation must be a positive limit [V] or a pair lo < hi [V], got {saturation!r}")
        sat = (lo, hi)
    return {"in_scale": float(in_scale), "out_scale": float(out_scale), "saturation": sat,
            "anti_windup": anti_windup}


def _ilc(table, in_scale: float):
    if table is None:
        return None
    t = np.asarray(table, float).ravel()
    require(0 < t.size <= MAX_ILC, f"the ILC table needs 1..{MAX_ILC} samples, got {t.size}")
    require(bool(np.all(np.isfinite(t))), "the ILC table contains NaN or infinite values")
    return t / in_scale


def export_c(controller, out_dir, name: str = "nanopos_ctrl", fs_hz: float | None = None, *,
             precision: str = "double", form: str = "sos", in_scale: float = 1.0, out_scale: float = 1.0,
             saturation=None, anti_windup: str = "clamp", ilc_table=None, max_shift: float = numerics.MAX_SHIFT,
             overwrite: bool = False) -> Exported:
    """Write ``NAME.h`` and ``NAME.c`` for one controller, after checking its rounded realisation.

    Parameters
    ----------
    controller : Source, Realisation, str or Path
        A :class:`~nanopos.export.realise.Source` / realisation, or a system name/file, controller
        file or model file with a single controller (see :func:`load_sources`).
    out_dir : path
        Folder for the two files (created if missing).
    name : str
        C identifier prefix and file stem.
    fs_hz : float, optional
        Loop rate [Hz] for controller/model files (a system gives its own).
    precision : {"double", "single"}
        Arithmetic and coefficient type of the generated code.
    form : {"sos", "ss"}
        Second-order sections (default) or the twin's state space.
    in_scale : float
        Metres per input unit (e.g. the encoder's 5e-9 m/count); 1: the input is in metres.
    out_scale : float
        Output units per volt (e.g. DAC codes per volt); 1: the output is in volts.
    saturation : float or (float, float), optional
        Command limit [V] (symmetric) or (lo, hi) [V]; none by default.
    anti_windup : {"clamp", "none"}
        With saturation: hold the states while clipped and pushed outwards (clamping), or nothing.
    ilc_table : array_like, optional
        Learned ILC input [m], one period at fs_hz; played back by ``NAME_ilc_next``.
    max_shift : float
        Largest accepted relative pole move after rounding (see :mod:`nanopos.export.numerics`).
    overwrite : bool
        Replace existing files (else refuse).

    Returns
    -------
    Exported
        The two written paths, the realisation and its numerics report.

    Raises
    ------
    NanoposError
        If an option is invalid, the source holds more than one controller, the rounded
        realisation is refused (:func:`nanopos.export.numerics.check`) or a file exists and
        ``overwrite`` is not set.
    """
    from nanopos.fileio import check_writable, write_text_atomic

    require(bool(ccode.NAME_RE.match(name)), f"name must be a C identifier (letters, digits, _), got {name!r}")
    require(form in ("sos", "ss"), f"form must be 'sos' or 'ss' (the direct form is refused at 10 kHz), got {form!r}")
    numerics._dtype(precision)
    real = _realisation(controller, form, fs_hz)
    opts = _options(in_scale, out_scale, saturation, anti_windup)
    ilc = _ilc(ilc_table, opts["in_scale"])
    rep = numerics.check(real, precision, max_shift)
    out = Path(out_dir)
    require(not out.exists() or out.is_dir(), f"{out} exists and is not a folder")
    h, c = out / f"{name}.h", out / f"{name}.c"
    for p in (h, c):
        check_writable(p, overwrite)
    out.mkdir(parents=True, exist_ok=True)
    n_ilc = 0 if ilc is None else ilc.size
    write_text_atomic(h, ccode._header(name, real, precision, opts, n_ilc), overwrite=overwrite)
    write_text_atomic(c, ccode._source(name, real, precision, opts, ilc), overwrite=overwrite)
    return Exported(h, c, name, real, rep)


def _realisation(controller, form: str, fs_hz) -> Realisation:
    if isinstance(controller, Realisation):
        require(controller.form == form, f"the realisation is of form {controller.form!r}, not {form!r}")
        return controller
    if isinstance(controller, Source):
        return realise(controller, form)
    srcs = load_sources(controller, None, fs_hz)
    if len(srcs) != 1:
        raise NanoposError(f"{controller} holds {len(srcs)} controllers; pick one axis (load_sources(..., axis))")
    return realise(srcs[0], form)


def read_ilc_csv(path, fs_hz: float | None = None) -> np.ndarray:
    """The ILC input [m] of a CSV as ``nanopos ilc update`` writes it (``t_s,u_m``) or one column.

    A ``# fs_hz = F`` comment, when present, must match ``fs_hz``.

    Parameters
    ----------
    path : str or Path
        The CSV file (:func:`nanopos.fileio.read_csv_table`): a ``t_s,u_m`` table with a header
        row (the ``u_m`` column is read) or a single column of values in m, with or without a
        header; ``#`` lines are comments.
    fs_hz : float, optional
        Loop rate [Hz] of the controller; checked against the file's ``# fs_hz`` comment when both
        are given.

    Returns
    -------
    ndarray, shape (N,)
        The ILC input in m.

    Raises
    ------
    NanoposError
        If the file is missing, a line is not numeric, a table of several columns has no
        ``u_m`` column, the table is empty, too long (:data:`MAX_ILC`) or not finite, or the rates
        do not match.
    """
    p = Path(path)
    require(p.is_file(), f"{p}: no such ILC table file")
    table = read_csv_table(p, header_optional=True)
    names = list(table.columns)
    if "u_m" in table.columns:
        u = table.columns["u_m"]
    else:
        require(len(names) == 1, f"{p}: no 'u_m' column (found: {', '.join(table.header or names)}); the ILC table is a "
                                 "t_s,u_m CSV as `nanopos ilc update` writes it, or one column of values [m]")
        u = table.columns[names[0]]
    file_fs = table.number("fs_hz")
    if file_fs is not None and fs_hz is not None:
        require(abs(file_fs - fs_hz) <= 1e-9 * fs_hz,
                f"{p}: the ILC table was learned at {file_fs:g} Hz, the controller runs at {fs_hz:g} Hz")
    return _ilc(u, 1.0)
