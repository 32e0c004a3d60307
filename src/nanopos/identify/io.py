"""Reading recorded identification data and writing/reading fitted models.

Recorded data (from a real rig or the twin) is read from CSV, HDF5 or MATLAB ``.mat``
files holding an input column (e.g. amplifier command [V]), an output column (position
[m]), optionally a reference column (closed-loop three-point method) and a sample rate:

* CSV (:func:`nanopos.fileio.read_csv_table`, the reader the ILC logs share): a header row of
  distinct column names (comma separated); comment lines starting with ``#`` may carry
  ``# fs = 10000`` (or ``# fs_hz = ...``); a ``t`` column [s] may give the rate instead;
* HDF5: one 1-D dataset per signal (paths like ``run1/u`` allowed); the rate as a
  dataset or a root/parent attribute named ``fs`` or ``sample_rate``;
* MAT: one variable per signal; ``fs`` as a variable (v7.3 files are read as HDF5).

Every malformed file raises :class:`~nanopos.errors.NanoposError` with one line naming the
problem.  Fitted models are written as a nanopos parameter TOML (``[tf.<name>]`` with
gain and numerator/denominator factors, the format of ``nanopos.params``) so that
``nanopos.params.load(path).tf(name).as_tf()`` reads them back; files are written
atomically and never overwritten without ``overwrite=True``.
"""

from __future__ import annotations

import io as _io
import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from nanopos.fileio import read_csv_table, read_hdf5_numeric, write_bytes_atomic
from nanopos.errors import NanoposError
from nanopos.validate import MAX_FILE_BYTES, load_toml, regular_file

FS_NAMES = ("fs", "fs_hz", "sample_rate", "Fs", "samplerate")
#: Largest magnitude of a recorded sample accepted (the spectra square and sum them).
MAX_ABS_SAMPLE = 1e100
_FORMAT = {".csv": "csv", ".txt": "csv", ".h5": "hdf5", ".hdf5": "hdf5", ".hdf": "hdf5", ".mat": "mat"}


@dataclass(frozen=True)
class Recording:
    """An identification record: input u, output y (and reference r), sampled at fs [Hz].

    Attributes
    ----------
    u : ndarray, shape (N,)
        The input (e.g. amplifier command [V]).
    y : ndarray, shape (N,)
        The output (e.g. position [m]).
    fs : float
        Sample rate [Hz].
    r : ndarray, shape (N,), or None
        The reference (closed-loop three-point method), if recorded.
    source : str
        The file read.
    period_samples : int or None
        Samples per period of a periodic excitation, where the file records it.
    """

    u: np.ndarray
    y: np.ndarray
    fs: float
    r: np.ndarray | None = None
    source: str = ""
    #: samples per period of a periodic excitation, where the file records it (a CSV ``# period_samples = N``
    #: line as ``nanopos identify excite`` writes, or an HDF5 attribute ``period_samples``); else None
    period_samples: int | None = None

    @property
    def n(self) -> int:
        return int(self.u.shape[0])

    @property
    def duration_s(self) -> float:
        return self.n / self.fs


# --------------------------------------------------------------------------- readers


def _read_csv(path: Path) -> tuple[dict[str, np.ndarray], dict[str, float]]:
    """Columns and numeric ``# key = value`` metadata of a CSV record (:func:`nanopos.fileio.read_csv_table`).

    ``# period_samples = N`` must be a number; a sample-rate comment (``# fs = ...`` or another of
    :data:`FS_NAMES`, case ignored) that is not a number is kept as text and refused only where the
    rate is taken from the file (no ``fs`` given); other comment lines are kept where they hold a number.
    """
    table = read_csv_table(path)
    meta: dict[str, float | str] = {}
    for key, value in table.meta.items():
        try:
            meta[key] = float(value)
        except ValueError:
            if key in FS_NAMES:                 # refused only where the rate is taken from the file
                meta[key] = value
            elif key == "period_samples":
                table.number(key)               # raises: the period must be a number
    return table.columns, meta


