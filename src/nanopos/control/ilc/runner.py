"""Running ILC on a rig, with an HDF5 log that is flushed every iteration and can be resumed.

A *rig* is any object with ``run_iteration(reference, ilc_input) -> measured`` (arrays
[m] of one iteration, (N,) or (N, k)) and ``fs`` [Hz].  The digital twin and
:class:`~nanopos.control.ilc.rig.LinearLoopRig` are rigs; so is a thin wrapper around a
real-time target.  If the rig also has ``get_state()`` and ``set_state(state)`` - the state
being a ``dict[str, numpy.ndarray]`` (the twin) or a JSON string
(:class:`~nanopos.control.ilc.rig.LinearLoopRig`) - its state is logged with every
iteration so that a resumed simulation continues *exactly* as the uninterrupted one
would; a rig without them (a real rig) is brought back to periodic operation by
``max(1, warmup_iterations)`` unlogged iterations with the next input applied, and
learning continues from the logged history.

Log layout (``format = "nanopos-ilc-log/1"``)::

    /reference        (N[,k])      y_d [m]
    /u, /e, /y        (J, N[,k])   ILC input applied, error y_d - y, measured output [m]
    /rms_error        (J,)         RMS of e [m] (all axes together)
    /rig_state        (J,)         JSON strings (empty when the rig has no string state)
    /rig_states/<j>   group        the rig's array state after iteration j (one dataset per key;
                                   only for rigs whose get_state returns a dict of arrays)
    attrs: fs_hz, n_samples, n_axes, law, warmup_iterations, created, format

Stopping rules: the run stops (``IlcResult.stop_reason``) when the RMS error has grown
for ``diverge_after`` consecutive iterations, or when the next ILC input would exceed
``input_limit`` [m] in magnitude (it is then not applied).
"""

from __future__ import annotations

import datetime as _dt
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from nanopos.errors import NanoposError, require

LOG_FORMAT = "nanopos-ilc-log/1"


@dataclass
class IlcResult:
    """Outcome of :meth:`IlcRun.run`: per-iteration RMS error [m] and the last iteration's data."""

    rms_error: np.ndarray
    last_error: np.ndarray
    last_input: np.ndarray
    last_output: np.ndarray
    next_input: np.ndarray | None
    stop_reason: str = "completed"
    message: str = ""
    iterations: int = 0
    errors: list = field(default_factory=list)    # kept iterations of e (if keep_history)
    inputs: list = field(default_factory=list)    # kept iterations of u (if keep_history)

    @property
    def completed(self) -> bool:
        return self.stop_reason == "completed"


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x))))


