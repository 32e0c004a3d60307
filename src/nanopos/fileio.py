"""Safe file writing shared by every module that saves something (logs, models, plots, caches).

A file is written to a temporary name in the same folder and renamed over the target only
once it is complete, so an interrupted write never leaves a truncated file and never
destroys the previous version.  Overwriting is refused unless the caller allows it.
"""

from __future__ import annotations

import os
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator

from nanopos.errors import NanoposError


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


@contextmanager
def atomic_path(path: str | Path, overwrite: bool = True, flag: str = "--force") -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it over ``path`` if the block succeeds.

    >>> with atomic_path("log.h5", overwrite=False) as tmp:   # doctest: +SKIP
    ...     with h5py.File(tmp, "w") as h: ...
    """
    p = check_writable(path, overwrite, flag)
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=p.parent, prefix=f".{p.stem}.", suffix=p.suffix or ".tmp")
    except OSError as exc:
        raise NanoposError(f"cannot write {p}: {exc.strerror or exc}") from None
    os.close(fd)
    try:
        yield Path(tmp)
        default_permissions(tmp)
        os.replace(tmp, p)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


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
