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

The log (``log=``) is an HDF5 file with an append-only journal beside it and a lock file;
see :mod:`nanopos.control.ilc.log` for the layout.  It records the run's identity - the law
(class and filter names, and a hash of its coefficients), the reference (hash), the sample
rate, the rig's class and whatever the caller passes as ``identity`` (the CLI: system, backend,
waveform, amplitude, frequency, law and filter options, seed) - and :meth:`IlcRun.resume`
refuses to continue a log whose identity differs, naming the field.  Every iteration carries
a checksum; resume keeps the intact iterations (from the HDF5 file or its journal) and says
how many it kept; a log killed before its first iteration starts afresh.

Trials (``trial_mode``, logged and part of the run's identity; see docs/ilc.md, Trial modes):

* ``"settle"`` (default) - ``settle_periods`` unrecorded periods with the new input, then the
  recorded period, continuing from the rig's state; ``settle_periods=0`` runs the trials back
  to back (the behaviour of logs written before trial modes existed);
* ``"reset"`` - the rig is brought to rest before every trial (``rig.rest()``, else
  ``rig.reset()``) and laws with a ``boundary`` filter each trial as a finite record (``"pad"``);
* ``"periodic"`` - one period after another with the stream update
  :class:`~nanopos.control.ilc.update.PeriodicStreamIlc` around the law.

When the closed loop's 1 % settling time (``settling_time_s``, or ``rig.settling_time()``)
exceeds :data:`~nanopos.control.ilc.analysis.SLOW_SETTLING_FRACTION` of the trial and the
mode does not account for it, the run warns (:class:`RuntimeWarning`).

Stopping rules: the run stops (``IlcResult.stop_reason``) when the RMS error has grown
for ``diverge_after`` consecutive iterations, when the next ILC input would exceed
``input_limit`` [m] in magnitude (it is then not applied), or when the rig reports that a
trial exceeded an actuator limit (:class:`~nanopos.errors.ActuatorLimitError`; that trial is
not recorded, ``stop_reason = "actuator-limit"``).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import sys
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from nanopos.control.ilc.analysis import SLOW_SETTLING_FRACTION, TRIAL_MODES, trial_coupling
from nanopos.control.ilc.log import ACTIVE, LOG_FORMAT, IlcLog, header_attrs, journal_path, read_header
from nanopos.errors import ActuatorLimitError, NanoposError, require

__all__ = ["IlcResult", "IlcRun", "LOG_FORMAT", "law_identity", "read_log"]


@dataclass
class IlcResult:
    """Outcome of :meth:`IlcRun.run`: per-iteration RMS error [m] and the last iteration's data.

    Attributes
    ----------
    rms_error : ndarray, shape (J,)
        RMS error of every logged iteration (a resumed run's earlier ones included), in m.
    last_error : ndarray, shape (N,) or (N, k)
        Error y_d - y of the last recorded iteration, in m (zeros if none).
    last_input : ndarray, shape (N,) or (N, k)
        ILC input of the last recorded iteration, in m (``u0`` if none).
    last_output : ndarray, shape (N,) or (N, k)
        Measured output of the last trial run here, in m (zeros if none).
    next_input : ndarray, shape (N,) or (N, k), or None
        The input the law computed for the next iteration (not applied), in m.
    stop_reason : str
        ``"completed"`` (default), ``"saturated"`` (``input_limit``), ``"actuator-limit"``,
        ``"diverged"`` or ``"interrupted"`` (the callback).
    message : str
        One line saying why the run stopped early (empty when completed).
    iterations : int
        Number of logged iterations (the length of ``rms_error``).
    errors : list of ndarray
        The errors [m] of the iterations run here, if ``keep_history``.
    inputs : list of ndarray
        The ILC inputs [m] of the iterations run here, if ``keep_history``.
    notes : list of str
        What resume found and repaired in the log.
    active_columns : list of str
        Constrained laws: the limit families flagged per iteration (as logged in
        ``/constraint_active``).
    active : list of list of str
        Per iteration run here: the families active in the update that made its input (names
        from ``active_columns``).
    """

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
    notes: list = field(default_factory=list)     # what resume found and repaired in the log
    # constrained laws: the limit families flagged per iteration (as logged in /constraint_active)
    active_columns: list = field(default_factory=list)
    active: list = field(default_factory=list)    # per iteration run here: the families active in the update
                                                  # that made its input (names from active_columns)

    @property
    def completed(self) -> bool:
        return self.stop_reason == "completed"


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x))))