class _H5Log:
    """Append-only HDF5 log (one row per iteration, flushed each time)."""

    def __init__(self, path: Path, mode: str, reference: np.ndarray | None = None, fs: float | None = None,
                 law: str = "", warmup: int = 0):
        import h5py

        self.path = Path(path)
        if mode == "create":
            self.f = h5py.File(self.path, "w")
            self.f.attrs["format"] = LOG_FORMAT
            self.f.attrs["fs_hz"] = float(fs)
            self.f.attrs["n_samples"] = int(reference.shape[0])
            self.f.attrs["n_axes"] = 1 if reference.ndim == 1 else int(reference.shape[1])
            self.f.attrs["law"] = law
            self.f.attrs["warmup_iterations"] = int(warmup)
            self.f.attrs["created"] = _dt.datetime.now(_dt.timezone.utc).isoformat()
            self.f.create_dataset("reference", data=reference)
            shape = (0,) + reference.shape
            for name in ("u", "e", "y"):
                self.f.create_dataset(name, shape=shape, maxshape=(None,) + reference.shape, dtype="f8",
                                      chunks=(1,) + reference.shape)
            self.f.create_dataset("rms_error", shape=(0,), maxshape=(None,), dtype="f8")
            self.f.create_dataset("rig_state", shape=(0,), maxshape=(None,), dtype=h5py.string_dtype())
            self.f.flush()
        else:
            try:
                self.f = h5py.File(self.path, "r+")
            except OSError as exc:
                raise NanoposError(f"{self.path}: cannot open the ILC log ({exc})") from None
            if self.f.attrs.get("format") != LOG_FORMAT:
                self.f.close()
                raise NanoposError(f"{self.path}: not a nanopos ILC log (format {LOG_FORMAT} expected)")

    @property
    def iterations(self) -> int:
        return int(self.f["e"].shape[0])

    def append(self, u, e, y, rms, state) -> None:
        j = self.iterations
        if isinstance(state, dict):     # array state: its own group, written before the row
            grp = self.f.require_group("rig_states")
            if str(j) in grp:           # left over from an append interrupted before the row
                del grp[str(j)]
            g = grp.create_group(str(j))
            for key, value in state.items():
                g.create_dataset(key, data=np.asarray(value))
            state = ""
        elif state is None:
            state = ""
        elif not isinstance(state, str):
            raise NanoposError(f"rig.get_state() must return a str or a dict of arrays, got {type(state).__name__}")
        for name, data in (("u", u), ("e", e), ("y", y)):
            ds = self.f[name]
            ds.resize(j + 1, axis=0)
            ds[j] = data
        for name, data in (("rms_error", rms), ("rig_state", state)):
            ds = self.f[name]
            ds.resize(j + 1, axis=0)
            ds[j] = data
        self.f.flush()

    def close(self) -> None:
        try:
            self.f.close()
        except Exception:  # pragma: no cover - best effort
            pass


