"""Safe file writing shared by every module that saves something (logs, models, plots, caches).

A file is written to a temporary name in the same folder and only then put in place, so an
interrupted write never leaves a truncated file and never destroys the previous version.

* ``overwrite=True``: the temporary file is renamed over the target (atomic replace);
* ``overwrite=False``: the temporary file is hard-linked to the target name, which fails if
  the name exists (create-exclusive): of several concurrent writers of one output exactly
  one succeeds, the others get a one-line :class:`~nanopos.errors.NanoposError`.  Where the
  file system has no hard links, the name is claimed with ``O_CREAT | O_EXCL`` instead.

An OS error while writing (disk full, file-size limit, permission, read-only file system)
ends in one line naming the file; the previous file is left as it was.  The module also
holds the one reader of HDF5-based files (MATLAB v7.3 ``.mat`` included) and the one reader of
CSV records (:func:`read_csv_table`) that the identification and ILC readers share.
"""

from __future__ import annotations

import csv
import errno
import io
import os
import re
import time
import tempfile
import warnings
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

import numpy as np

from nanopos.errors import NanoposError

#: Most values (over all datasets) read from one HDF5/MAT file: 2e8 float64 = 1.6 GB.
MAX_HDF5_VALUES = 200_000_000
#: Most objects (groups, datasets) visited in one HDF5/MAT file, and the most seconds spent on one:
#: a damaged file whose B-tree loops back on itself ends in one error line instead of a hang.
MAX_HDF5_OBJECTS = 100_000
HDF5_READ_SECONDS = 60.0


def check_writable(path: str | Path, overwrite: bool, flag: str = "--force") -> Path:
    """Return ``path`` as a Path; refuse an existing file unless ``overwrite``, and any folder.

    Parameters
    ----------
    path : str or pathlib.Path
        The target file.
    overwrite : bool
        Accept an existing file.
    flag : str
        The option that allows overwriting, named in the message.

    Returns
    -------
    pathlib.Path
        ``path``.

    Raises
    ------
    NanoposError
        If ``path`` is a folder, or exists and ``overwrite`` is False.
    """
    p = Path(path)
    if p.is_dir():
        raise NanoposError(f"{p} is a folder, not a file")
    if p.exists() and not overwrite:
        raise NanoposError(f"{p} exists; choose another name or pass {flag} to overwrite it")
    return p


def default_permissions(path: str | Path) -> None:
    """Give ``path`` the permissions a plain ``open()`` would (0666 less the umask), not mkstemp's 0600.

    Parameters
    ----------
    path : str or pathlib.Path
        The file.
    """
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(path, 0o666 & ~umask)


def _os_error(p: Path, exc: OSError) -> NanoposError:
    """One line for an OS error while writing ``p`` (the previous file is untouched)."""
    if exc.errno in (errno.ENOSPC, errno.EDQUOT):
        why = "no space left on the device"
    elif exc.errno == errno.EFBIG:
        why = "file too large (file-size limit reached)"
    else:
        text = str(exc.strerror or exc).strip().splitlines()
        why = text[0] if text else type(exc).__name__
    return NanoposError(f"cannot write {p}: {why}; the previous file, if any, is unchanged")


def _fsync(path: str) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _place(tmp: str, p: Path, overwrite: bool, flag: str) -> None:
    """Put the finished ``tmp`` at ``p``: atomic replace, or create-exclusive without ``overwrite``."""
    if overwrite:
        os.replace(tmp, p)
        return
    exists = NanoposError(f"{p} exists; choose another name or pass {flag} to overwrite it")
    try:
        os.link(tmp, p)
    except FileExistsError:
        raise exists from None
    except OSError as exc:
        if exc.errno not in (errno.EPERM, errno.ENOTSUP, errno.EOPNOTSUPP, errno.EXDEV, errno.EMLINK, errno.ENOSYS):
            raise
        try:  # no hard links here: claim the name exclusively, then replace the empty placeholder
            os.close(os.open(p, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o600))
        except FileExistsError:
            raise exists from None
        try:
            os.replace(tmp, p)
        except BaseException:
            _discard(str(p))         # our own empty placeholder, never someone else's file
            raise
        return
    os.unlink(tmp)


