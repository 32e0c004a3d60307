"""The ILC log on disk: an HDF5 file, an append-only journal beside it and a lock file.

For a log ``LOG`` (e.g. ``run.h5``) a run writes three files:

``LOG`` - HDF5, ``format = "nanopos-ilc-log/1"``, flushed every iteration, self-describing
(readable with h5py alone)::

    /reference        (N[,k])      y_d [m]
    /u, /e, /y        (J, N[,k])   ILC input applied, error y_d - y, measured output [m]
    /rms_error        (J,)         RMS of e [m] (all axes together)
    /rig_state        (J,)         JSON strings (empty when the rig has no string state)
    /rig_states/<j>   group        the rig's array state after iteration j (one dataset per key;
                                   only for rigs whose get_state returns a dict of arrays)
    /constraint_active (J, L)      constrained laws only: 1 where the update that made iteration
                                   j's input had limit family l active (``columns`` names them;
                                   row 0, the initial input, is all 0)
    /row_sha256       (J,)         sha256 (hex) of iteration j: u, e, y, rms_error, the rig
                                   state and the active flags (:meth:`Row.digest`); written
                                   last, so an iteration counts only once its checksum is there
    attrs: format, fs_hz, n_samples, n_axes, warmup_iterations, fade_in, trial_mode,
           settle_periods, created, log_id (random; the journal carries the same),
           reference_sha256 (of the reference's float64 bytes), law (the law's class and filter
           names), law_sha256 (of its coefficients), rig (the rig's class), axis_names (two or
           more axes: the columns of the last dimension)
    /identity         group        attrs: what the caller names the run by, one attribute per
                                   field (the CLI: its options, ``--law``, ``--amplitude-mm``, ...)
    /constraints      group        constrained laws only: attrs, one per limit used, the unit in
                                   the name (``command_max_v``, ``power_max_w``, ...; an ``x.``
                                   prefix per axis for per-axis laws), ``margin``,
                                   ``coil_resistance_ohm``, the weights, ``not_set`` (limits not
                                   imposed) and ``active_columns``

Every dataset has a ``unit`` attribute (``"m"``; ``"1"`` for flags; ``"none"`` for text and
rig-internal states), a ``description`` and ``axes`` naming its dimensions (``["iteration",
"time", "axis"]``); datasets with an axis dimension name its columns in ``columns`` (as the
twin's logs do, :mod:`nanopos.sim.log`).  Logs written before this layout stored the identity
as one JSON string attribute ``identity``; they are read and resumed as they are.

``LOG.journal`` - append-only, the same data as a sequence of self-delimiting records::

    b"NPJ1" | payload length (uint64, little-endian) | sha256 of the payload (32 bytes) | payload

    Each payload is an ``.npz`` archive written by ``numpy.savez`` and read with
    ``allow_pickle=False`` (no pickle anywhere).  Record 0 is the header (``kind = "header"``,
    ``header``: the attrs above as JSON, ``reference``); record j + 1 is iteration j
    (``kind = "row"``, ``j``, ``u``, ``e``, ``y``, ``rms``, ``digest``, and the rig state as
    ``state`` (a string) or ``state.<key>`` arrays with ``state_kind = "dict"``).  A record is
    written and fsync'd *before* the iteration's HDF5 row.  Reading stops at the first record
    that is short or fails its sha256, so a torn tail costs at most the record being written.

``LOG.lock`` - an empty file on which the writer holds an exclusive ``flock`` (taken without
waiting, before anything is created or truncated, released when the run ends; the file stays).
A second writer of the same log - overwriting or resuming - fails at once with one line.

Resume (:meth:`IlcLog.open`) first reads the HDF5 file in a child process with a time bound
(HDF5 can spin forever or crash on a damaged file): it checks the header and verifies every row
against its checksum.  A file that is empty, not HDF5, or not read to the end in time (10 s plus
1 s per 20 MB; ``NANOPOS_ILC_LOG_TIMEOUT`` sets the base) counts as unreadable; only a file the
child read to the end is opened in this process.  Resume keeps the intact prefix of rows; rows
the journal holds intact beyond it are restored from the journal; an unreadable HDF5 file is
rebuilt from the journal (or, without one, refused in one line).  A repair never changes ``LOG``
in place: the intact rows are written into ``LOG.rebuild``, which is renamed over ``LOG`` only
once complete, so a failed repair leaves ``LOG`` byte for byte as it was.  A missing, foreign or
shorter journal is rewritten from the HDF5 file (via ``LOG.journal.tmp``, removed on failure).
Each repair is reported as a note saying how many iterations were kept.

Write failures (disk full, file-size limit) end the run with one :class:`NanoposError` line
saying how many iterations are in the log; HDF5 is written through a file object that never
hands an OS error to the HDF5 library (whose error state would otherwise crash the interpreter
at exit), so the files stay resumable.
"""

from __future__ import annotations

import datetime as _dt
import errno
import hashlib
import io
import itertools
import json
import os
import subprocess
import sys
import uuid
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterable

import numpy as np

from nanopos.errors import NanoposError, require
from nanopos.fileio import GuardedFile as _GuardedFile  # noqa: F401  (moved to fileio; the name is kept)