def _attr_rate(path: Path, key: str, v) -> float:
    """An HDF5 sample-rate attribute [Hz] as a float, or a one-line error naming it."""
    a = np.asarray(v)
    if a.dtype.kind not in "fiu":
        raise NanoposError(f"{path}: attribute '{key}' must be a sample rate in Hz, got {v!r}")
    return float(a.ravel()[0])


def _read_hdf5(path: Path) -> tuple[dict[str, np.ndarray], dict[str, float]]:
    """Numeric datasets and sample-rate attributes of an HDF5 (or MATLAB v7.3) file."""
    cols, raw = read_hdf5_numeric(path, FS_NAMES + ("period_samples",))
    return cols, {k: _attr_rate(path, k, v) for k, v in raw.items()}


def _read_mat(path: Path) -> tuple[dict[str, np.ndarray], dict[str, float]]:
    from scipy import io as sio

    try:
        raw = sio.loadmat(str(path), squeeze_me=True)
    except NotImplementedError:  # MATLAB v7.3 = HDF5
        return _read_hdf5(path)
    except Exception as exc:
        raise NanoposError(f"{path}: not a readable MAT file ({type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''})") from None
    cols = {}
    for k, v in raw.items():
        if k.startswith("__"):
            continue
        a = np.asarray(v)
        if a.dtype.kind in "fiu":
            cols[k] = a.astype(float)
    return cols, {}


def _column(cols: dict[str, np.ndarray], name: str, path: Path, what: str) -> np.ndarray:
    if name not in cols:
        known = ", ".join(sorted(k for k in cols if "/" not in k)[:20]) or "(none)"
        raise NanoposError(f"{path}: no {what} column '{name}'; available: {known}")
    a = np.squeeze(np.asarray(cols[name], dtype=float))
    if a.ndim != 1:
        raise NanoposError(f"{path}: {what} '{name}' must be one-dimensional, has shape {a.shape}")
    if not np.all(np.isfinite(a)):
        bad = int(np.argmax(~np.isfinite(a)))
        raise NanoposError(f"{path}: {what} '{name}' holds NaN/inf (first at sample {bad})")
    if a.size and float(np.max(np.abs(a))) > MAX_ABS_SAMPLE:
        raise NanoposError(f"{path}: {what} '{name}' holds values up to {float(np.max(np.abs(a))):.3g}; at most "
                           f"{MAX_ABS_SAMPLE:g} in magnitude can be processed (rescale the column)")
    return a


def check_recording_path(path: str | Path) -> Path:
    """Refuse a recording path that cannot be read (unknown type, missing, not a file, too large).

    Parameters
    ----------
    path : str or Path
        A ``.csv``/``.txt``, ``.h5``/``.hdf5``/``.hdf`` or ``.mat`` file.

    Returns
    -------
    Path
        ``path``, checked.

    Raises
    ------
    NanoposError
        One line naming the problem.
    """
    p = Path(path)
    suffix = p.suffix.lower()
    if suffix not in _FORMAT:
        raise NanoposError(f"{p}: unknown file type '{suffix}'; use .csv, .h5/.hdf5 or .mat")
    regular_file(p, "CSV, HDF5 or MAT recording", MAX_FILE_BYTES[_FORMAT[suffix]])
    return p