@contextmanager
def atomic_path(path: str | Path, overwrite: bool = True, flag: str = "--force") -> Iterator[Path]:
    """Yield a temporary path beside ``path``; put it at ``path`` if the block succeeds.

    Parameters
    ----------
    path : str or Path
        The target file.
    overwrite : bool
        Replace an existing file (atomic rename); if False the target is created
        exclusively and an existing one (even one created meanwhile) is refused.
    flag : str
        The option that allows overwriting, named in the message.

    Yields
    ------
    pathlib.Path
        The temporary file to write (in the target's folder); removed if the block fails.

    Raises
    ------
    NanoposError
        The target exists (``overwrite=False``), is a folder, or an OS error (disk full,
        file-size limit, ...) stopped the write; the previous file is kept intact.

    Examples
    --------
    >>> with atomic_path("log.h5", overwrite=False) as tmp:   # doctest: +SKIP
    ...     with h5py.File(tmp, "w") as h: ...
    """
    p = check_writable(path, overwrite, flag)
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=p.parent, prefix=f".{p.stem}.", suffix=p.suffix or ".tmp")
    except OSError as exc:
        raise _os_error(p, exc) from None
    os.close(fd)
    try:
        yield Path(tmp)
        default_permissions(tmp)
        _fsync(tmp)
        _place(tmp, p, overwrite, flag)
    except OSError as exc:
        _discard(tmp)
        raise _os_error(p, exc) from None
    except BaseException:
        _discard(tmp)
        raise


def _discard(tmp: str) -> None:
    try:
        os.unlink(tmp)
    except FileNotFoundError:
        pass


