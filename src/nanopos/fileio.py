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
holds the one reader of HDF5-based files (MATLAB v7.3 ``.mat`` included) that the
identification and ILC readers share.
"""

from __future__ import annotations

import errno
import os
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator

from nanopos.errors import NanoposError

#: Most values (over all datasets) read from one HDF5/MAT file: 2e8 float64 = 1.6 GB.
MAX_HDF5_VALUES = 200_000_000


def check_writable(path: str | Path, overwrite: bool, flag: str = "--force") -> Path:
    """Return ``path`` as a Path; refuse an existing file unless ``overwrite``, and any folder."""
    p = Path(path)
    if p.is_dir():
        raise NanoposError(f"{p} is a folder, not a file")
    if p.exists() and not overwrite:
        raise NanoposError(f"{p} exists; choose another name or pass {flag} to overwrite it")
    return p


def default_permissions(path: str | Path) -> None:
    """Give ``path`` the permissions a plain ``open()`` would (0666 less the umask), not mkstemp's 0600."""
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

    Raises
    ------
    NanoposError
        The target exists (``overwrite=False``), is a folder, or an OS error (disk full,
        file-size limit, ...) stopped the write; the previous file is kept intact.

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
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    with atomic_path(path, overwrite, flag) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return Path(path)


def write_bytes_atomic(path: str | Path, data: bytes, overwrite: bool = True, flag: str = "--force") -> Path:
    """Write ``data`` to ``path`` atomically."""
    with atomic_path(path, overwrite, flag) as tmp:
        tmp.write_bytes(data)
    return Path(path)


def save_figure_atomic(fig, path: str | Path, overwrite: bool = True, flag: str = "--force", **savefig_kw) -> Path:
    """Save a matplotlib Figure atomically (the format follows the file's extension)."""
    p = Path(path)
    savefig_kw.setdefault("format", p.suffix.lstrip(".") or "png")
    with atomic_path(p, overwrite, flag) as tmp:
        fig.savefig(tmp, **savefig_kw)
    return p


# ============================================================================ reading
def read_hdf5_numeric(path: str | Path, attr_names=()) -> tuple[dict, dict]:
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
        Not a readable HDF5 file, or more than :data:`MAX_HDF5_VALUES` values in all.
    """
    import h5py
    import numpy as np

    names = set(attr_names)
    cols: dict = {}
    attrs: dict = {}
    try:
        fh = h5py.File(path, "r")
    except OSError as exc:
        raise NanoposError(f"{path}: not a readable HDF5 file ({str(exc).splitlines()[0]})") from None
    total = [0]

    def visit(name, obj):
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

    with fh:
        try:
            for k, v in fh.attrs.items():
                if k in names and np.size(v) == 1:
                    attrs[k] = v
            fh.visititems(visit)
        except OSError as exc:
            raise NanoposError(f"{path}: damaged HDF5 file ({str(exc).splitlines()[0]})") from None
    return cols, attrs


def _matlab_numeric(obj) -> bool:
    """False for MATLAB v7.3 char and logical arrays (stored as integers, not signals)."""
    cls = obj.attrs.get("MATLAB_class")
    if cls is None:
        return True
    cls = cls.decode() if isinstance(cls, bytes) else str(cls)
    return cls not in ("char", "logical", "cell", "struct")