LOG_FORMAT = "nanopos-ilc-log/1"
JOURNAL_FORMAT = "nanopos-ilc-journal/1"
_MAGIC = b"NPJ1"
_HEAD = len(_MAGIC) + 8 + 32
_ROW_SETS = ("u", "e", "y", "rms_error", "rig_state")
_HDF5_SIGNATURE = b"\x89HDF\r\n\x1a\n"
#: header keys ``"<group>/<name>"`` are stored as attribute ``name`` of the group ``/<group>``
HEADER_GROUPS = ("identity", "constraints")
ACTIVE = "constraint_active"
#: unit and description of each dataset of the log
DATASETS = {
    "reference": ("m", "reference y_d"),
    "u": ("m", "ILC input applied in the iteration (added to the loop's reference)"),
    "e": ("m", "tracking error y_d - y"),
    "y": ("m", "measured output"),
    "rms_error": ("m", "RMS of the error over the iteration (all axes together)"),
    "rig_state": ("none", "the rig's state after the iteration as a JSON string (empty when the rig has none or "
                          "logs arrays in rig_states/<j>)"),
    "row_sha256": ("none", "sha256 (hex) of the iteration's data, written last: an iteration counts once it is here"),
    ACTIVE: ("1", "1 where the update that computed this iteration's input had the limit family active "
                  "(input: input_max_m, slew: slew_max_m_per_s, command: command_max_v, current: current_max_a / "
                  "power_max_w, output: error_band_m / stroke_m; limits in /constraints); row 0 (the initial "
                  "input) is all 0"),
}


def journal_path(path: str | Path) -> Path:
    """``LOG.journal`` beside ``LOG``."""
    p = Path(path)
    return p.with_name(p.name + ".journal")


def lock_path(path: str | Path) -> Path:
    """``LOG.lock`` beside ``LOG``."""
    p = Path(path)
    return p.with_name(p.name + ".lock")


def array_sha256(a: np.ndarray) -> str:
    """sha256 (hex) of an array's shape and float64 bytes."""
    a = np.ascontiguousarray(a, dtype="<f8")
    return hashlib.sha256(repr(a.shape).encode() + a.tobytes()).hexdigest()


def _why(exc: BaseException) -> str:
    if isinstance(exc, OSError) and exc.strerror:
        return exc.strerror
    return str(exc).splitlines()[0] if str(exc) else type(exc).__name__


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path.parent if str(path.parent) else ".", os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


@dataclass
class Row:
    """One logged iteration: u, e, y [m], RMS error [m], the rig state (str or dict of arrays) and, for
    constrained laws, the active flags (uint8, one per limit family; None for other laws).

    Attributes
    ----------
    u : ndarray, shape (N,) or (N, k)
        ILC input applied in the iteration, in m.
    e : ndarray, shape (N,) or (N, k)
        Tracking error y_d - y, in m.
    y : ndarray, shape (N,) or (N, k)
        Measured output, in m.
    rms : float
        RMS of ``e`` (all axes together), in m.
    state : str or dict
        The rig's state after the iteration: a string (empty: none) or a dict of numeric arrays.
    active : ndarray of uint8, shape (L,), or None
        Constrained laws: 1 where limit family l was active; None for other laws.
    """

    u: np.ndarray
    e: np.ndarray
    y: np.ndarray
    rms: float
    state: str | dict
    active: np.ndarray | None = None

    def digest(self) -> str:
        """sha256 (hex) over the row's bytes (the value stored in ``/row_sha256``)."""
        h = hashlib.sha256()
        for a in (self.u, self.e, self.y):
            a = np.ascontiguousarray(a, dtype="<f8")
            h.update(repr(a.shape).encode() + a.tobytes())
        h.update(np.asarray(self.rms, dtype="<f8").tobytes())
        if isinstance(self.state, dict):
            h.update(b"D")
            for key in sorted(self.state):
                a = np.ascontiguousarray(self.state[key])
                h.update(f"{key}\0{a.dtype.str}\0{a.shape}\0".encode() + a.tobytes())
        else:
            h.update(b"S" + self.state.encode())
        if self.active is not None:          # absent for other laws: their digests are as before
            a = np.ascontiguousarray(self.active, dtype="u1")
            h.update(b"A" + repr(a.shape).encode() + a.tobytes())
        return h.hexdigest()


def make_row(u, e, y, rms, state, active=None) -> Row:
    """A :class:`Row` from one iteration, with the rig state checked (str, dict of arrays or None).

    Parameters
    ----------
    u, e, y : array_like, shape (N,) or (N, k)
        ILC input, error y_d - y and measured output, in m (stored as float64).
    rms : float
        RMS error, in m.
    state : str or dict or None
        The rig's state: a string, a dict of numeric arrays, or None (stored as ``""``).
    active : array_like, shape (L,), optional
        Constraint flags (stored as uint8); None (default) for laws without limits.

    Returns
    -------
    Row
        The checked row.

    Raises
    ------
    NanoposError
        If ``state`` is of another type or a dict entry is not a numeric array.
    """
    if state is None:
        state = ""
    elif isinstance(state, dict):
        arrays = {}
        for key, value in state.items():
            a = np.asarray(value)
            if a.dtype.kind not in "biufc":
                raise NanoposError(f"rig state '{key}' must be a numeric array, got {a.dtype} data")
            arrays[str(key)] = a
        state = arrays
    elif not isinstance(state, str):
        raise NanoposError(f"rig.get_state() must return a str or a dict of arrays, got {type(state).__name__}")
    f8 = lambda a: np.asarray(a, dtype=float)  # noqa: E731
    return Row(f8(u), f8(e), f8(y), float(rms), state, None if active is None else np.asarray(active, dtype="u1"))


# ============================================================================ lock
class _Lock:
    """Exclusive, non-blocking ``flock`` on ``LOG.lock`` (one writer per log)."""

    def __init__(self, log: Path):
        self.log, self.path, self.fd = log, lock_path(log), None

    def acquire(self) -> "_Lock":
        try:
            import fcntl
        except ImportError:  # pragma: no cover - no flock on this platform: not enforced
            return self
        try:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as exc:
            raise NanoposError(f"{self.log}: cannot create the lock file {self.path.name} ({_why(exc)})") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            os.close(fd)
            if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                raise NanoposError(f"{self.log}: another run is writing this log (it holds {self.path.name}); "
                                   "wait for it to end or choose another log") from None
            raise NanoposError(f"{self.log}: cannot lock {self.path.name} ({_why(exc)})") from None
        self.fd = fd
        return self

    def release(self) -> None:
        if self.fd is not None:
            os.close(self.fd)     # closing the descriptor drops the flock
            self.fd = None


