"""HDF5 logs of twin runs (written atomically; never overwriting without ``force``)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from nanopos.fileio import atomic_path


#: format of the log, in the file's ``format`` / ``format_version`` attributes
FORMAT = "nanopos-sim-log"
FORMAT_VERSION = 2

#: unit of each dataset of the record
UNITS = {"t": "s", "r": "m", "r_loop": "m", "u": "V", "y": "m", "y_true": "m", "current": "A",
         "voltage": "V", "power": "W"}
DESCRIPTIONS = {"t": "time from the start of the run", "r": "reference as given",
                "r_loop": "reference seen by the loop (after F(s) and the ILC input)",
                "u": "DAC output = amplifier command", "y": "measured position", "y_true": "true position",
                "current": "coil current", "voltage": "drive voltage", "power": "coil dissipation i^2 R"}
# unit of a metric/limit/input from the suffix of its name (the names end in their unit)
_SUFFIX_UNITS = {"m": "m", "s": "s", "w": "W", "v": "V", "a": "A", "hz": "Hz", "db": "dB", "deg": "deg",
                 "samples": "samples", "rad": "rad"}


def unit_of(name: str) -> str:
    """Unit of a quantity from the suffix of its ``name`` (``"rms_error_m"`` -> ``"m"``; none: ``"1"``)."""
    suffix = name.rsplit("_", 1)[-1].lower() if "_" in name else ""
    return _SUFFIX_UNITS.get(suffix, "1")


def save_hdf5(path: str | Path, result, attrs: dict | None = None, force: bool = False) -> Path:
    """Write an :class:`~nanopos.sim.experiments.ExperimentResult` to ``path`` (HDF5).

    Self-describing, readable with h5py alone (format ``nanopos-sim-log`` version 2):

    * datasets ``t, r, r_loop, u, y, y_true, current, voltage, power`` (SI), each with the
      attributes ``unit``, ``description`` and ``axes`` (``["time"]``, or ``["time", "axis"]``
      for a two-column XY record, whose columns are named in ``columns``: ``["X", "Y"]``);
    * group ``inputs``: the experiment's parameters as attributes whose names end in their
      unit (``amplitude_m``, ``frequency_hz``, ...; no suffix: a count), and ``experiment``
      (its name);
    * group ``metrics``: one scalar float64 dataset per metric, each with a ``unit`` attribute
      (NaN where not reached, e.g. a settling time); the ``notes`` attribute says why;
    * group ``limits``: the actuator-limit report, numbers as scalar datasets with ``unit``,
      lists (``exceeded``, ``warnings``, ``checks_off``) as string attributes; ratings that are
      not set are listed in the attribute ``not_set``;
    * file attributes: ``experiment``, ``fs_hz``, ``format``, ``format_version`` and the twin's
      settings ``attrs`` (strings, numbers, booleans; lists as string arrays).

    Refuses to overwrite an existing file unless ``force``.

    Parameters
    ----------
    path : str or Path
        The HDF5 file to write.
    result : ExperimentResult
        The experiment's result (its ``record``, ``name``, ``inputs``, ``metrics`` and ``notes``).
    attrs : dict, optional
        The twin's settings, written as file attributes; None: none.
    force : bool, default False
        Overwrite an existing file.

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    NanoposError
        If the file exists and ``force`` is False, or the write fails (the file is then not
        left half-written).
    """
    import h5py

    rec = result.record
    from nanopos.fileio import GuardedFile as _GuardedFile

    p = Path(path)
    with atomic_path(p, overwrite=force, flag="--force") as tmp:
        # HDF5 writes through a guarded file object: a disk-full or file-size error is caught
        # here and raised as an OSError after the file is closed (atomic_path then removes the
        # temporary file and reports one line), instead of leaving HDF5 in a state that crashes
        # the interpreter at exit
        gf = _GuardedFile(tmp, "r+b")
        try:
            _write(h5py.File(gf, "w"), rec, UNITS, result, attrs)
        finally:
            gf.close()
        if gf.error is not None:
            raise gf.error
    return p


def _attr_value(v):
    """An HDF5-storable attribute value: numbers/bools/strings as they are, lists as string arrays."""
    if isinstance(v, (list, tuple)):
        if all(isinstance(x, (int, float, np.integer, np.floating)) and not isinstance(x, bool) for x in v) and v:
            return np.asarray(v, float)
        import h5py

        return np.asarray([str(x) for x in v], dtype=h5py.string_dtype())
    if isinstance(v, dict):
        return json.dumps(v, default=str)
    if v is None:
        return ""
    if isinstance(v, Path):
        return str(v)
    return v


def _scalars(group, values: dict) -> None:
    """Numbers of ``values`` as scalar float64 datasets with ``unit``; lists and strings as attributes."""
    import h5py

    not_set = []
    for k, v in values.items():
        if v is None:
            not_set.append(k)
        elif isinstance(v, bool):
            group.attrs[k] = v
        elif isinstance(v, (int, float, np.integer, np.floating)):
            d = group.create_dataset(k, data=np.float64(v))
            d.attrs["unit"] = unit_of(k)
        else:
            group.attrs[k] = _attr_value(list(v) if isinstance(v, (list, tuple)) else str(v))
    if not_set:
        group.attrs["not_set"] = np.asarray(not_set, dtype=h5py.string_dtype())


def _write(h, rec, units: dict, result, attrs: dict | None) -> None:
    """The datasets and attributes of a twin-run log into the open HDF5 file ``h`` (closed after)."""
    import h5py

    with h:
        h.attrs["format"] = FORMAT
        h.attrs["format_version"] = FORMAT_VERSION
        for k, unit in units.items():
            a = np.asarray(getattr(rec, k))
            d = h.create_dataset(k, data=a, compression="gzip")
            d.attrs["unit"] = unit
            d.attrs["description"] = DESCRIPTIONS.get(k, k)
            if a.ndim == 2:
                d.attrs["axes"] = np.asarray(["time", "axis"], dtype=h5py.string_dtype())
                d.attrs["columns"] = np.asarray(["X", "Y"] if a.shape[1] == 2 else
                                                [f"axis {j}" for j in range(a.shape[1])], dtype=h5py.string_dtype())
            else:
                d.attrs["axes"] = np.asarray(["time"], dtype=h5py.string_dtype())
        h.attrs["experiment"] = result.name
        h.attrs["fs_hz"] = float(rec.fs)
        gi = h.create_group("inputs")
        inputs = dict(getattr(result, "inputs", {}) or {})
        gi.attrs["experiment"] = str(inputs.pop("experiment", result.name))
        for k, v in inputs.items():
            gi.attrs[k] = _attr_value(v)
        gi.attrs["naming"] = ("each name ends in its unit: _m metres, _s seconds, _hz hertz, _v volts; "
                              "no suffix: a count or an index")
        gm = h.create_group("metrics")
        _scalars(gm, result.metrics)
        gm.attrs["window"] = "the measured window (the last period(s) of a periodic run, after settling of a hold)"
        gm.attrs["notes"] = np.asarray(list(getattr(result, "notes", []) or []), dtype=h5py.string_dtype())
        gl = h.create_group("limits")
        _scalars(gl, rec.limits)
        for k, v in (attrs or {}).items():
            h.attrs[k] = _attr_value(v)