def read_recording(path: str | Path, input: str = "u", output: str = "y", reference: str | None = None,
                   fs: float | None = None, time: str = "t") -> Recording:
    """Read an identification record from CSV/HDF5/MAT (see the module docstring).

    Parameters
    ----------
    path : str or pathlib.Path
        The record: ``.csv``/``.txt``, ``.h5``/``.hdf5``/``.hdf`` or ``.mat``.
    input : str
        Name of the input column (dataset, variable).
    output : str
        Name of the output column.
    reference : str, optional
        Name of the reference column (closed-loop three-point method); None: not read.
    fs : float, optional
        Sample rate [Hz], overriding the file's; otherwise the rate comes from the file's ``fs``
        metadata or from a uniformly sampled time column.
    time : str
        Name of the time column [s] that may give the rate.

    Returns
    -------
    Recording
        The signals (at least 16 samples, all finite, the input not constant) and their rate.

    Raises
    ------
    NanoposError
        One line naming the problem (format, column, length, rate, period).
    """
    p = check_recording_path(path)
    suffix = p.suffix.lower()
    if suffix in (".csv", ".txt"):
        cols, meta = _read_csv(p)
    elif suffix in (".h5", ".hdf5", ".hdf"):
        cols, meta = _read_hdf5(p)
    elif suffix == ".mat":
        cols, meta = _read_mat(p)
    else:
        raise NanoposError(f"{p}: unknown file type '{suffix}'; use .csv, .h5/.hdf5 or .mat")
    u = _column(cols, input, p, "input")
    y = _column(cols, output, p, "output")
    r = _column(cols, reference, p, "reference") if reference else None
    if y.size != u.size or (r is not None and r.size != u.size):
        raise NanoposError(f"{p}: input, output (and reference) must have equal lengths, got "
                           f"{u.size}, {y.size}" + ("" if r is None else f", {r.size}"))
    if u.size < 16:
        raise NanoposError(f"{p}: only {u.size} samples; need at least 16")
    rate = _sample_rate(fs, cols, meta, time, p, u.size)
    if float(np.ptp(u)) == 0.0:
        raise NanoposError(f"{p}: the input '{input}' is constant ({u[0]:g} in every sample); it does not "
                           "excite the system (a damaged file, or the wrong column?)")
    period = meta.get("period_samples")
    if period is not None and not (float(period).is_integer() and 4 <= period <= u.size):
        raise NanoposError(f"{p}: period_samples must be a whole number of samples from 4 to {u.size}, got {period:g}")
    return Recording(u, y, rate, r, str(p), None if period is None else int(period))


def _sample_rate(fs, cols, meta, time, p, n) -> float:
    if fs is not None:
        rate = float(fs)
    else:
        from_meta = next((meta[k] for k in FS_NAMES if k in meta), None)
        if isinstance(from_meta, str):
            key = next(k for k in FS_NAMES if k in meta)
            raise NanoposError(f"{p}: bad '# {key} = ...' comment: '{from_meta}' is not a number")
        if from_meta is None:
            from_meta = next((float(np.ravel(cols[k])[0]) for k in FS_NAMES if k in cols and np.size(cols[k]) == 1), None)
        if from_meta is not None:
            rate = from_meta
        elif time in cols:
            t = np.ravel(cols[time])
            if t.size != n:
                raise NanoposError(f"{p}: time column '{time}' has {t.size} samples, signals have {n}")
            dt = np.diff(t)
            if np.any(dt <= 0):
                raise NanoposError(f"{p}: time column '{time}' is not strictly increasing")
            if np.max(np.abs(dt - dt.mean())) > 1e-6 * dt.mean() + 1e-12:
                raise NanoposError(f"{p}: time column '{time}' is not uniformly sampled; resample or pass --fs")
            rate = 1.0 / dt.mean()
        else:
            raise NanoposError(f"{p}: sample rate unknown; pass fs (--fs), add an 'fs' entry or a '{time}' column")
    if not (np.isfinite(rate) and rate > 0):
        raise NanoposError(f"{p}: sample rate must be a positive number of Hz, got {rate!r}")
    return rate


# --------------------------------------------------------------------------- writers


def _write_atomic_bytes(path: Path, data: bytes, overwrite: bool) -> None:
    write_bytes_atomic(path, data, overwrite=overwrite, flag="--force (overwrite=True)")


def real_factors(roots: np.ndarray, tol: float = 1e-9) -> list[list[float]]:
    """Monic real factors [1, -p] / [1, -2 Re r, |r|^2] of a root set, slowest first.

    Parameters
    ----------
    roots : array_like
        Roots (complex ones in conjugate pairs; the one with positive imaginary part is used).
    tol : float
        A root with ``|Im r| <= tol * max(|r|, 1)`` counts as real.

    Returns
    -------
    list of list of float
        The factors' coefficients, highest power first, sorted by ``|r|``.
    """
    roots = np.asarray(roots, dtype=complex)
    out: list[tuple[float, list[float]]] = []
    for r in roots:
        if abs(r.imag) <= tol * max(abs(r), 1.0):
            out.append((abs(r), [1.0, float(-r.real)]))
        elif r.imag > 0:
            out.append((abs(r), [1.0, float(-2 * r.real), float(abs(r) ** 2)]))
    out.sort(key=lambda t: t[0])
    return [f for _, f in out]