# ============================================================================ journal
def _encode(arrays: dict) -> bytes:
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


def _decode(payload: bytes) -> dict:
    with np.load(io.BytesIO(payload), allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


def _record(payload: bytes) -> bytes:
    return _MAGIC + len(payload).to_bytes(8, "little") + hashlib.sha256(payload).digest() + payload


def _header_arrays(header: dict, reference: np.ndarray) -> dict:
    return {"kind": np.array("header"), "format": np.array(JOURNAL_FORMAT),
            "header": np.array(json.dumps(header)), "reference": np.asarray(reference, dtype=float)}


def _row_arrays(row: Row, j: int) -> dict:
    a = {"kind": np.array("row"), "j": np.array(j), "u": row.u, "e": row.e, "y": row.y,
         "rms": np.array(row.rms), "digest": np.array(row.digest())}
    if isinstance(row.state, dict):
        a["state_kind"] = np.array("dict")
        a.update({f"state.{k}": v for k, v in row.state.items()})
    else:
        a["state"] = np.array(row.state)
    if row.active is not None:
        a["active"] = np.asarray(row.active, dtype="u1")
    return a


def _row_from(arrays: dict, j: int) -> Row | None:
    """The row of a journal record, or None if it is not iteration ``j`` or fails its digest."""
    try:
        if str(arrays["kind"]) != "row" or int(arrays["j"]) != j:
            return None
        if "state_kind" in arrays:
            state = {k[len("state."):]: v for k, v in arrays.items() if k.startswith("state.")}
        else:
            state = str(arrays["state"])
        row = Row(arrays["u"], arrays["e"], arrays["y"], float(arrays["rms"]), state, arrays.get("active"))
        return row if row.digest() == str(arrays["digest"]) else None
    except (KeyError, ValueError, TypeError):
        return None


def _write_all(fd: int, data: bytes, offset: int) -> None:
    view = memoryview(data)
    while len(view):
        n = os.pwrite(fd, view, offset)
        if n <= 0:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        view, offset = view[n:], offset + n


@dataclass
class _Scan:
    """What an intact journal holds: its header, the reference and the extent of each record."""

    path: Path
    header: dict
    reference: np.ndarray
    records: list          # (offset of the payload, length) of each intact row record
    end: int               # offset just after the last intact record

    @property
    def count(self) -> int:
        return len(self.records)

    def rows(self, start: int = 0, stop: int | None = None) -> Iterable[Row]:
        with open(self.path, "rb") as fh:
            for j in range(start, self.count if stop is None else stop):
                off, n = self.records[j]
                fh.seek(off)
                row = _row_from(_decode(fh.read(n)), j)
                if row is None:
                    raise NanoposError(f"{self.path}: journal record of iteration {j} changed while reading it")
                yield row


def _scan(path: Path) -> _Scan | None:
    """The intact prefix of a journal (None: no journal, or no intact header record)."""
    if not path.is_file():
        return None
    recs, off = [], 0
    with open(path, "rb") as fh:
        size = os.fstat(fh.fileno()).st_size
        while off + _HEAD <= size:
            fh.seek(off)
            head = fh.read(_HEAD)
            n = int.from_bytes(head[4:12], "little")
            if head[:4] != _MAGIC or n > size - off - _HEAD:
                break
            payload = fh.read(n)
            if hashlib.sha256(payload).digest() != head[12:]:
                break
            if not recs:
                try:
                    first = _decode(payload)
                    ok = str(first["kind"]) == "header" and str(first["format"]) == JOURNAL_FORMAT
                    header, reference = json.loads(str(first["header"])), np.asarray(first["reference"], float)
                except (KeyError, ValueError, TypeError, OSError):
                    ok = False
                if not ok:
                    return None
            recs.append((off + _HEAD, n))
            off += _HEAD + n
    if not recs:
        return None
    return _Scan(path, header, reference, recs[1:], off)


class _Journal:
    """The open journal, appended to with one fsync'd record per iteration."""

    def __init__(self, path: Path, fd: int, end: int, count: int):
        self.path, self.fd, self.end, self.count = path, fd, end, count

    @classmethod
    def create(cls, path: Path, header: dict, reference: np.ndarray, rows: Iterable[Row] = ()) -> "_Journal":
        """A new journal (written to ``path`` directly; callers rename it where it must be atomic)."""
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        j = cls(path, fd, 0, -1)
        try:
            j._append(_header_arrays(header, reference))
            for k, row in enumerate(rows):
                j._append(_row_arrays(row, k))
        except BaseException:
            j.close()
            raise
        return j

    @classmethod
    def attach(cls, scan: _Scan) -> "_Journal":
        """Append to an existing journal after its intact records (a torn tail is cut off)."""
        fd = os.open(scan.path, os.O_WRONLY)
        try:
            if os.fstat(fd).st_size != scan.end:
                os.ftruncate(fd, scan.end)
                os.fsync(fd)
        except BaseException:
            os.close(fd)
            raise
        return cls(scan.path, fd, scan.end, scan.count)

    def _append(self, arrays: dict) -> None:
        rec = _record(_encode(arrays))
        try:
            _write_all(self.fd, rec, self.end)
            os.fsync(self.fd)
        except OSError:
            try:
                os.ftruncate(self.fd, self.end)     # leave no torn record behind
            except OSError:
                pass
            raise
        self.end += len(rec)
        self.count += 1

    def append(self, row: Row) -> None:
        self._append(_row_arrays(row, self.count))

    def close(self) -> None:
        if self.fd is not None:
            os.close(self.fd)
            self.fd = None


# ============================================================================ HDF5
def _py(v):
    """An HDF5 attribute as a plain Python value (string arrays as lists of str)."""
    if isinstance(v, bytes):
        return v.decode()
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, np.ndarray) and v.ndim == 1 and v.dtype.kind in "OSU":
        return [x.decode() if isinstance(x, bytes) else str(x) for x in v.tolist()]
    return v


