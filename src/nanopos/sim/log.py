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
    p = Path(path)
    with atomic_path(p, overwrite=force, flag="--force") as tmp:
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
    return p