class IlcRun:
    """Drive ``rig`` with ILC ``law`` on ``reference`` for ``iterations`` iterations.

    ``log``: HDF5 path (None: no log); an existing file is refused unless ``overwrite``
    (or use :meth:`resume`).  ``warmup_iterations``: iterations run with u = 0 before
    learning starts (not logged; lets a continuously running loop reach periodic steady
    state).  ``input_limit`` [m]: largest |u| allowed.  ``diverge_after``: stop after this
    many consecutive increases of the RMS error (None: never).  ``u0``: initial ILC input.
    ``fade_in``: on a fresh start, run one extra (unlogged) period in which the reference
    is faded in by a raised cosine, so that a rig starting from rest is not hit by a step
    in the command (which would saturate a real driver); the faded period ends on the
    reference's own value and slope.
    """

    def __init__(self, rig, law, reference, iterations: int, log: str | Path | None = None,
                 overwrite: bool = False, warmup_iterations: int = 0, input_limit: float | None = None,
                 diverge_after: int | None = 3, u0=None, keep_history: bool = False, fade_in: bool = False):
        self.rig = rig
        self.law = law
        self.reference = np.asarray(reference, dtype=float)
        require(self.reference.ndim in (1, 2) and self.reference.shape[0] >= 2,
                f"reference must be (N,) or (N, k) with N >= 2, got shape {self.reference.shape}")
        require(bool(np.all(np.isfinite(self.reference))), "reference contains NaN or infinite samples")
        require(int(iterations) >= 1, f"iterations must be >= 1, got {iterations}")
        require(warmup_iterations >= 0, "warm-up iterations must be >= 0")
        require(input_limit is None or input_limit > 0, "input limit must be positive (metres)")
        require(diverge_after is None or int(diverge_after) >= 1, "diverge_after must be >= 1 iteration")
        self.iterations = int(iterations)
        self.fs = float(getattr(rig, "fs", getattr(law, "fs", 10_000.0)))
        law_fs = getattr(law, "fs", None)
        if law_fs is not None:
            require(abs(float(law_fs) - self.fs) <= 1e-9 * self.fs,
                    f"the law's sample rate {law_fs} Hz differs from the rig's {self.fs} Hz")
        self.log_path = None if log is None else Path(log)
        self.overwrite = overwrite
        self.warmup = int(warmup_iterations)
        self.input_limit = input_limit
        self.diverge_after = None if diverge_after is None else int(diverge_after)
        self.keep_history = keep_history
        self.fade_in = bool(fade_in)
        self.u0 = np.zeros_like(self.reference) if u0 is None else np.asarray(u0, float)
        require(self.u0.shape == self.reference.shape, "u0 must have the reference's shape")
        self._resume_from = None

    # ------------------------------------------------------------------ resume
    @classmethod
    def resume(cls, rig, law, log: str | Path, iterations: int, **kwargs) -> "IlcRun":
        """Continue an interrupted run from its log up to ``iterations`` in total.

        The reference and sample rate come from the log; the rig's state is restored
        from the last logged iteration when the rig supports ``set_state``.
        """
        import h5py

        path = Path(log)
        require(path.exists(), f"{path}: no such ILC log to resume")
        require(not path.is_dir(), f"{path} is a folder, not an ILC log")
        try:
            with h5py.File(path, "r") as f:
                require(f.attrs.get("format") == LOG_FORMAT, f"{path}: not a nanopos ILC log")
                reference = np.asarray(f["reference"][()], dtype=float)
                fs = float(f.attrs["fs_hz"])
                warm = int(f.attrs.get("warmup_iterations", 0))
        except OSError as exc:
            raise NanoposError(f"{path}: not a readable HDF5 file ({exc})") from None
        except (KeyError, TypeError, ValueError) as exc:
            if isinstance(exc, NanoposError):
                raise
            raise NanoposError(f"{path}: damaged ILC log (lacks or mangles {exc})") from None
        require(math.isfinite(fs) and fs > 0, f"{path}: logged sample rate {fs} Hz is not a positive number")
        rig_fs = float(getattr(rig, "fs", fs))
        require(abs(rig_fs - fs) <= 1e-9 * fs, f"{path}: logged at {fs} Hz but the rig runs at {rig_fs} Hz")
        run = cls(rig, law, reference, iterations, log=None, warmup_iterations=warm, **kwargs)
        run.log_path = path
        run._resume_from = path
        return run

    def _load_history(self, log: _H5Log, memory: int):
        j = log.iterations
        k0 = max(0, j - memory)
        us = [log.f["u"][i] for i in range(k0, j)]
        es = [log.f["e"][i] for i in range(k0, j)]
        rms = list(log.f["rms_error"][:j])
        state = log.f["rig_state"][j - 1] if j else ""
        if isinstance(state, bytes):
            state = state.decode()
        grp = log.f.get("rig_states")
        if j and grp is not None and str(j - 1) in grp:
            state = {key: ds[()] for key, ds in grp[str(j - 1)].items()}
        return us, es, rms, state

    # ------------------------------------------------------------------ main loop
    def run(self, callback: Callable[[int, float], bool | None] | None = None) -> IlcResult:
        """Run (or continue) the experiment; ``callback(j, rms)`` may return False to stop early."""
        memory = int(getattr(self.law, "memory", 1))
        log = None
        us: list = []
        es: list = []
        rms: list = []
        u = self.u0.copy()
        start = 0
        try:
            if self._resume_from is not None:
                log = _H5Log(self._resume_from, "r+")
                ref = log.f["reference"][()]
                require(ref.shape == self.reference.shape and np.array_equal(ref, self.reference),
                        f"{self._resume_from}: the logged reference differs from this run's reference")
                us, es, rms, state = self._load_history(log, memory)
                start = len(rms)
                if start:
                    u = self.law.update(us, es)
                    if len(state) and hasattr(self.rig, "set_state"):
                        self.rig.set_state(state)          # exact continuation
                    else:
                        # a rig without a state API restarts from rest: bring it back to periodic
                        # operation with the next input applied (not logged) before continuing
                        self._warm(u, max(1, self.warmup))
                else:
                    self._warm()
            else:
                if self.log_path is not None:
                    if self.log_path.is_dir():
                        raise NanoposError(f"{self.log_path} is a folder; give the log a file name")
                    if self.log_path.exists() and not self.overwrite:
                        raise NanoposError(f"{self.log_path}: log exists; pass overwrite=True (--force) or resume it")
                    self.log_path.parent.mkdir(parents=True, exist_ok=True)
                    log = _H5Log(self.log_path, "create", self.reference, self.fs,
                                 type(self.law).__name__, self.warmup)
                if self.fade_in:
                    n = self.reference.shape[0]
                    w = 0.5 * (1 - np.cos(np.pi * np.arange(n) / n))
                    ramp = self.reference * (w if self.reference.ndim == 1 else w[:, None])
                    self.rig.run_iteration(ramp, np.zeros_like(self.reference))
                self._warm()
            kept_e, kept_u = [], []
            y = e = None
            stop, message = "completed", ""
            grow = 0
            for a, b in zip(rms[-2::-1], rms[::-1]):   # trailing growth of a resumed log
                if b > a:
                    grow += 1
                else:
                    break
            for j in range(start, self.iterations):
                if self.input_limit is not None and np.max(np.abs(u)) > self.input_limit:
                    stop = "saturated"
                    message = (f"iteration {j}: the ILC input would reach {np.max(np.abs(u)):.4g} m, beyond the "
                               f"limit {self.input_limit:.4g} m; stopped without applying it")
                    break
                y = np.asarray(self.rig.run_iteration(self.reference, u), dtype=float)
                require(y.shape == self.reference.shape,
                        f"the rig returned shape {y.shape}, expected {self.reference.shape}")
                e = self.reference - y
                r = _rms(e)
                if not np.isfinite(r):
                    stop, message = "diverged", f"iteration {j}: the error is not finite"
                    break
                state = self.rig.get_state() if hasattr(self.rig, "get_state") else ""
                if log is not None:
                    log.append(u, e, y, r, state)
                us.append(u)
                es.append(e)
                us, es = us[-memory:], es[-memory:]
                if self.keep_history:
                    kept_e.append(e)
                    kept_u.append(u)
                grow = grow + 1 if (rms and r > rms[-1]) else 0
                rms.append(r)
                u = self.law.update(us, es)
                if callback is not None and callback(j, r) is False:
                    stop, message = "interrupted", f"stopped by the caller after iteration {j}"
                    break
                if self.diverge_after is not None and grow >= self.diverge_after:
                    stop = "diverged"
                    message = (f"iteration {j}: the RMS error grew for {grow} consecutive iterations "
                               f"({rms[-grow - 1]:.3g} m -> {r:.3g} m); learning stopped. Check "
                               f"max|Q(1-LT)| < 1 (nanopos ilc analyze)")
                    break
            last_e = es[-1] if es else np.zeros_like(self.reference)
            last_u = us[-1] if us else self.u0
            return IlcResult(np.asarray(rms), last_e, last_u, y if y is not None else np.zeros_like(self.reference),
                             u, stop, message, len(rms), kept_e, kept_u)
        finally:
            if log is not None:
                log.close()

    def _warm(self, u=None, count: int | None = None) -> None:
        u = np.zeros_like(self.reference) if u is None else u
        for _ in range(self.warmup if count is None else count):
            self.rig.run_iteration(self.reference, u)


def read_log(path: str | Path) -> dict:
    """Everything in an ILC log as numpy arrays (reference, u, e, y, rms_error, attrs)."""
    import h5py

    p = Path(path)
    require(p.exists(), f"{p}: no such file")
    try:
        with h5py.File(p, "r") as f:
            require(f.attrs.get("format") == LOG_FORMAT, f"{p}: not a nanopos ILC log (format {LOG_FORMAT})")
            return {"reference": f["reference"][()], "u": f["u"][()], "e": f["e"][()], "y": f["y"][()],
                    "rms_error": f["rms_error"][()], "attrs": dict(f.attrs)}
    except OSError as exc:
        raise NanoposError(f"{p}: not a readable HDF5 file ({exc})") from None