def _attr(value):
    """A header value as an HDF5 attribute (lists of str as string arrays)."""
    if isinstance(value, (list, tuple)):
        import h5py

        return np.asarray([str(x) for x in value], dtype=h5py.string_dtype())
    return value


def _split(key: str) -> tuple[str | None, str]:
    """(group, attribute name) of a header key: ``"identity/--law"`` -> ("identity", "--law")."""
    grp, sep, name = key.partition("/")
    return (grp, name) if sep and grp in HEADER_GROUPS and name else (None, key)


def write_header(f, header: dict) -> None:
    """The header's keys as attributes of the file, ``"<group>/<name>"`` keys of the group (HEADER_GROUPS).

    Parameters
    ----------
    f : h5py.File or h5py.Group
        Where the attributes are written.
    header : dict
        Header key -> value (lists and tuples are written as string arrays).
    """
    for key, value in header.items():
        grp, name = _split(key)
        (f if grp is None else f.require_group(grp)).attrs[name] = _attr(value)


def header_attrs(f, strict: bool = True) -> dict:
    """The file's attributes and those of its header groups (as ``"<group>/<name>"``), as plain values.

    ``strict``: raise ValueError for an attribute that is not a string, number or list of strings.

    Parameters
    ----------
    f : h5py.File or h5py.Group
        Where the attributes are read.
    strict : bool, optional
        True (default): raise for such an attribute; False: convert it (an array to a list,
        anything else to its str).

    Returns
    -------
    dict
        Attribute name (``"<group>/<name>"`` for the header groups) -> plain Python value.

    Raises
    ------
    ValueError
        With ``strict``, for an attribute that is not a string, number or list of strings.
    """
    import h5py

    items = list(f.attrs.items())
    for grp in HEADER_GROUPS:
        g = f.get(grp)
        if isinstance(g, h5py.Group):
            items += [(f"{grp}/{k}", v) for k, v in g.attrs.items()]
    out = {}
    for k, v in items:
        v = _py(v)
        ok = v is None or isinstance(v, (str, int, float, bool)) or (
            isinstance(v, list) and all(isinstance(x, str) for x in v))
        if not ok:
            if strict or not isinstance(k, str):
                raise ValueError(f"attribute {k!r} is not a string, a number or a list of strings")
            v = np.asarray(v).tolist() if isinstance(v, np.ndarray) else str(v)
        out[k] = v
    return out


def _describe_dataset(ds, name: str, n_axes: int, axis_names, iterations: bool = True) -> None:
    """``unit``, ``description``, ``axes`` (dimension names) and ``columns`` (axis names) of a dataset."""
    import h5py

    unit, text = DATASETS[name]
    ds.attrs["unit"] = unit
    ds.attrs["description"] = text
    strs = lambda xs: np.asarray(list(xs), dtype=h5py.string_dtype())  # noqa: E731
    if name in ("rms_error", "rig_state", "row_sha256"):
        ds.attrs["axes"] = strs(["iteration"])
        return
    dims = (["iteration"] if iterations else []) + ["time"] + (["axis"] if n_axes > 1 else [])
    ds.attrs["axes"] = strs(dims)
    if n_axes > 1:
        ds.attrs["columns"] = strs(axis_names)


