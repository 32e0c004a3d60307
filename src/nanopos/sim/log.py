"""HDF5 logs of twin runs (written atomically; never overwriting without ``force``)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from nanopos.fileio import atomic_path


def save_hdf5(path: str | Path, result, attrs: dict | None = None, force: bool = False) -> Path:
    """Write an :class:`~nanopos.sim.experiments.ExperimentResult` to ``path`` (HDF5).

    Datasets (SI units, unit in each dataset's ``unit`` attribute): t, r, r_loop, u, y, y_true,
    current, voltage, power; file attributes: experiment name, metrics (JSON), limits (JSON)
    and ``attrs``.  Refuses to overwrite an existing file unless ``force``.
    """
    import h5py

    rec = result.record
    units = {"t": "s", "r": "m", "r_loop": "m", "u": "V", "y": "m", "y_true": "m", "current": "A",
             "voltage": "V", "power": "W"}
    from nanopos.fileio import GuardedFile as _GuardedFile

    p = Path(path)
    with atomic_path(p, overwrite=force, flag="--force") as tmp:
        # HDF5 writes through a guarded file object: a disk-full or file-size error is caught
        # here and raised as an OSError after the file is closed (atomic_path then removes the
        # temporary file and reports one line), instead of leaving HDF5 in a state that crashes
        # the interpreter at exit
        gf = _GuardedFile(tmp, "r+b")
        try:
            _write(h5py.File(gf, "w"), rec, units, result, attrs)
        finally:
            gf.close()
        if gf.error is not None:
            raise gf.error
    return p


def _write(h, rec, units: dict, result, attrs: dict | None) -> None:
    """The datasets and attributes of a twin-run log into the open HDF5 file ``h`` (closed after)."""
    with h:
        for k, unit in units.items():
            d = h.create_dataset(k, data=np.asarray(getattr(rec, k)), compression="gzip")
            d.attrs["unit"] = unit
        h.attrs["experiment"] = result.name
        h.attrs["fs_hz"] = rec.fs
        h.attrs["metrics"] = json.dumps(result.metrics)
        h.attrs["limits"] = json.dumps(rec.limits, default=str)
        for k, v in (attrs or {}).items():
            h.attrs[k] = json.dumps(v) if isinstance(v, (dict, list)) else v