def write_model_toml(path: str | Path, fit, name: str = "fit", *, input: str = "input", input_unit: str = "V",
                     output: str = "output", output_unit: str = "m", source: str = "nanopos identify",
                     extra: dict | None = None, overwrite: bool = False) -> Path:
    """Write a fitted model (:class:`~nanopos.identify.fit.FitResult`) as a parameter TOML.

    The transfer function is stored like the thesis prints it: a gain times monic real
    first/second-order factors of numerator and denominator (SI coefficients, ``to_si =
    1``).  The delay, method, orders and ``extra`` (e.g. the fit report) go to the
    ``[identify]`` table.  Readable with :func:`read_model_toml` or ``nanopos.params.load``.

    Parameters
    ----------
    path : str or pathlib.Path
        The model file (must end in ``.toml``).
    fit : FitResult
        The fitted model (``num``, ``den``, ``delay_s`` [s], ``method``, ``orders``, ...).
    name : str
        The transfer function's name, ``[tf.<name>]`` (an identifier).
    input : str
        Name of the model's input signal.
    input_unit : str
        Its unit.
    output : str
        Name of the model's output signal.
    output_unit : str
        Its unit.
    source : str
        Provenance text written with the model.
    extra : dict, optional
        More ``[identify]`` entries (e.g. the fit-quality bands); None values are left out.
    overwrite : bool
        Replace an existing file.

    Returns
    -------
    pathlib.Path
        The file written (atomically).

    Raises
    ------
    NanoposError
        A bad name or suffix, or an existing file without ``overwrite``.
    """
    import tomli_w

    if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", name):
        raise NanoposError(f"model name must be an identifier (letters, digits, _), got '{name}'")
    p = Path(path)
    if p.suffix != ".toml":
        raise NanoposError(f"model file must end in .toml, got '{p.name}'")
    num, den = np.asarray(fit.num, dtype=float), np.asarray(fit.den, dtype=float)
    nz = np.trim_zeros(num, "f")
    gain = float(nz[0] / den[0])
    doc = {
        "meta": {"name": p.stem, "description": f"transfer function '{name}' from {source}"},
        "tf": {name: {
            "source": source,
            "input": input, "input_unit": input_unit, "output": output, "output_unit": output_unit,
            "gain": gain,
            "num": real_factors(np.roots(nz)),
            "den": real_factors(np.roots(den)),
            "to_si": 1.0,
            "si_unit": f"{output_unit}/{input_unit}",
            "note": f"{fit.method}; orders {fit.orders[0]}/{fit.orders[1]}"
                    + (f"; times exp(-s*{fit.delay_s:g}) (delay in [identify])" if fit.delay_s else ""),
        }},
        "identify": {"delay_s": float(fit.delay_s), "method": fit.method,
                     "orders": [int(fit.orders[0]), int(fit.orders[1])],
                     "iterations": int(fit.iterations), "converged": bool(fit.converged),
                     **_toml_safe(extra or {})},
    }
    _write_atomic_bytes(p, tomli_w.dumps(doc).encode("utf-8"), overwrite)
    return p


def _toml_safe(obj):
    if isinstance(obj, dict):
        return {str(k): _toml_safe(v) for k, v in obj.items() if v is not None}
    if isinstance(obj, (list, tuple)):
        return [_toml_safe(v) for v in obj]
    if isinstance(obj, (np.floating, float)):
        return float(obj)
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, np.ndarray):
        return _toml_safe(obj.tolist())
    return obj