class _H5:
    """The HDF5 side of a log, open for reading and appending."""

    def __init__(self, path: Path, fh: _GuardedFile, f):
        self.path, self.fh, self.f = path, fh, f

    @classmethod
    def create(cls, path: Path, reference: np.ndarray, header: dict) -> "_H5":
        import h5py

        fh = _GuardedFile(path, "w+b")
        try:
            f = h5py.File(fh, "w")
        except BaseException:
            fh.close()
            raise
        h = cls(path, fh, f)
        try:
            write_header(f, header)
            k = 1 if reference.ndim == 1 else int(reference.shape[1])
            names = header.get("axis_names") or [f"axis {j}" for j in range(k)]
            _describe_dataset(f.create_dataset("reference", data=reference), "reference", k, names, False)
            shape = (0,) + reference.shape
            for name in ("u", "e", "y"):
                _describe_dataset(f.create_dataset(name, shape=shape, maxshape=(None,) + reference.shape, dtype="f8",
                                                   chunks=(1,) + reference.shape), name, k, names)
            _describe_dataset(f.create_dataset("rms_error", shape=(0,), maxshape=(None,), dtype="f8"),
                              "rms_error", k, names)
            for name in ("rig_state", "row_sha256"):
                _describe_dataset(f.create_dataset(name, shape=(0,), maxshape=(None,), dtype=h5py.string_dtype()),
                                  name, k, names)
            columns = header.get("constraints/active_columns")
            if columns:
                d = f.create_dataset(ACTIVE, shape=(0, len(columns)), maxshape=(None, len(columns)), dtype="u1")
                unit, text = DATASETS[ACTIVE]
                d.attrs["unit"], d.attrs["description"] = unit, text
                d.attrs["axes"] = np.asarray(["iteration", "limit"], dtype=h5py.string_dtype())
                d.attrs["columns"] = np.asarray(list(columns), dtype=h5py.string_dtype())
            h.flush()
        except BaseException:
            h.close()
            raise
        return h

    @classmethod
    def open(cls, path: Path, writable: bool = True) -> tuple["_H5 | None", str]:
        """The log open for appending (or reading), or (None, why) when HDF5 cannot read it.

        A readable file that is not a nanopos ILC log, or one written without row checksums,
        is refused outright (nothing would be rebuilt over it).
        """
        import h5py

        if not path.is_file():
            return None, "no such file"
        try:
            with open(path, "rb") as raw:
                sig = raw.read(len(_HDF5_SIGNATURE))
        except OSError as exc:
            raise NanoposError(f"{path}: cannot open the ILC log ({_why(exc)})") from None
        if not sig:
            return None, "the file is empty"
        if sig != _HDF5_SIGNATURE:
            return None, "not a readable HDF5 file (no HDF5 signature)"
        try:
            fh = _GuardedFile(path, "r+b" if writable else "rb")
        except OSError as exc:
            raise NanoposError(f"{path}: cannot open the ILC log ({_why(exc)})") from None
        try:
            f = h5py.File(fh, "r+" if writable else "r")
        except Exception as exc:  # noqa: BLE001 - any HDF5 failure: not readable
            fh.close()
            return None, f"not a readable HDF5 file: {_why(exc)}"
        h = cls(path, fh, f)
        try:
            why = h._check_header()
        except BaseException:
            h.close()
            raise
        if why:
            h.close()
            return None, why
        return h, ""

    def _check_header(self) -> str:
        f = self.f
        try:
            fmt, checksums = f.attrs.get("format"), "row_sha256" in f and "log_id" in f.attrs
        except Exception as exc:  # noqa: BLE001 - metadata lost with the tail
            return f"not a readable HDF5 file: {_why(exc)}"
        if _py(fmt) != LOG_FORMAT:
            raise NanoposError(f"{self.path}: not a nanopos ILC log (format {LOG_FORMAT} expected)")
        if not checksums:
            raise NanoposError(f"{self.path}: this ILC log has no row checksums (written by an older nanopos), "
                               "so it cannot be verified for resuming; start a new log")
        try:
            missing = [k for k in ("reference",) + _ROW_SETS if k not in f]
            if missing:
                return f"damaged ILC log (no {', '.join(missing)})"
            if array_sha256(f["reference"][()]) != _py(f.attrs.get("reference_sha256")):
                return "damaged ILC log (the reference fails its checksum)"
            self.header  # noqa: B018 - every attribute readable
        except Exception as exc:  # noqa: BLE001
            return f"damaged ILC log ({_why(exc)})"
        return ""

    @property
    def header(self) -> dict:
        """The attrs (and the header groups' as ``"<group>/<name>"``) as JSON-able values (raises ValueError
        for an attribute of another kind)."""
        return header_attrs(self.f)

    @property
    def row_sets(self) -> tuple:
        """The datasets with one entry per iteration (besides ``row_sha256``)."""
        return _ROW_SETS + ((ACTIVE,) if ACTIVE in self.f else ())

    @property
    def reference(self) -> np.ndarray:
        return np.asarray(self.f["reference"][()], dtype=float)

    @property
    def rows(self) -> int:
        return int(self.f["row_sha256"].shape[0])

    @property
    def stored(self) -> int:
        """Rows present in any dataset (more than :attr:`rows` after a kill inside an append)."""
        return max(int(self.f[k].shape[0]) for k in self.row_sets + ("row_sha256",))

    def read_row(self, j: int) -> Row:
        f = self.f
        state = f["rig_state"][j]
        state = state.decode() if isinstance(state, bytes) else str(state)
        grp = f.get("rig_states")
        if grp is not None and str(j) in grp:
            state = {key: np.asarray(ds[()]) for key, ds in grp[str(j)].items()}
        active = np.asarray(f[ACTIVE][j], dtype="u1") if ACTIVE in f else None
        return Row(f["u"][j], f["e"][j], f["y"][j], float(f["rms_error"][j]), state, active)

    def verify(self) -> int:
        """Number of leading rows whose data match their checksum."""
        n = min(int(self.f[k].shape[0]) for k in self.row_sets + ("row_sha256",))
        sums = self.f["row_sha256"]
        for j in range(n):
            try:
                want = sums[j]
                want = want.decode() if isinstance(want, bytes) else str(want)
                if self.read_row(j).digest() != want:
                    return j
            except Exception:  # noqa: BLE001 - unreadable chunk: the row is damaged
                return j
        return n

    def append(self, row: Row) -> None:
        """Write one row (checksum last) and flush; raises the OSError of a failed write."""
        f, j = self.f, self.rows
        if isinstance(row.state, dict):     # array state: its own group, written before the row
            grp = f.require_group("rig_states")
            if str(j) in grp:               # left over from an append interrupted before the row
                del grp[str(j)]
            g = grp.create_group(str(j))
            for key, value in row.state.items():
                d = g.create_dataset(key, data=value)
                d.attrs["unit"] = "none"
                d.attrs["description"] = f"the rig's internal state '{key}' after iteration {j} (get_state)"
        rows = [("u", row.u), ("e", row.e), ("y", row.y), ("rms_error", row.rms),
                ("rig_state", "" if isinstance(row.state, dict) else row.state)]
        if ACTIVE in f:
            k = int(f[ACTIVE].shape[1])
            flags = np.zeros(k, "u1") if row.active is None else np.asarray(row.active, dtype="u1")
            require(flags.shape == (k,), f"{self.path}: {k} constraint flags expected per iteration, got {flags.shape}")
            rows.append((ACTIVE, flags))
        for name, data in rows + [("row_sha256", Row(row.u, row.e, row.y, row.rms, row.state,
                                                      flags if ACTIVE in f else None).digest())]:
            ds = f[name]
            ds.resize(j + 1, axis=0)
            ds[j] = data
        self.flush()

    def truncate(self, k: int) -> None:
        """Keep the first ``k`` rows (the checksums go first, so a kill here loses nothing more)."""
        for name in ("row_sha256",) + self.row_sets:
            if self.f[name].shape[0] > k:
                self.f[name].resize(k, axis=0)
        grp = self.f.get("rig_states")
        if grp is not None:
            for name in [n for n in grp if not n.isdigit() or int(n) >= k]:
                del grp[name]
        self.flush()

    def flush(self) -> None:
        self.f.flush()
        if self.fh.error is not None:
            raise self.fh.error

    def finish(self) -> None:
        """Close and fsync; raises the OSError of any failed write (for files that must be complete)."""
        self.f.close()
        error = self.fh.error
        self.fh.sync()
        self.fh.close()
        if error is not None or self.fh.error is not None:
            raise error or self.fh.error

    def close(self) -> None:
        try:
            self.f.close()
        except Exception:  # noqa: BLE001 - best effort
            pass
        self.fh.close()