def write_text_atomic(path: str | Path, text: str, overwrite: bool = True, flag: str = "--force") -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically.

    Parameters
    ----------
    path : str or pathlib.Path
        The target file.
    text : str
        The contents.
    overwrite : bool
        Replace an existing file (atomic rename); if False an existing one is refused.
    flag : str
        The option that allows overwriting, named in the message.

    Returns
    -------
    pathlib.Path
        ``path``.

    Raises
    ------
    NanoposError
        The target exists (``overwrite=False``), is a folder, or an OS error (disk full,
        file-size limit, ...) stopped the write; the previous file is kept intact.
    """
    with atomic_path(path, overwrite, flag) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return Path(path)


def write_bytes_atomic(path: str | Path, data: bytes, overwrite: bool = True, flag: str = "--force") -> Path:
    """Write ``data`` to ``path`` atomically.

    Parameters
    ----------
    path : str or pathlib.Path
        The target file.
    data : bytes
        The contents.
    overwrite : bool
        Replace an existing file (atomic rename); if False an existing one is refused.
    flag : str
        The option that allows overwriting, named in the message.

    Returns
    -------
    pathlib.Path
        ``path``.

    Raises
    ------
    NanoposError
        The target exists (``overwrite=False``), is a folder, or an OS error (disk full,
        file-size limit, ...) stopped the write; the previous file is kept intact.
    """
    with atomic_path(path, overwrite, flag) as tmp:
        tmp.write_bytes(data)
    return Path(path)


def save_figure_atomic(fig, path: str | Path, overwrite: bool = True, flag: str = "--force", **savefig_kw) -> Path:
    """Save a matplotlib Figure atomically (the format follows the file's extension).

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure.
    path : str or pathlib.Path
        The target file.
    overwrite : bool
        Replace an existing file (atomic rename); if False an existing one is refused.
    flag : str
        The option that allows overwriting, named in the message.
    **savefig_kw
        Keyword arguments of ``Figure.savefig`` (``format`` defaults to the extension, else png).

    Returns
    -------
    pathlib.Path
        ``path``.

    Raises
    ------
    NanoposError
        The target exists (``overwrite=False``), is a folder, or an OS error (disk full,
        file-size limit, ...) stopped the write; the previous file is kept intact.
    """
    p = Path(path)
    savefig_kw.setdefault("format", p.suffix.lstrip(".") or "png")
    with atomic_path(p, overwrite, flag) as tmp:
        fig.savefig(tmp, **savefig_kw)
    return p


# ============================================================================ HDF5 writing
class GuardedFile(io.RawIOBase):
    """A file object for h5py's ``fileobj`` driver that never lets an OS error reach HDF5.

    The first failing write (disk full, file-size limit) is kept in :attr:`error` and every
    later write, truncate and seek is accepted without effect: the HDF5 library stays in a
    consistent state and can close the file, and the caller checks :attr:`error` after each
    flush.  (Given a failed write, HDF5 itself leaves its error state behind and the
    interpreter crashes at exit.)
    """

    def __init__(self, path: str | Path, mode: str):
        """Open ``path`` unbuffered.

        Parameters
        ----------
        path : str or pathlib.Path
            The file.
        mode : str
            Binary mode of :func:`open` (e.g. ``"r+b"``).
        """
        super().__init__()
        self._f = open(path, mode, buffering=0)
        self.error: OSError | None = None

    def readable(self) -> bool:
        return True

    def writable(self) -> bool:
        return True

    def seekable(self) -> bool:
        return True

    def fileno(self) -> int:
        return self._f.fileno()

    def _fail(self, exc: OSError) -> None:
        if self.error is None:
            self.error = exc

    def seek(self, offset: int, whence: int = 0) -> int:
        """Move to ``offset``; an OS error is kept in :attr:`error`, not raised.

        Parameters
        ----------
        offset : int
            Position [bytes], relative to ``whence``.
        whence : int
            0: from the start, 1: from the current position, 2: from the end.

        Returns
        -------
        int
            The new position [bytes] (``offset`` after a failure).
        """
        try:
            return self._f.seek(offset, whence)
        except OSError as exc:
            self._fail(exc)
            return offset

    def tell(self) -> int:
        return self._f.tell()

    def readinto(self, b) -> int:
        return self._f.readinto(b)

    def _write_all(self, view: memoryview) -> None:
        while len(view):
            n = self._f.write(view)
            if not n:
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
            view = view[n:]

    def write(self, b) -> int:
        view = memoryview(b).cast("B")
        if self.error is None:
            try:
                self._write_all(view)
            except OSError as exc:
                self._fail(exc)
        return len(view)

    def truncate(self, size: int | None = None) -> int:
        if self.error is None:
            try:
                return self._f.truncate(size)
            except OSError as exc:
                self._fail(exc)
        return self.tell() if size is None else size

    def flush(self) -> None:
        pass        # unbuffered

    def sync(self) -> None:
        if self.error is None:
            try:
                os.fsync(self._f.fileno())
            except OSError as exc:
                self._fail(exc)

    def close(self) -> None:
        try:
            self._f.close()
        except OSError:
            pass
        super().close()


def write_hdf5_guarded(tmp: str | Path, fill) -> None:
    """Create the HDF5 file ``tmp`` through a :class:`GuardedFile` and call ``fill(h5py.File)``.

    The file is closed before this returns; the first OS error of any write (disk full,
    file-size limit) is raised then as that ``OSError`` (``atomic_path`` turns it into one line
    and removes the temporary file).  HDF5 never sees the failing write, so it cannot crash.

    Parameters
    ----------
    tmp : str or pathlib.Path
        The (existing, e.g. from :func:`atomic_path`) file to write.
    fill : callable
        ``fill(h5py.File)`` writes the contents.

    Raises
    ------
    OSError
        The first OS error of a write.
    """
    import h5py

    gf = GuardedFile(tmp, "r+b")
    try:
        h = h5py.File(gf, "w")
        try:
            fill(h)
        finally:
            try:
                h.close()
            except Exception:
                if gf.error is None:
                    raise
    except Exception:
        if gf.error is None:
            raise
    finally:
        gf.close()
    if gf.error is not None:
        raise gf.error


# ============================================================================ reading
def _first_line(exc: BaseException) -> str:
    text = str(exc).strip().strip("'\"").splitlines()
    return text[0] if text else type(exc).__name__


def hdf5_damaged(path: str | Path, exc: BaseException) -> NanoposError:
    """One line for an h5py failure while reading ``path`` (a damaged HDF5 or MAT v7.3 file).

    Parameters
    ----------
    path : str or pathlib.Path
        The file.
    exc : BaseException
        The h5py failure (its first line is quoted).

    Returns
    -------
    NanoposError
        The error to raise.
    """
    return NanoposError(f"{path}: damaged HDF5 file ({_first_line(exc)})")


@contextmanager
def reading_hdf5(path: str | Path) -> Iterator[None]:
    """Turn any h5py failure (OSError, KeyError, ValueError, RuntimeError, ...) into one line.

    HDF5 reports damage (a bad object header, a B-tree signature, an unknown object type,
    "insufficient precision") as any of these; a :class:`NanoposError` passes unchanged.

    Parameters
    ----------
    path : str or pathlib.Path
        The file being read (named in the message).

    Yields
    ------
    None
        Context manager: the block reads the file.

    Raises
    ------
    NanoposError
        For any h5py failure inside the block.
    """
    try:
        yield
    except NanoposError:
        raise
    except (OSError, KeyError, ValueError, RuntimeError, TypeError, IndexError, AttributeError,
            OverflowError, SystemError) as exc:
        raise hdf5_damaged(path, exc) from None


def open_hdf5_readonly(path):
    """``h5py.File(path, "r")``, or one-line :class:`NanoposError` for an unreadable or damaged file.

    Parameters
    ----------
    path : str or pathlib.Path
        The file.

    Returns
    -------
    h5py.File
        Open for reading.

    Raises
    ------
    NanoposError
        If the file is not a readable HDF5 file or is damaged.
    """
    import h5py

    try:
        return h5py.File(path, "r")
    except OSError as exc:
        raise NanoposError(f"{path}: not a readable HDF5 file ({_first_line(exc)})") from None
    except Exception as exc:
        raise hdf5_damaged(path, exc) from None


_CHILD_CODE = ("import sys\n"
               "sys.path.insert(0, sys.argv[1])\n"
               "from nanopos.fileio import _hdf5_child_main\n"
               "_hdf5_child_main(sys.argv[2], sys.argv[3], sys.argv[4:])\n")


def _hdf5_child_main(path: str, out: str, names: list[str]) -> None:
    """Child side of :func:`read_hdf5_numeric`: read, save the arrays to ``out`` (npz), one status line."""
    import json
    import sys

    import numpy as np

    try:
        cols, attrs = _read_hdf5_numeric_here(path, names)
        keys, index, arrays = list(cols), {}, {}
        for k in keys:                       # a base-name alias shares its array: stored once
            j = index.setdefault(id(cols[k]), len(index))
            arrays.setdefault(f"c{j}", cols[k])
        which = [index[id(cols[k])] for k in keys]
        akeys = list(attrs)
        for i, k in enumerate(akeys):
            a = np.asarray(attrs[k])
            arrays[f"a{i}"] = a if a.dtype.kind in "fiubSU" else np.asarray(str(attrs[k]))
        with open(out, "wb") as fh:
            np.savez(fh, **arrays)
        status = {"status": "ok", "cols": keys, "which": which, "attrs": akeys}
    except NanoposError as exc:
        status = {"status": "error", "why": str(exc)}
    except Exception as exc:  # noqa: BLE001 - any failure of the reader: a damaged file
        status = {"status": "error", "why": str(hdf5_damaged(path, exc))}
    sys.stdout.write("\nNPHDF5 " + json.dumps(status) + "\n")
    sys.stdout.flush()
    os._exit(0)          # skip HDF5's teardown of a damaged file


def _hdf5_child_seconds(path: Path) -> float:
    """Time bound [s] for reading ``path`` in the child: ``NANOPOS_HDF5_TIMEOUT`` (default
    :data:`HDF5_READ_SECONDS`) plus 1 s per 20 MB."""
    try:
        base = float(os.environ.get("NANOPOS_HDF5_TIMEOUT", HDF5_READ_SECONDS))
    except ValueError:
        base = HDF5_READ_SECONDS
    try:
        size = path.stat().st_size
    except OSError:
        size = 0
    return base + size / 20e6


def read_hdf5_numeric(path: str | Path, attr_names=()) -> tuple[dict, dict]:
    """Every real numeric dataset of an HDF5 file, read in a child process with a time bound.

    A damaged file can make one h5py call spin without returning; the child is stopped after
    :func:`_hdf5_child_seconds` and the file refused in one line.  The arrays come back through
    an ``.npz`` file in a private temporary folder (read with ``allow_pickle=False``).  Same
    parameters, returns and errors as :func:`_read_hdf5_numeric_here`.

    Parameters
    ----------
    path : str or Path
        The file (checked to be a regular file by the caller).
    attr_names : iterable of str
        Scalar attributes to collect (e.g. sample-rate names); the root's win over a group's.

    Returns
    -------
    cols : dict of str to ndarray
        Float arrays keyed by dataset path (``run1/u``) and by base name (``u``, first wins).
    attrs : dict of str to object
        The collected scalar attributes, as stored.

    Raises
    ------
    NanoposError
        Not a readable HDF5 file, a damaged one, too many values or objects, reading took
        too long, or the child process could not be started.
    """
    import json
    import subprocess
    import sys

    import numpy as np

    p = Path(path)
    limit = _hdf5_child_seconds(p)
    root = str(Path(__file__).resolve().parents[1])
    with tempfile.TemporaryDirectory(prefix="nanopos-h5-") as d:
        out = os.path.join(d, "cols.npz")
        try:
            done = subprocess.run([sys.executable, "-c", _CHILD_CODE, root, str(p), out, *map(str, attr_names)],
                                  stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                                  timeout=limit, check=False)
        except subprocess.TimeoutExpired:
            raise NanoposError(f"{p}: damaged HDF5 file (HDF5 did not finish reading it in {limit:.0f} s)") from None
        except OSError as exc:
            raise NanoposError(f"{p}: cannot start a process to read it ({_first_line(exc)})") from None
        lines = [ln for ln in done.stdout.decode(errors="replace").splitlines() if ln.startswith("NPHDF5 ")]
        if not lines:
            raise NanoposError(f"{p}: damaged HDF5 file (the reader failed, exit status {done.returncode})")
        status = json.loads(lines[-1][len("NPHDF5 "):])
        if status["status"] != "ok":
            raise NanoposError(status["why"])
        with np.load(out, allow_pickle=False) as z:
            arrays = {j: z[f"c{j}"] for j in set(status["which"])}
            cols = {k: arrays[j] for k, j in zip(status["cols"], status["which"])}
            attrs = {k: z[f"a{i}"][()] for i, k in enumerate(status["attrs"])}
    return cols, attrs


def _read_hdf5_numeric_here(path: str | Path, attr_names=()) -> tuple[dict, dict]:
    """Every real numeric dataset of an HDF5 file (MATLAB v7.3 ``.mat`` files are HDF5).

    Parameters
    ----------
    path : str or Path
        The file (checked to be a regular file by the caller).
    attr_names : iterable of str
        Scalar attributes to collect (e.g. sample-rate names); the root's win over a group's.

    Returns
    -------
    cols : dict of str to ndarray
        Float arrays keyed by dataset path (``run1/u``) and by base name (``u``, first wins).
    attrs : dict of str to object
        The collected scalar attributes, as stored.

    Raises
    ------
    NanoposError
        Not a readable HDF5 file, a damaged one (any h5py error while reading: one line naming
        the file), more than :data:`MAX_HDF5_VALUES` values in all, or more than
        :data:`MAX_HDF5_OBJECTS` objects / :data:`HDF5_READ_SECONDS` seconds of reading.
    """
    import h5py
    import numpy as np

    names = set(attr_names)
    cols: dict = {}
    attrs: dict = {}
    fh = open_hdf5_readonly(path)
    total = [0]
    visited = [0]
    deadline = time.monotonic() + HDF5_READ_SECONDS

    def visit(name, obj):
        visited[0] += 1
        if visited[0] > MAX_HDF5_OBJECTS or time.monotonic() > deadline:
            raise NanoposError(f"{path}: damaged HDF5 file (more than {MAX_HDF5_OBJECTS} objects or "
                               f"{HDF5_READ_SECONDS:g} s to read; its index may loop)")
        if isinstance(obj, h5py.Dataset) and obj.dtype.kind in "fiu" and _matlab_numeric(obj):
            total[0] += int(obj.size)
            if total[0] > MAX_HDF5_VALUES:
                raise NanoposError(f"{path}: holds more than {MAX_HDF5_VALUES:.0e} values; too large to read")
            arr = np.asarray(obj[()], dtype=float)
            cols[name] = arr
            cols.setdefault(name.rsplit("/", 1)[-1], arr)
        for k, v in obj.attrs.items():
            if k in names and np.size(v) == 1:
                attrs.setdefault(k, v)

    with reading_hdf5(path):
        with fh:
            for k, v in fh.attrs.items():
                if k in names and np.size(v) == 1:
                    attrs[k] = v
            fh.visititems(visit)
    return cols, attrs


def _matlab_numeric(obj) -> bool:
    """False for MATLAB v7.3 char and logical arrays (stored as integers, not signals)."""
    cls = obj.attrs.get("MATLAB_class")
    if cls is None:
        return True
    cls = cls.decode() if isinstance(cls, bytes) else str(cls)
    return cls not in ("char", "logical", "cell", "struct")


def json_safe(o):
    """``o`` with numpy values made plain Python, tuples made lists and every non-finite float.

    Non-finite floats (nan, inf) become ``None`` (JSON has no NaN or infinity) and complex
    numbers ``{"re": ..., "im": ...}``; other objects are returned as they are (a
    ``json.dumps`` ``default=`` decides on them).

    Parameters
    ----------
    o : object
        Value to convert (dicts, lists and tuples recursively).

    Returns
    -------
    object
        The JSON-safe value.
    """
    import math

    import numpy as np

    if isinstance(o, dict):
        return {k: json_safe(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [json_safe(v) for v in o]
    if isinstance(o, np.ndarray):
        return json_safe(o.tolist())
    if isinstance(o, (np.floating, np.integer, np.bool_)):
        return json_safe(o.item())
    if isinstance(o, complex):
        return {"re": json_safe(o.real), "im": json_safe(o.imag)}
    if isinstance(o, float) and not math.isfinite(o):
        return None
    return o


# --------------------------------------------------------------------------- CSV records

_META_LINES = re.compile(r"^[ \t]*#[ \t]*([A-Za-z_][A-Za-z0-9_]*)[ \t]*[=:][ \t]*(.*?)[ \t]*\r?$", re.MULTILINE)


@dataclass(frozen=True)
class CsvTable:
    """The columns and ``# key = value`` comment lines of a CSV record (:func:`read_csv_table`).

    Attributes
    ----------
    path : pathlib.Path
        The file read (named in every error).
    header : tuple of str
        The column names, in file order (empty for a file without a header row, whose columns
        are named ``"1"``, ``"2"``, ...).
    columns : dict of str to ndarray
        Column name -> samples, each a float64 array of shape (N,) (N >= 1 data rows).
    meta : dict of str to str
        ``# key = value`` (or ``# key: value``) comment lines anywhere in the file, the key in
        lower case, the value as written (the last line wins where a key repeats).
    """

    path: Path
    header: tuple[str, ...]
    columns: dict[str, np.ndarray]
    meta: dict[str, str]

    def number(self, *keys: str) -> float | None:
        """The first of ``keys`` present in :attr:`meta` as a float, or None if none is present.

        Parameters
        ----------
        *keys : str
            Comment keys to look for, in order (e.g. ``"fs_hz", "fs"``; case is ignored).

        Returns
        -------
        float or None
            The value of the first key found.

        Raises
        ------
        NanoposError
            If that value is not a number (one line quoting the comment).
        """
        for key in keys:
            value = self.meta.get(key.lower())
            if value is not None:
                try:
                    return float(value)
                except ValueError:
                    raise NanoposError(f"{self.path}: bad '# {key} = ...' comment: '{value}' "
                                       "is not a number") from None
        return None


def read_csv_table(path: str | Path, header_optional: bool = False, ignore_case: bool = False) -> CsvTable:
    """Read a CSV record: comment lines, one header row of column names, rows of numbers.

    Lines starting with ``#`` are comments; ``# key = value`` ones are kept as metadata (e.g.
    ``# fs_hz = 10000``); blank lines are skipped; the numbers are parsed by
    :func:`numpy.loadtxt` (comma separated, ``"``-quoted fields allowed, a UTF-8 byte-order
    mark ignored).  Column names must be non-empty and distinct (ignoring case with
    ``ignore_case``: the ILC reader matches signal names case-insensitively, so ``e,E`` would be
    ambiguous there).

    Parameters
    ----------
    path : str or pathlib.Path
        The file (the caller checks that it is a regular file of acceptable size).
    header_optional : bool
        Accept a file without a header row: if every field of the first row is a number, that
        row is data and the columns are named ``"1"``, ``"2"``, ... (``CsvTable.header`` empty).
    ignore_case : bool
        Refuse column names that differ only in case.

    Returns
    -------
    CsvTable
        Header, columns (float64) and comment metadata.

    Raises
    ------
    NanoposError
        One line naming the problem: not UTF-8 text, no header row, an empty or repeated
        column name, no data rows, or the first data row that cannot be read (data row number
        counted from 1 after the header, column, and file line).
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError:
        raise NanoposError(f"{p}: not a text CSV file (binary or not UTF-8)") from None
    lines = text.splitlines()
    meta = {m.group(1).lower(): m.group(2) for m in _META_LINES.finditer(text)}
    header_at = None
    for i, line in enumerate(lines):          # the preamble: comment lines and blank lines
        s = line.strip()
        if s and not s.startswith("#"):
            header_at = i
            break
    if header_at is None:
        raise NanoposError(f"{p}: no header row with column names (a row of comma-separated names, then "
                           "rows of numbers)")
    header = [h.strip() for h in next(csv.reader([lines[header_at].split("#", 1)[0]]))]
    named = not (header_optional and all(_is_number(h) for h in header))
    if named:
        _check_csv_header(p, header, ignore_case)
    else:                                  # no header row: the first row is data
        header, header_at = [str(j + 1) for j in range(len(header))], header_at - 1
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)           # numpy: "input contained no data"
            data = np.loadtxt(io.StringIO(text), delimiter=",", comments="#", skiprows=header_at + 1,
                              ndmin=2, dtype=float, quotechar='"')
    except ValueError:
        raise _csv_problem(p, lines, header_at, header) from None
    if data.size == 0:
        raise NanoposError(f"{p}: a header row but no data rows (needs at least one data row)")
    if data.shape[1] != len(header):
        raise _csv_problem(p, lines, header_at, header)
    columns = {h: data[:, j] for j, h in enumerate(header)}
    return CsvTable(p, tuple(header) if named else (), columns, meta)


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _check_csv_header(p: Path, header: list[str], ignore_case: bool) -> None:
    """Refuse empty and repeated column names (``t,e,e``; ``e,E`` too with ``ignore_case``)."""
    if not all(header):
        raise NanoposError(f"{p}: the header row has an empty column name: {','.join(header)}")
    seen: set[str] = set()
    for h in header:
        key = h.lower() if ignore_case else h
        if key in seen:
            raise NanoposError(f"{p}: column '{h}' appears twice in the header row ({','.join(header)}); "
                               "every column name must be unique" + (" (case is ignored)" if ignore_case else ""))
        seen.add(key)


def _csv_problem(p: Path, lines: list[str], header_at: int, header: list[str]) -> NanoposError:
    """The one-line error for the first data row :func:`numpy.loadtxt` could not read (rows counted
    from 1 after the header, comments and blank lines not counted; the file line in brackets)."""
    k, n_fields = 0, len(header)
    for i in range(header_at + 1, len(lines)):
        body = lines[i].split("#", 1)[0]
        if not body.strip():
            continue
        k += 1
        row = next(csv.reader([body]))
        if len(row) != n_fields:
            return NanoposError(f"{p}: data row {k} has {len(row)} fields, the header has {n_fields} "
                                f"(line {i + 1})")
        for j, v in enumerate(row):
            try:
                float(v)
            except ValueError:
                return NanoposError(f"{p}: non-numeric value in data row {k}, column {j + 1} ('{header[j]}'): "
                                    f"{v.strip()[:40]!r} (line {i + 1})")
    return NanoposError(f"{p}: unreadable CSV data")