# ============================================================================ run identity
def _is_filter(obj) -> bool:
    return all(hasattr(obj, a) for a in ("zeros", "poles", "gain", "lead", "zero_phase", "fs"))


def _quantised(a: np.ndarray) -> str:
    """Hash of a numeric array to 10 significant digits of its largest entry.

    Coefficients computed by eigen-solvers (loop inverses, Butterworth poles) may differ in
    their last bits between machines; those differences must not refuse a resume.
    """
    if a.dtype.kind in "biu":
        return hashlib.sha256(f"{a.dtype.str}{a.shape}".encode() + np.ascontiguousarray(a).tobytes()).hexdigest()
    x = np.concatenate([np.ravel(a.real), np.ravel(a.imag)]) if np.iscomplexobj(a) else np.ravel(a).astype(float)
    finite = np.isfinite(x)
    scale = float(np.max(np.abs(x[finite]))) if finite.any() else 0.0
    q = np.zeros(x.shape, dtype=np.int64)
    if scale > 0:
        q[finite] = np.round(x[finite] / scale * 1e10).astype(np.int64)
    text = f"{a.shape}{np.iscomplexobj(a)}{scale:.10g}{np.flatnonzero(~finite).tolist()}"
    return hashlib.sha256(text.encode() + q.tobytes()).hexdigest()


def _spec(obj, depth: int = 0):
    """A JSON-able description of a law's coefficients (numbers to 10 significant digits)."""
    if depth > 8:
        return type(obj).__name__
    if obj is None or isinstance(obj, (bool, int, str)):
        return obj
    if isinstance(obj, float):
        return f"{obj + 0.0:.10g}"
    if isinstance(obj, np.ndarray) or isinstance(obj, np.generic):
        a = np.asarray(obj)
        if a.dtype == object:
            return [_spec(x, depth + 1) for x in a.ravel()]
        if a.dtype.kind not in "biufc":
            return str(a.dtype)
        return {"array": _quantised(a)}
    if isinstance(obj, (list, tuple)):
        return [_spec(x, depth + 1) for x in obj]
    if _is_filter(obj):
        names = ("zeros", "poles", "gain", "lead", "zero_phase", "fs")
        return {"filter": [_spec(getattr(obj, a), depth + 1) for a in names]}
    if dataclasses.is_dataclass(obj):
        return {type(obj).__name__: {f.name: _spec(getattr(obj, f.name), depth + 1) for f in dataclasses.fields(obj)}}
    for names in (("num", "den", "dt"), ("A", "B", "C", "D", "dt")):     # python-control TF / SS
        if all(hasattr(obj, a) for a in names):
            return {type(obj).__name__: [_spec(getattr(obj, a), depth + 1) for a in names]}
    return type(obj).__name__


def _describe(obj, depth: int = 0) -> str:
    """A short human description of a law: classes, filter names, scalars."""
    if _is_filter(obj):
        return getattr(obj, "name", "") or "IlcFilter"
    if dataclasses.is_dataclass(obj) and depth < 4:
        parts = [f"{f.name}={_describe(getattr(obj, f.name), depth + 1)}" for f in dataclasses.fields(obj)]
        return f"{type(obj).__name__}({', '.join(parts)})"
    if isinstance(obj, (list, tuple)):
        return "[" + ", ".join(_describe(x, depth + 1) for x in obj) + "]"
    if isinstance(obj, np.ndarray):
        return f"array{obj.shape}"
    if obj is None or isinstance(obj, (bool, int, float, str)):
        return repr(obj)
    return type(obj).__name__


def law_identity(law) -> tuple[str, str]:
    """(description, sha256 of the coefficients) of an ILC law, as logged in ``law``/``law_sha256``."""
    if hasattr(law, "describe") and callable(law.describe):
        desc = str(law.describe())
    else:
        desc = _describe(law)
    spec = json.dumps(_spec(law), sort_keys=True, default=str)
    return desc, hashlib.sha256(spec.encode()).hexdigest()