def read_model_toml(path: str | Path, name: str = "fit"):
    """Read a model TOML written by :func:`write_model_toml`.

    Parameters
    ----------
    path : str or Path
        The model file (a regular ``.toml`` file of at most 8 MiB).
    name : str
        The transfer function ``[tf.<name>]`` to read.

    Returns
    -------
    tf : control.TransferFunction
        The model (SI).
    delay_s : float
        Its pure delay [s].
    info : dict
        The ``[identify]`` table.

    Raises
    ------
    NanoposError
        A malformed file (one line naming the table or key): tables that are not tables,
        a zero or non-finite gain or unit factor ``to_si``, more zeros than poles.
    """
    from nanopos import params

    p = Path(path)
    if p.suffix != ".toml":
        raise NanoposError(f"{p}: a model file must end in .toml")
    _check_model_doc(p, load_toml(p, "model file"), name)
    try:
        ps = params.load(p)
        spec = ps.tf(name)
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        if isinstance(exc, NanoposError):
            raise
        raise NanoposError(f"{p}: malformed model ({type(exc).__name__}: {exc})") from None
    try:
        tf = spec.as_tf(True)
    except (ValueError, TypeError, ZeroDivisionError) as exc:
        raise NanoposError(f"{p}: malformed model [tf.{name}] ({exc})") from None
    for what, poly in (("numerator", tf.num[0][0]), ("denominator", tf.den[0][0])):
        poly = np.asarray(poly, dtype=float)
        if not np.all(np.isfinite(poly)):
            raise NanoposError(f"{p}: [tf.{name}] {what} holds NaN or infinite coefficients")
    num = np.trim_zeros(np.asarray(tf.num[0][0], dtype=float), "f")
    den = np.trim_zeros(np.asarray(tf.den[0][0], dtype=float), "f")
    if den.size == 0:
        raise NanoposError(f"{p}: [tf.{name}] has a zero denominator")
    if num.size == 0:
        raise NanoposError(f"{p}: [tf.{name}] has a zero numerator (gain times factors is 0)")
    if num.size > den.size:
        raise NanoposError(f"{p}: [tf.{name}] has {num.size - 1} zeros but only {den.size - 1} poles; a plant "
                           "model must be proper (no more zeros than poles)")
    return tf, *_identify_info(p, ps.raw.get("identify", {}))


def _check_model_doc(p: Path, data: dict, name: str) -> None:
    """Refuse a model document whose tables are not tables or whose [tf.<name>] is unusable."""
    for key in ("meta", "param", "tf", "identify"):
        if key in data and not isinstance(data[key], dict):
            raise NanoposError(f"{p}: malformed model: [{key}] must be a table, got "
                               f"{type(data[key]).__name__} {_short(data[key])}")
    tfs = data.get("tf", {})
    for key, entry in tfs.items():
        if not isinstance(entry, dict):
            raise NanoposError(f"{p}: malformed model: [tf.{key}] must be a table (gain, num, den, ...), got "
                               f"{type(entry).__name__} {_short(entry)}")
    if name not in tfs:
        known = ", ".join(sorted(tfs)) or "(none)"
        raise NanoposError(f"{p}: no transfer function [tf.{name}]; known: {known} (see --name)")
    spec = tfs[name]
    for key in ("source", "gain"):
        if key not in spec:
            raise NanoposError(f"{p}: malformed model: [tf.{name}] lacks '{key}'")
    for key, default in (("gain", None), ("to_si", 1.0)):
        v = spec.get(key, default)
        if not _finite_number(v) or v == 0:
            what = "gain" if key == "gain" else "unit factor to_si"
            raise NanoposError(f"{p}: malformed model: [tf.{name}] {key} must be a finite, non-zero number "
                               f"(the {what}), got {v!r}")
    for key in ("num", "den"):
        fs = spec.get(key, [])
        ok = isinstance(fs, list) and all(
            isinstance(f, list) and f and all(_finite_number(c) for c in f) for f in fs)
        if not ok:
            raise NanoposError(f"{p}: malformed model: [tf.{name}] {key} must be a list of factors, each a "
                               f"list of finite coefficients (e.g. [[1.0, 200.0]]), got {_short(fs)}")


def _finite_number(v) -> bool:
    """True for an int or float (not a bool) that is finite as a float (a 20-digit integer is)."""
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return False
    try:
        return math.isfinite(float(v))
    except OverflowError:       # an integer beyond the float range
        return False