# ============================================================================ the log
# ============================================================================ bounded reading
# HDF5 may spin forever (or crash) on a damaged file, so a log is first read in a child process
# with a time bound: it opens the file read-only, checks the header and verifies every row.  Only
# a file the child read to the end is opened in this process (the same reads, known to end).
_PROBE_TIMEOUT_S = 10.0          # plus 1 s per 20 MB; NANOPOS_ILC_LOG_TIMEOUT overrides the base
_PROBE_CODE = ("import importlib.util, sys\n"
               "sys.path.insert(0, sys.argv[1])\n"
               "spec = importlib.util.spec_from_file_location('_nanopos_ilc_log_probe', sys.argv[2])\n"
               "mod = importlib.util.module_from_spec(spec)\n"
               "sys.modules[spec.name] = mod\n"
               "spec.loader.exec_module(mod)\n"
               "mod._probe_main(sys.argv[3])\n")
_probe_cache: dict = {}


@dataclass
class _Probe:
    """What the bounded read found: ``status`` "ok" (with the header, rows stored and verified),
    "unreadable" (``why``) or "refuse" (``why`` is the whole error message)."""

    status: str
    why: str = ""
    header: dict | None = None
    stored: int = 0
    verified: int = 0


def _probe_main(path: str) -> None:
    """The child's side of :func:`_probe`: one JSON line on stdout."""
    try:
        h5, why = _H5.open(Path(path), writable=False)
        if h5 is None:
            out = {"status": "unreadable", "why": why}
        else:
            try:
                out = {"status": "ok", "header": h5.header, "stored": h5.stored, "verified": h5.verify()}
                json.dumps(out)
            finally:
                h5.close()
    except NanoposError as exc:
        out = {"status": "refuse", "why": str(exc)}
    except Exception as exc:  # noqa: BLE001 - any failure: not readable
        out = {"status": "unreadable", "why": f"not a readable HDF5 file: {_why(exc)}"}
    sys.stdout.write("\nNPPROBE " + json.dumps(out) + "\n")
    sys.stdout.flush()
    os._exit(0)         # skip HDF5's teardown of a damaged file


def _probe(path: Path) -> _Probe:
    """Read ``path`` in a child process with a time bound (see above); cached per file version."""
    try:
        st = path.stat()
    except OSError as exc:
        return _Probe("unreadable", f"cannot read it ({_why(exc)})")
    key = (str(path.resolve()), st.st_ino, st.st_size, st.st_mtime_ns)
    if key in _probe_cache:
        return _probe_cache[key]
    if st.st_size == 0:
        return _Probe("unreadable", "the file is empty")
    try:
        base = float(os.environ.get("NANOPOS_ILC_LOG_TIMEOUT", _PROBE_TIMEOUT_S))
    except ValueError:
        base = _PROBE_TIMEOUT_S
    limit = base + st.st_size / 20e6
    root = str(Path(__file__).resolve().parents[3])
    try:
        done = subprocess.run([sys.executable, "-c", _PROBE_CODE, root, str(Path(__file__).resolve()), str(path)],
                              stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                              timeout=limit, check=False)
    except subprocess.TimeoutExpired:
        probe = _Probe("unreadable", f"not a readable HDF5 file (HDF5 did not finish reading it in {limit:.0f} s)")
    except OSError as exc:
        raise NanoposError(f"{path}: cannot start a process to check the log ({_why(exc)})") from None
    else:
        lines = [ln for ln in done.stdout.decode(errors="replace").splitlines() if ln.startswith("NPPROBE ")]
        try:
            out = json.loads(lines[-1][len("NPPROBE "):])
            probe = _Probe(out["status"], out.get("why", ""), out.get("header"), int(out.get("stored", 0)),
                           int(out.get("verified", 0)))
        except (IndexError, KeyError, TypeError, ValueError):
            probe = _Probe("unreadable", f"not a readable HDF5 file (HDF5 failed reading it, exit status "
                                         f"{done.returncode})")
    _probe_cache.clear()
    _probe_cache[key] = probe
    return probe


def _open_checked(path: Path, writable: bool) -> _H5:
    """Open a log the probe read to the end (raises NanoposError if it now fails)."""
    try:
        h5, why = _H5.open(path, writable=writable)
    except NanoposError:
        raise
    except Exception as exc:  # noqa: BLE001
        h5, why = None, _why(exc)
    require(h5 is not None, f"{path}: the ILC log could not be opened ({why})")
    return h5


def read_header(path: str | Path) -> tuple[dict, np.ndarray]:
    """The logged attrs and reference (from the HDF5 file, or from the journal when it is unreadable)."""
    p = Path(path)
    probe = _probe(p)
    if probe.status == "refuse":
        raise NanoposError(probe.why)
    if probe.status == "ok":
        h5 = _open_checked(p, writable=False)
        try:
            return dict(probe.header), h5.reference
        finally:
            h5.close()
    scan = _scan(journal_path(p))
    if scan is None:
        raise NanoposError(f"{p}: {probe.why}, and there is no intact journal {journal_path(p).name} to rebuild it "
                           "from")
    return scan.header, scan.reference