def _checked_identity(identity) -> dict:
    if identity is None:
        return {}
    require(isinstance(identity, dict),
            f"identity must be a dict of str -> str/int/float, got {type(identity).__name__}")
    out = {}
    for key, value in identity.items():
        require(isinstance(key, str) and key, f"identity keys must be non-empty strings, got {key!r}")
        if isinstance(value, (bool, np.bool_)):
            value = int(value)
        elif isinstance(value, (np.integer, np.floating)):
            value = value.item()
        require(isinstance(value, (str, int, float)) and not (isinstance(value, float) and not math.isfinite(value)),
                f"identity '{key}' must be a string or a finite number, got {value!r}")
        out[key] = value
    return json.loads(json.dumps(out))


def _show(key: str, value) -> str:
    if value is None:
        return "nothing"
    if isinstance(value, str) and "sha256" in key and len(value) > 12:
        return value[:12] + "..."
    return f"'{value}'" if isinstance(value, str) else repr(value)


def _mismatch(path, key: str, logged, new) -> NanoposError:
    return NanoposError(f"{path}: cannot resume: {key} is {_show(key, logged)} in the log but {_show(key, new)} "
                        f"in this run; resume with the logged value or start a new log")


# ============================================================================ constrained laws
def constrained_laws(law, axis_names=None) -> list:
    """[(prefix, law)] of the constrained laws in ``law`` (itself, or each axis of a PerAxisIlc: prefix
    ``"<axis name>."``, default ``"x."``, ``"y."``); empty for other laws.

    Parameters
    ----------
    law : object
        An update law.
    axis_names : sequence of str, optional
        Axis names for the prefixes (used when there is one per axis law); default ``x``, ``y``
        for two axes, else ``axis0``, ``axis1``, ...

    Returns
    -------
    list of tuple of (str, ConstrainedIlc)
        The prefix (``""`` for a single constrained law) and each constrained law.
    """
    mod = sys.modules.get("nanopos.control.ilc.constrained")
    if mod is None:                  # never imported: no law can be constrained
        return []
    if isinstance(law, mod.ConstrainedIlc):
        return [("", law)]
    laws = getattr(law, "laws", None)
    if isinstance(laws, (list, tuple)) and laws and all(isinstance(x, mod.ConstrainedIlc) for x in laws):
        names = list(axis_names) if axis_names is not None and len(axis_names) == len(laws) else (
            ["x", "y"] if len(laws) == 2 else [f"axis{j}" for j in range(len(laws))])
        return [(f"{n}.", x) for n, x in zip(names, laws)]
    return []


def limit_families(limits) -> list[str]:
    """The limit families of a constrained step (the keys of ``StepResult.active``) for ``limits``."""
    fams = []
    if limits.error_band_m is not None or limits.stroke_m is not None:
        fams.append("output")
    for name, on in (("input", limits.input_max_m), ("slew", limits.slew_max_m_per_s),
                     ("command", limits.command_max_v), ("current", limits.current_bound_a())):
        if on is not None:
            fams.append(name)
    return fams


def _constraint_header(laws) -> dict:
    """The ``constraints/...`` header keys of the constrained laws: limits (unit in the name), margin,
    coil resistance, weights, the limits not set, and the names of the per-iteration flags."""
    from nanopos.control.ilc.constrained import LIMIT_KEYS

    out, columns = {}, []
    for prefix, law in laws:
        lim = law.limits.as_dict()
        for key in LIMIT_KEYS + ("coil_resistance_ohm",):
            if lim.get(key) is not None:
                out[f"constraints/{prefix}{key}"] = float(lim[key])
        out[f"constraints/{prefix}margin"] = float(lim["margin"])
        for key in ("error_weight", "input_weight", "rate_weight"):
            out[f"constraints/{prefix}{key}"] = float(getattr(law, key))
        out[f"constraints/{prefix}boundary"] = str(law.boundary)
        out[f"constraints/{prefix}not_set"] = [k for k in LIMIT_KEYS if lim.get(k) is None]
        columns += [prefix + f for f in limit_families(law.limits)]
    out["constraints/active_columns"] = columns
    out["constraints/description"] = ("limits of the constrained ILC update, SI units in the names, each x margin in "
                                      "the update; weights of J = q||e+||^2 + r||u+||^2 + s||u+ - u||^2")
    return out