#: The fields of one ``[[identify.quality]]`` band written by :func:`write_model_toml`.
QUALITY_KEYS = ("band_hz", "points", "median_rel_error", "max_rel_error", "rms_mag_error_db", "rms_phase_error_deg")


def _check_quality(p: Path, q) -> None:
    """Each quality band: band_hz two finite frequencies, points a count, the errors finite numbers."""
    for i, b in enumerate(q):     # fields present are checked; `identify show` also needs every field
        where = f"{p}: [identify] quality band {i + 1}"
        band = b.get("band_hz", [0.0, 0.0])
        if not (isinstance(band, list) and len(band) == 2 and all(_finite_number(f) and f >= 0 for f in band)):
            raise NanoposError(f"{where}: band_hz must be two finite, non-negative frequencies [Hz] "
                               f"[f_lo, f_hi], got {_short(band)}")
        pts = b.get("points", 0)
        if isinstance(pts, bool) or not isinstance(pts, int) or pts < 0:
            raise NanoposError(f"{where}: points must be a non-negative integer, got {_short(pts)}")
        for k in QUALITY_KEYS[2:]:
            if k in b and not _finite_number(b[k]):
                raise NanoposError(f"{where}: {k} must be a finite number, got {_short(b[k])}")


def _short(v) -> str:
    r = repr(v)
    return r if len(r) <= 60 else r[:57] + "..."


def _identify_info(p: Path, info) -> tuple[float, dict]:
    """Check the ``[identify]`` table of a model file: (delay [s], table) or a one-line error."""
    if not isinstance(info, dict):
        raise NanoposError(f"{p}: [identify] must be a table")

    def bad(key, want):
        raise NanoposError(f"{p}: [identify] {key} must be {want}, got {info[key]!r}")

    delay = info.get("delay_s", 0.0)
    if not (_finite_number(delay) and delay >= 0):
        bad("delay_s", "a non-negative number of seconds")
    if "orders" in info:
        o = info["orders"]
        if not (isinstance(o, list) and len(o) == 2 and all(isinstance(v, int) and v >= 0 for v in o)):
            bad("orders", "two non-negative integers [NB, NA]")
    if "iterations" in info and not (isinstance(info["iterations"], int) and info["iterations"] >= 0):
        bad("iterations", "a non-negative integer")
    if "converged" in info and not isinstance(info["converged"], bool):
        bad("converged", "true or false")
    if "method" in info and not isinstance(info["method"], str):
        bad("method", "a string")
    if "quality" in info:
        q = info["quality"]
        if not (isinstance(q, list) and all(isinstance(b, dict) for b in q)):
            bad("quality", "a list of tables (one per frequency band)")
        _check_quality(p, q)
    return float(delay), info


def write_signal_csv(path: str | Path, columns: dict[str, np.ndarray], fs: float, overwrite: bool = False,
                     period_samples: int | None = None) -> Path:
    """Write signals (e.g. an excitation for a real rig) as CSV with a ``# fs = ...`` line.

    Parameters
    ----------
    path : str or Path
        The CSV file.
    columns : dict of str to array_like
        Column name -> samples (SI units).
    fs : float
        Sample rate [Hz], written as ``# fs = ...``.
    overwrite : bool
        Replace an existing file.
    period_samples : int, optional
        Samples per period of a periodic signal, written as ``# period_samples = N`` so that
        ``nanopos identify --data`` picks the periodic estimator for a record that keeps it.

    Returns
    -------
    Path
    """
    p = Path(path)
    names = list(columns)
    data = np.column_stack([np.asarray(columns[k], dtype=float) for k in names])
    buf = _io.StringIO()
    buf.write(f"# fs = {float(fs):.17g}\n")
    if period_samples is not None:
        buf.write(f"# period_samples = {int(period_samples)}\n")
    buf.write(",".join(names) + "\n")
    np.savetxt(buf, data, delimiter=",", fmt="%.10g")
    _write_atomic_bytes(p, buf.getvalue().encode("utf-8"), overwrite)
    return p