class IlcLog:
    """An ILC log open for writing (HDF5 + journal, lock held): create with :meth:`create`, resume with :meth:`open`.

    Parameters
    ----------
    path : pathlib.Path
        The log ``LOG`` (HDF5 file).
    lock : _Lock
        The held lock on ``LOG.lock``.
    h5 : _H5
        The HDF5 side, open for appending.
    journal : _Journal
        The journal ``LOG.journal``, open for appending.
    notes : list of str
        What the resume repaired (one line each; empty for a new log).
    """

    def __init__(self, path: Path, lock: _Lock, h5: _H5, journal: _Journal, notes: list[str]):
        self.path, self._lock, self.h5, self.journal, self.notes = path, lock, h5, journal, notes
        self._columns = None

    @property
    def rows(self) -> int:
        return self.h5.rows

    @property
    def header(self) -> dict:
        return self.h5.header

    @property
    def reference(self) -> np.ndarray:
        return self.h5.reference

    @classmethod
    def create(cls, path: str | Path, reference: np.ndarray, header: dict, overwrite: bool = False) -> "IlcLog":
        """A new log for ``reference`` with the run's ``header`` attrs; an existing one only if ``overwrite``.

        Parameters
        ----------
        path : str or pathlib.Path
            The log file (its folder is created).
        reference : ndarray, shape (N,) or (N, k)
            Reference y_d, in m.
        header : dict
            The run's attrs (see the module docstring); ``format``, ``n_samples``, ``n_axes``,
            ``reference_sha256``, ``created`` and ``log_id`` are added, and ``axis_names`` is
            checked (k > 1) or dropped (k = 1).
        overwrite : bool, optional
            Replace an existing log and journal (default False: refuse).

        Returns
        -------
        IlcLog
            The new log, open with its lock held.

        Raises
        ------
        NanoposError
            If the log or its journal exists (without ``overwrite``), another run holds the lock,
            ``axis_names`` does not fit the reference, or a write fails.
        """
        path = Path(path)
        require(not path.is_dir(), f"{path} is a folder; give the log a file name")
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise NanoposError(f"{path.parent}: cannot create the log's folder ({_why(exc)})") from None
        lock = _Lock(path).acquire()
        try:
            jp = journal_path(path)
            if not overwrite and path.exists():
                raise NanoposError(f"{path}: log exists; pass overwrite=True (--force) or resume it")
            if not overwrite and jp.exists():
                raise NanoposError(f"{jp}: the journal of an earlier run exists; resume it or pass overwrite=True "
                                   "(--force)")
            ref = np.asarray(reference, dtype=float)
            k = 1 if ref.ndim == 1 else int(ref.shape[1])
            header = {"format": LOG_FORMAT, **header, "n_samples": int(ref.shape[0]),
                      "n_axes": k, "reference_sha256": array_sha256(ref),
                      "created": _dt.datetime.now(_dt.timezone.utc).isoformat(), "log_id": uuid.uuid4().hex}
            if k > 1:
                names = header.get("axis_names") or (["X", "Y"] if k == 2 else [f"axis {j}" for j in range(k)])
                require(len(names) == k and all(isinstance(x, str) and x for x in names),
                        f"axis_names must name the reference's {k} columns, got {names!r}")
                header["axis_names"] = [str(x) for x in names]
            else:
                header.pop("axis_names", None)
            try:
                journal = _Journal.create(jp, header, ref)
                h5 = _H5.create(path, ref, header)
            except OSError as exc:
                raise NanoposError(f"{path}: log write failed: {_why(exc)}; 0 iterations are in the log") from None
            _fsync_dir(path)
            return cls(path, lock, h5, journal, [])
        except BaseException:
            lock.release()
            raise

    @classmethod
    def open(cls, path: str | Path, check: Callable[[dict], None] | None = None) -> "IlcLog":
        """Lock an existing log, ``check`` its header (e.g. the run's identity), verify and repair it.

        Parameters
        ----------
        path : str or pathlib.Path
            The log file.
        check : callable, optional
            Called with the header dict before anything is repaired; raises to refuse the log.

        Returns
        -------
        IlcLog
            The log, open for appending, its repairs in :attr:`notes`.

        Raises
        ------
        NanoposError
            If another run holds the lock, the file is not a nanopos ILC log, or it is unreadable
            and has no intact journal.
        """
        path = Path(path)
        lock = _Lock(path).acquire()
        try:
            h5, journal, notes = _reconcile(path, check)
            return cls(path, lock, h5, journal, notes)
        except BaseException:
            lock.release()
            raise

    def history(self, memory: int) -> tuple[list, list, list, str | dict]:
        """The last ``memory`` inputs and errors, every RMS value and the last rig state."""
        j = self.rows
        rows = [self.h5.read_row(i) for i in range(max(0, j - memory), j)]
        rms = [float(v) for v in self.h5.f["rms_error"][:j]]
        return [r.u for r in rows], [r.e for r in rows], rms, rows[-1].state if rows else ""

    @property
    def active_columns(self) -> list[str]:
        """Names of the constraint flags logged per iteration (empty for laws without limits)."""
        if self._columns is None:
            self._columns = list(self.header.get("constraints/active_columns") or [])
        return self._columns

    def append(self, u, e, y, rms, state, active=None) -> None:
        """Log one iteration: journal record (fsync'd) first, then the HDF5 row.

        ``active``: the constraint flags (one per :attr:`active_columns`) of a constrained law.

        Parameters
        ----------
        u, e, y : array_like, shape (N,) or (N, k)
            ILC input applied, error y_d - y and measured output, in m.
        rms : float
            RMS error, in m.
        state : str or dict or None
            The rig's state after the iteration (as :func:`make_row`).
        active : array_like, shape (L,), optional
            The constraint flags; None (default): all 0 for a log with constraint columns.

        Raises
        ------
        NanoposError
            If the flags do not fit the log's columns or a write fails (the message says how many
            iterations are in the log).
        """
        cols = self.active_columns
        if cols and active is None:
            active = np.zeros(len(cols), "u1")
        require(not (active is not None and not cols), f"{self.path}: this log records no constraint flags")
        row = make_row(u, e, y, rms, state, active)
        require(row.active is None or row.active.shape == (len(cols),),
                f"{self.path}: {len(cols)} constraint flags expected per iteration, got {np.shape(active)}")
        j = self.rows
        try:
            self.journal.append(row)
        except OSError as exc:
            raise NanoposError(f"{self.path}: log write failed: {_why(exc)}; {j} iterations are in the log "
                               "(resume it once there is space)") from None
        try:
            self.h5.append(row)
        except (OSError, RuntimeError) as exc:
            raise NanoposError(f"{self.path}: log write failed: {_why(exc)}; {j + 1} iterations are in the log "
                               f"(its journal {self.journal.path.name}; resume it once there is space)") from None

    def close(self) -> None:
        for close in (self.h5.close, self.journal.close, self._lock.release):
            try:
                close()
            except Exception:  # noqa: BLE001 - best effort
                pass