# ============================================================================ trial modes
def _check_mode(trial_mode: str, settle_periods) -> tuple[str, int]:
    require(trial_mode in TRIAL_MODES, f"trial mode must be one of {', '.join(TRIAL_MODES)}, got '{trial_mode}'")
    require(isinstance(settle_periods, (int, np.integer)) and not isinstance(settle_periods, bool)
            and 0 <= int(settle_periods) <= 1000, f"settle periods must be an integer 0..1000, got {settle_periods!r}")
    require(trial_mode == "settle" or int(settle_periods) == 0,
            f"settle periods apply to the settle trial mode only, got {settle_periods} with '{trial_mode}'")
    return trial_mode, int(settle_periods)


def mode_law(law, trial_mode: str):
    """The law as run in ``trial_mode``: wrapped for ``periodic``, finite-record filtering for ``reset``.

    Parameters
    ----------
    law : object
        An update law.
    trial_mode : str
        ``"settle"``, ``"reset"`` or ``"periodic"`` (module docstring).

    Returns
    -------
    object
        ``periodic``: the law in a :class:`~nanopos.control.ilc.update.PeriodicStreamIlc`;
        ``reset``: a copy with ``boundary="pad"`` (per axis for a PerAxisIlc) where the law has a
        ``boundary`` field; otherwise ``law`` itself.
    """
    from nanopos.control.ilc import update as U

    if trial_mode == "periodic":
        return law if isinstance(law, U.PeriodicStreamIlc) else U.PeriodicStreamIlc(law)
    if trial_mode == "reset":
        if isinstance(law, U.PerAxisIlc):
            return U.PerAxisIlc([mode_law(x, "reset") for x in law.laws])
        if dataclasses.is_dataclass(law) and "boundary" in {f.name for f in dataclasses.fields(law)}:
            return dataclasses.replace(law, boundary="pad")
    return law


def rest_rig(rig) -> None:
    """Bring ``rig`` to rest between trials (``rig.rest()``, else ``rig.reset()``)."""
    for name in ("rest", "reset"):
        fn = getattr(rig, name, None)
        if callable(fn):
            fn()
            return
    raise NanoposError(f"the reset trial mode needs a rig with rest() or reset(); {type(rig).__name__} has neither")


def _coupling_warning(rig, n: int, fs: float, mode: str, settle: int, settling_time_s) -> str | None:
    """The warning sentence when the loop settles slower than the trial allows for ``mode``, else None."""
    ts = settling_time_s
    if ts is None and callable(getattr(rig, "settling_time", None)):
        ts = rig.settling_time()
    if ts is None:
        return None
    c = trial_coupling(mode, float(ts), n / fs, settle)
    if c.covered:
        return None
    need = int(math.ceil(ts * fs / n))
    return (f"ILC trial mode '{mode}' with {settle} settle period(s) does not account for the closed loop's "
            f"settling: it settles (1 %) in {ts * 1e3:.4g} ms, more than {SLOW_SETTLING_FRACTION:g} x the "
            f"{n / fs * 1e3:.4g} ms trial, so each trial starts in the transient of the previous input change "
            f"(use settle_periods >= {need}, trial mode 'periodic' or 'reset')")


