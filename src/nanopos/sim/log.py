"""HDF5 logs of twin runs (written atomically; never overwriting without ``force``)."""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

import numpy as np

from nanopos.errors import NanoposError


def save_hdf5(path: str | Path, result, attrs: dict | None = None, force: bool = False) -> Path:
    """Write an :class:`~nanopos.sim.experiments.ExperimentResult` to ``path`` (HDF5).

    Datasets (SI units, unit in each dataset's ``unit`` attribute): t, r, r_loop, u, y, y_true,
    current, voltage, power; file attributes: experiment name, metrics (JSON), limits (JSON)
    and ``attrs``.  Refuses to overwrite an existing file unless ``force``.
    """
    import h5py

    p = Path(path)
    if p.exists() and not force:
        raise NanoposError(f"{p} exists; choose another --log file or pass --force to overwrite it")
    if p.exists() and p.is_dir():
        raise NanoposError(f"{p} is a folder, not a file")
    p.parent.mkdir(parents=True, exist_ok=True)
    rec = result.record
    units = {"t": "s", "r": "m", "r_loop": "m", "u": "V", "y": "m", "y_true": "m", "current": "A",
             "voltage": "V", "power": "W"}
    fd, tmp = tempfile.mkstemp(dir=p.parent, prefix=f".{p.name}.", suffix=".tmp")
    os.close(fd)
    try:
        with h5py.File(tmp, "w") as h:
            for k, unit in units.items():
                d = h.create_dataset(k, data=np.asarray(getattr(rec, k)), compression="gzip")
                d.attrs["unit"] = unit
            h.attrs["experiment"] = result.name
            h.attrs["fs_hz"] = rec.fs
            h.attrs["metrics"] = json.dumps(result.metrics)
            h.attrs["limits"] = json.dumps(rec.limits, default=str)
            for k, v in (attrs or {}).items():
                h.attrs[k] = json.dumps(v) if isinstance(v, (dict, list)) else v
        os.replace(tmp, p)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return p