# ============================================================================ resume: verify and repair
def _rebuild(path: Path, header: dict, reference: np.ndarray, rows: Iterable[Row], source: str) -> None:
    """A new HDF5 file from ``rows`` (written to ``LOG.rebuild``, renamed over ``path`` only when complete).

    On any failure the temporary file is removed and ``path`` is left byte for byte as it was.
    """
    tmp = path.with_name(path.name + ".rebuild")
    try:
        h5 = _H5.create(tmp, np.asarray(reference, dtype=float), header)
        try:
            for row in rows:
                h5.append(row)
        except BaseException:
            h5.close()
            raise
        h5.finish()
        os.replace(tmp, path)
        _fsync_dir(path)
    except BaseException as exc:
        _discard(tmp, exc, f"{path}: cannot repair the log from {source} ({_why(exc)}); the log and its journal "
                           "are unchanged")


def _discard(tmp: Path, exc: BaseException, message: str) -> None:
    """Remove the temporary file ``tmp`` and re-raise ``exc`` (a NanoposError, interrupt or exit as it
    is; any other error as one NanoposError line ``message``).  Called from an ``except`` block."""
    try:
        tmp.unlink(missing_ok=True)
    except OSError:
        pass
    if isinstance(exc, NanoposError) or not isinstance(exc, Exception):
        raise exc
    raise NanoposError(message) from None


def _rewrite_journal(path: Path, h5: _H5) -> _Journal:
    """A journal rewritten from the (verified) HDF5 rows, renamed over ``LOG.journal``."""
    jp = journal_path(path)
    tmp = jp.with_name(jp.name + ".tmp")
    try:
        _Journal.create(tmp, h5.header, h5.reference, (h5.read_row(j) for j in range(h5.rows))).close()
        os.replace(tmp, jp)
        _fsync_dir(jp)
    except BaseException as exc:
        _discard(tmp, exc, f"{path}: cannot rewrite the journal {jp.name} ({_why(exc)})")
    scan = _scan(jp)
    require(scan is not None and scan.count == h5.rows, f"{jp}: the rewritten journal does not read back")
    return _Journal.attach(scan)


def _sync_journal(path: Path, h5: _H5, scan: _Scan | None) -> _Journal:
    """The journal open for appending, holding exactly the HDF5 file's rows."""
    if scan is None:
        return _rewrite_journal(path, h5)
    journal = _Journal.attach(scan)
    try:
        for j in range(scan.count, h5.rows):       # rows the journal lost (damaged journal tail)
            journal.append(h5.read_row(j))
    except BaseException:
        journal.close()
        raise
    return journal


def _reconcile(path: Path, check: Callable[[dict], None] | None) -> tuple[_H5, _Journal, list[str]]:
    """Verify the log and repair it where needed; the HDF5 file is never changed in place by a repair.

    A repair writes the intact rows (the HDF5 file's verified prefix and what the journal holds
    beyond it) into a new file that replaces the log only once it is complete.
    """
    jp = journal_path(path)
    probe = _probe(path)
    if probe.status == "refuse":
        raise NanoposError(probe.why)
    scan = _scan(jp)
    notes: list[str] = []
    if probe.status != "ok":
        if scan is None:
            raise NanoposError(f"{path}: {probe.why}, and there is no intact journal {jp.name} to rebuild it from")
        if check is not None:
            check(scan.header)
        _rebuild(path, scan.header, scan.reference, scan.rows(), jp.name)
        notes.append(f"{path}: {probe.why}; rebuilt from {jp.name}: {scan.count} iterations recovered")
        h5 = _open_checked(path, writable=True)
        try:
            return h5, _Journal.attach(scan), notes
        except BaseException:
            h5.close()
            raise
    header = dict(probe.header)
    if check is not None:
        check(header)
    if scan is not None and scan.header.get("log_id") != header.get("log_id"):
        notes.append(f"{jp}: belongs to another log; rewritten from {path.name}")
        scan = None
    k, stored = probe.verified, probe.stored
    kj = scan.count if scan is not None else 0
    if k < stored or kj > k:
        src = _open_checked(path, writable=False)
        try:
            rows = itertools.chain((src.read_row(j) for j in range(k)), scan.rows(k) if kj > k else ())
            _rebuild(path, header, src.reference, rows, f"its intact rows{f' and {jp.name}' if kj > k else ''}")
        finally:
            src.close()
        if kj <= k:
            notes.append(f"{path}: iteration {k} failed its checksum or was incomplete; kept the {k} intact "
                         f"iterations before it ({stored - k} dropped)")
        else:
            what = (f"iteration {k} failed its checksum or was incomplete" if k < stored
                    else f"{kj - k} iteration(s) had reached only the journal")
            notes.append(f"{path}: {what}; restored from {jp.name}: {kj} iterations kept")
    h5 = _open_checked(path, writable=True)
    try:
        return h5, _sync_journal(path, h5, scan), notes
    except OSError as exc:
        h5.close()
        raise NanoposError(f"{path}: cannot bring the journal {jp.name} up to date ({_why(exc)})") from None
    except BaseException:
        h5.close()
        raise