# ============================================================================ the run
class IlcRun:
    """Drive ``rig`` with ILC ``law`` on ``reference`` for ``iterations`` iterations.

    ``log``: HDF5 path (None: no log); an existing file is refused unless ``overwrite``
    (or use :meth:`resume`); while the run writes it, the log is locked against other
    writers.  ``warmup_iterations``: iterations run with u = 0 before
    learning starts (not logged; lets a continuously running loop reach periodic steady
    state).  ``input_limit`` [m]: largest |u| allowed.  ``diverge_after``: stop after this
    many consecutive increases of the RMS error (None: never).  ``u0``: initial ILC input.
    ``fade_in``: on a fresh start, run one extra (unlogged) period in which the reference
    is faded in by a raised cosine, so that a rig starting from rest is not hit by a step
    in the command (which would saturate a real driver); the faded period ends on the
    reference's own value and slope.  ``identity``: what the caller names the run by
    (``{field: str | int | float}``, e.g. command-line options), logged and compared on
    resume.  ``on_note(message)``: told what resume found and repaired in the log
    (default: :func:`warnings.warn`).  ``trial_mode`` ("settle", "reset", "periodic") and
    ``settle_periods`` [-]: how trials are run (module docstring); ``settling_time_s`` [s]:
    the closed loop's 1 % settling time for the slow-settling warning (default:
    ``rig.settling_time()`` where the rig has it, else no check).  ``axis_names``: the columns
    of a multi-axis reference, for the log (default ``X``, ``Y``).  A constrained law
    (:class:`~nanopos.control.ilc.constrained.ConstrainedIlc`, or a PerAxisIlc of them) has its
    limits logged (``/constraints``) and, per iteration, which limits its update had active.

    Parameters
    ----------
    rig : object
        The rig: ``run_iteration(reference, ilc_input) -> measured`` [m] and ``fs`` [Hz]
        (module docstring).
    law : object
        The update law (``update(us, es)``); its ``fs`` [Hz], if it has one, must equal the rig's.
    reference : array_like, shape (N,) or (N, k)
        Reference y_d of one iteration, in m (N >= 2, finite).
    iterations : int
        Number of recorded iterations (>= 1; on resume, in total).
    log : str or pathlib.Path, optional
        HDF5 log path (None, default: no log).
    overwrite : bool, optional
        Replace an existing log (default False).
    warmup_iterations : int, optional
        Unlogged iterations with u = 0 before learning (default 0).
    input_limit : float, optional
        Largest |u| allowed, in m (None, default: no limit).
    diverge_after : int or None, optional
        Consecutive increases of the RMS error that stop the run (default 3; None: never).
    u0 : array_like, shape of ``reference``, optional
        Initial ILC input, in m (default zeros).
    keep_history : bool, optional
        Keep every iteration's e and u in the result (default False).
    fade_in : bool, optional
        Run the faded-in period on a fresh start (default False).
    identity : dict, optional
        ``{field: str | int | float}`` naming the run (logged, compared on resume).
    on_note : callable, optional
        ``on_note(message)``, told what resume repaired (default: :func:`warnings.warn`).
    trial_mode : str, optional
        ``"settle"`` (default), ``"reset"`` or ``"periodic"``.
    settle_periods : int, optional
        Unrecorded periods before each recorded one, 0..1000 (default 0; ``"settle"`` only).
    settling_time_s : float, optional
        The closed loop's 1 % settling time in s, for the slow-settling warning.
    axis_names : list of str, optional
        Column names of a multi-axis reference, for the log.

    Raises
    ------
    NanoposError
        If an argument is out of range, the law's sample rate differs from the rig's, or the
        law needs an extra trial and the trial mode is not ``"reset"``.
    """

    def __init__(self, rig, law, reference, iterations: int, log: str | Path | None = None,
                 overwrite: bool = False, warmup_iterations: int = 0, input_limit: float | None = None,
                 diverge_after: int | None = 3, u0=None, keep_history: bool = False, fade_in: bool = False,
                 identity: dict | None = None, on_note: Callable[[str], None] | None = None,
                 trial_mode: str = "settle", settle_periods: int = 0, settling_time_s: float | None = None,
                 axis_names: list[str] | None = None):
        self.trial_mode, self.settle_periods = _check_mode(trial_mode, settle_periods)
        self.rig = rig
        self.law = mode_law(law, self.trial_mode)
        self.axis_names = None if axis_names is None else [str(x) for x in axis_names]
        self._constrained = constrained_laws(self.law, self.axis_names)
        self._flags = None                 # the active flags of the update that made the current input
        self.extra_trials = 0            # unrecorded trials run by laws that measure on the rig (model-free ILC)
        require(not getattr(self.law, "needs_trial", False) or self.trial_mode == "reset",
                f"{type(law).__name__} measures the adjoint with an extra trial from rest: it needs "
                f"trial_mode='reset' (LTI rig, zero initial state in every trial), got '{self.trial_mode}'")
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
        self.identity = _checked_identity(identity)
        self.on_note = on_note
        self.notes: list[str] = []
        self._resume_from = None
        require(settling_time_s is None or (math.isfinite(settling_time_s) and settling_time_s >= 0)
                or settling_time_s == math.inf, f"settling time must be >= 0 s, got {settling_time_s}")
        warning = _coupling_warning(rig, self.reference.shape[0], self.fs, self.trial_mode, self.settle_periods,
                                    settling_time_s)
        if warning is not None:
            warnings.warn(warning, RuntimeWarning, stacklevel=2)

    # ------------------------------------------------------------------ identity
    def _header(self) -> dict:
        """The attrs that identify this run in its log."""
        desc, sha = law_identity(self.law)
        head = {"fs_hz": self.fs, "law": desc, "law_sha256": sha, "rig": type(self.rig).__name__,
                "warmup_iterations": self.warmup, "fade_in": int(self.fade_in),
                "trial_mode": self.trial_mode, "settle_periods": self.settle_periods,
                **{f"identity/{k}": v for k, v in self.identity.items()}}
        if self.axis_names is not None:
            head["axis_names"] = self.axis_names
        if self._constrained:
            head.update(_constraint_header(self._constrained))
        return head

    @staticmethod
    def _check_identity(path, logged: dict, identity: dict, law, rig, trial: tuple[str, int]) -> None:
        """Refuse to resume ``logged`` (a log's attrs) with another identity, law, rig or trial mode.

        Logs written before trial modes existed ran their trials back to back: settle, 0 periods;
        before the identity group, the identity was one JSON string attribute.
        """
        stored = {k.split("/", 1)[1]: v for k, v in logged.items() if k.startswith("identity/")}
        if "identity" in logged:         # an older log: one JSON string
            try:
                stored = json.loads(logged["identity"])
                require(isinstance(stored, dict), "not an object")
            except (TypeError, ValueError) as exc:
                raise NanoposError(f"{path}: damaged ILC log (its identity attribute: {exc})") from None
        for key, value in identity.items():
            if key not in stored:
                raise NanoposError(f"{path}: cannot resume: the log does not record {key} (written by another "
                                   "program or version); start a new log")
            if stored[key] != value:
                raise _mismatch(path, key, stored[key], value)
        mode, settle = _logged_mode(logged)
        if mode != trial[0]:
            raise _mismatch(path, "the trial mode (--trial-mode)", mode, trial[0])
        if settle != trial[1]:
            raise _mismatch(path, "the settle periods (--settle-periods)", settle, trial[1])
        desc, sha = law_identity(law)
        for attr, label, value in (("law", "the law", desc), ("law_sha256", "the law's coefficients (sha256)", sha),
                                   ("rig", "the rig", type(rig).__name__)):
            if logged.get(attr) != value:
                raise _mismatch(path, label, logged.get(attr), value)

    def _note(self, message: str) -> None:
        self.notes.append(message)
        if self.on_note is not None:
            self.on_note(message)
        else:
            warnings.warn(message, UserWarning, stacklevel=3)

    # ------------------------------------------------------------------ resume
    @classmethod
    def resume(cls, rig, law, log: str | Path, iterations: int, identity: dict | None = None, **kwargs) -> "IlcRun":
        """Continue an interrupted run from its log up to ``iterations`` in total.

        The reference, sample rate, warm-up and fade-in come from the log; the rig's state is
        restored from the last logged iteration when the rig supports ``set_state``.  The
        logged identity (``identity``, the law and the rig's class) must match this run's.

        Parameters
        ----------
        rig : object
            The rig (its ``fs`` [Hz] must equal the logged sample rate).
        law : object
            The update law (must match the logged one).
        log : str or pathlib.Path
            The log to continue.
        iterations : int
            Recorded iterations in total, the logged ones included.
        identity : dict, optional
            The run's identity; must match the logged one.
        **kwargs
            Further :class:`IlcRun` options; ``trial_mode``, ``settle_periods`` and ``fade_in``
            default to the logged values.

        Returns
        -------
        IlcRun
            The run; :meth:`run` opens, repairs and continues the log.

        Raises
        ------
        NanoposError
            If there is no such log, it is damaged, or the identity, law, rig, trial mode or
            sample rate differ from the logged ones.
        """
        path = Path(log)
        require(path.exists() or journal_path(path).exists(), f"{path}: no such ILC log to resume")
        require(not path.is_dir(), f"{path} is a folder, not an ILC log")
        header, reference = read_header(path)
        identity = _checked_identity(identity)
        logged_mode, logged_settle = _logged_mode(header)
        mode = kwargs.setdefault("trial_mode", logged_mode)
        settle = kwargs.setdefault("settle_periods", logged_settle if mode == logged_mode else 0)
        trial = _check_mode(mode, settle)
        cls._check_identity(path, header, identity, mode_law(law, trial[0]), rig, trial)
        try:
            fs = float(header["fs_hz"])
            warm = int(header.get("warmup_iterations", 0))
            kwargs.setdefault("fade_in", bool(int(header.get("fade_in", 0))))
        except (KeyError, TypeError, ValueError) as exc:
            raise NanoposError(f"{path}: damaged ILC log (lacks or mangles {exc})") from None
        require(math.isfinite(fs) and fs > 0, f"{path}: logged sample rate {fs} Hz is not a positive number")
        rig_fs = float(getattr(rig, "fs", fs))
        require(abs(rig_fs - fs) <= 1e-9 * fs, f"{path}: logged at {fs} Hz but the rig runs at {rig_fs} Hz")
        run = cls(rig, law, reference, iterations, log=None, warmup_iterations=warm, identity=identity, **kwargs)
        run.log_path = path
        run._resume_from = path
        return run

    def _open_resumed(self):
        """Lock and repair the log; the history to continue from, or None to start afresh."""
        path = self._resume_from
        trial = (self.trial_mode, self.settle_periods)
        log = IlcLog.open(path, check=lambda h: self._check_identity(path, h, self.identity, self.law, self.rig, trial))
        try:
            for note in log.notes:
                self._note(note)
            ref = log.reference
            require(ref.shape == self.reference.shape and np.array_equal(ref, self.reference),
                    f"{path}: the logged reference differs from this run's reference")
        except BaseException:
            log.close()
            raise
        return log

    def _continue(self, log, memory: int):
        """(us, es, rms, u, start) to continue a resumed log from; a log without rows starts afresh."""
        us, es, rms, state = log.history(memory)
        if not rms:
            self._note(f"{self._resume_from}: the log holds no iteration yet; starting the run afresh")
            self._start()
            return [], [], [], self.u0.copy(), 0
        if getattr(self.law, "needs_trial", False) and len(state) and hasattr(self.rig, "set_state"):
            self.rig.set_state(state)          # the law's extra trials continue from the logged state
            return us, es, rms, self._next_input(us, es), len(rms)
        u = self._next_input(us, es)
        if len(state) and hasattr(self.rig, "set_state"):
            self.rig.set_state(state)          # exact continuation
        else:
            # a rig without a state API restarts from rest: bring it back to periodic
            # operation with the next input applied (not logged) before continuing
            self._warm(u, max(1, self.warmup))
        return us, es, rms, u, len(rms)

    def _start(self) -> None:
        """A fresh start: the faded-in period (if ``fade_in``) and the warm-up iterations."""
        if self.fade_in:
            n = self.reference.shape[0]
            w = 0.5 * (1 - np.cos(np.pi * np.arange(n) / n))
            ramp = self.reference * (w if self.reference.ndim == 1 else w[:, None])
            self.rig.run_iteration(ramp, np.zeros_like(self.reference))
        self._warm()

    # ------------------------------------------------------------------ main loop
    def run(self, callback: Callable[[int, float], bool | None] | None = None) -> IlcResult:
        """Run (or continue) the experiment; ``callback(j, rms)`` may return False to stop early."""
        memory = int(getattr(self.law, "memory", 1))
        log = None
        try:
            if self._resume_from is not None:
                log = self._open_resumed()
                us, es, rms, u, start = self._continue(log, memory)
            else:
                if self.log_path is not None:
                    log = IlcLog.create(self.log_path, self.reference, self._header(), self.overwrite)
                self._flags = None                 # u0 was made by no update
                self._start()
                us, es, rms, u, start = [], [], [], self.u0.copy(), 0
            return self._iterate(log, us, es, rms, u, start, memory, callback)
        finally:
            if log is not None:
                log.close()

    def _iterate(self, log, us, es, rms, u, start, memory, callback) -> IlcResult:
        kept_e, kept_u, kept_active = [], [], []
        y = None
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
            try:
                y = self._trial(u)
            except ActuatorLimitError as exc:
                stop = "actuator-limit"
                why = exc.problem
                message = (f"iteration {j}: {why}; learning stopped, this trial not recorded. Check "
                           "max|Q(1-LT)| < 1 (nanopos ilc analyze) or reduce the amplitude")
                break
            require(y.shape == self.reference.shape,
                    f"the rig returned shape {y.shape}, expected {self.reference.shape}")
            e = self.reference - y
            r = _rms(e)
            if not np.isfinite(r):
                stop, message = "diverged", f"iteration {j}: the error is not finite"
                break
            state = self.rig.get_state() if hasattr(self.rig, "get_state") else ""
            flags = self._flags if self._constrained else None
            if flags is None and self._constrained:
                flags = np.zeros(len(self._active_columns()), "u1")      # the initial input: no update
            if log is not None:
                log.append(u, e, y, r, state, flags)
            if flags is not None:
                cols = self._active_columns()
                kept_active.append([c for c, f in zip(cols, flags) if f])
            us.append(u)
            es.append(e)
            us, es = us[-memory:], es[-memory:]
            if self.keep_history:
                kept_e.append(e)
                kept_u.append(u)
            grow = grow + 1 if (rms and r > rms[-1]) else 0
            rms.append(r)
            u = self._next_input(us, es)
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
                         u, stop, message, len(rms), kept_e, kept_u, list(self.notes),
                         self._active_columns(), kept_active)

    def _active_columns(self) -> list[str]:
        """Names of the constraint flags (``prefix + family``), as in the log's ``constraints/active_columns``."""
        return [p + f for p, law in self._constrained for f in limit_families(law.limits)]

    def _next_input(self, us, es) -> np.ndarray:
        """The law's next input; laws with ``needs_trial`` get :meth:`_extra_trial` to measure on the rig.

        For constrained laws the active flags of this update are kept (:attr:`_flags`) for the
        iteration that applies the input.
        """
        if getattr(self.law, "needs_trial", False):
            u = self.law.update(us, es, trial=self._extra_trial)
        else:
            u = self.law.update(us, es)
        if self._constrained:
            flags = []
            for prefix, law in self._constrained:
                active = getattr(law.last, "active", None) or {}
                flags += [bool(active.get(f, False)) for f in limit_families(law.limits)]
            self._flags = np.asarray(flags, "u1")
        return u

    def _extra_trial(self, v: np.ndarray) -> np.ndarray:
        """One unrecorded trial from rest with zero reference and ILC input ``v`` [m]: the output G v [m]."""
        v = np.asarray(v, dtype=float)
        require(v.shape == self.reference.shape, f"extra trial input must have shape {self.reference.shape}")
        rest_rig(self.rig)
        self.extra_trials += 1
        y = np.asarray(self.rig.run_iteration(np.zeros_like(self.reference), v), dtype=float)
        require(y.shape == self.reference.shape, f"the rig returned shape {y.shape}, expected {self.reference.shape}")
        return y

    def _trial(self, u: np.ndarray) -> np.ndarray:
        """One recorded trial with input ``u`` in the run's trial mode; the measured output [m]."""
        if self.trial_mode == "reset":
            rest_rig(self.rig)
        for _ in range(self.settle_periods):
            self.rig.run_iteration(self.reference, u)
        return np.asarray(self.rig.run_iteration(self.reference, u), dtype=float)

    def _warm(self, u=None, count: int | None = None) -> None:
        u = np.zeros_like(self.reference) if u is None else u
        for _ in range(self.warmup if count is None else count):
            self.rig.run_iteration(self.reference, u)


def _logged_mode(logged: dict) -> tuple[str, int]:
    """(trial mode, settle periods) of a log's attrs; older logs ran back to back (settle, 0)."""
    try:
        return str(logged.get("trial_mode", "settle")), int(logged.get("settle_periods", 0))
    except (TypeError, ValueError):
        raise NanoposError("damaged ILC log (its settle_periods attribute is not an integer)") from None


def read_log(path: str | Path) -> dict:
    """Everything in an ILC log as numpy arrays (reference, u, e, y, rms_error, attrs).

    ``attrs``: the file's attributes and those of its ``identity`` / ``constraints`` groups (as
    ``"identity/--law"``, ...); ``constraint_active`` (J, L) and ``active_columns`` for
    constrained runs (None / [] otherwise).
    """
    import h5py

    p = Path(path)
    require(p.exists(), f"{p}: no such file")
    try:
        with h5py.File(p, "r") as f:
            require(f.attrs.get("format") == LOG_FORMAT, f"{p}: not a nanopos ILC log (format {LOG_FORMAT})")
            attrs = header_attrs(f, strict=False)
            return {"reference": f["reference"][()], "u": f["u"][()], "e": f["e"][()], "y": f["y"][()],
                    "rms_error": f["rms_error"][()], "attrs": attrs,
                    "row_sha256": f["row_sha256"].asstr()[()] if "row_sha256" in f else None,
                    "constraint_active": f[ACTIVE][()].astype(bool) if ACTIVE in f else None,
                    "active_columns": list(attrs.get("constraints/active_columns") or [])}
    except OSError as exc:
        raise NanoposError(f"{p}: not a readable HDF5 file ({exc})") from None
