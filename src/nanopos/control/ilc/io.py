"""Offline ILC for rigs that run their own real-time loop: config, recorded iterations, next input.

``nanopos ilc update --log trial.h5|.mat|.csv --config ilc.toml --out u_next.csv`` reads
one recorded iteration (error e [m] and the ILC input u [m] that was applied), computes
u_next with the configured law and writes it as CSV.  Inputs of the wrong length, with
NaNs, or recorded at a sample rate other than the configured one are refused.

Config (TOML, SI units)::

    fs_hz = 10000.0            # loop / sample rate [Hz]
    n_samples = 5000           # samples per iteration
    law = "classical"          # classical | excess-zero | norm-optimal | gradient | constrained
    boundary = "periodic"      # periodic (continuous operation) | pad (finite trials)
    trial_mode = "settle"      # reset | settle | periodic (docs/ilc.md, Trial modes); reset implies boundary = "pad"

    [learning]
    kind = "phase-lead"        # phase-lead | zpetc | zmetc | nmp-ignore | shaped
    gain = 0.5                 # λ
    lead_samples = 6           # γ (phase-lead, shaped)
    loop = "single-axis"       # T(z) for zpetc/zmetc/nmp-ignore/norm-optimal: single-axis | xy | a system file | a closed-loop model .toml
    loop_gain_factor = 1.0
    # shaped: low_gain, high_gain, corner_hz ; norm-optimal: input_weight, rate_weight

    [robustness]
    kind = "butterworth"       # butterworth | none
    order = 7
    cutoff_hz = 400.0

    [constraints]              # law = "constrained" only; absent keys: the system's (learning.loop)
    command_max_v = 5.0        # limits [SI, unit in the name]: input_max_m, command_max_v, current_max_a,
    power_max_w = 20.0         #   power_max_w, slew_max_m_per_s, error_band_m, stroke_m (false: no limit)
    margin = 0.9               # every limit x margin (0 < margin <= 1)
    rate_weight = 0.1          # weights of J: error_weight (1), input_weight (0), rate_weight (0.1)

    [signals]                  # names of the recorded signals (defaults shown)
    error = ["e", "error", "tracking_error"]
    input = ["u", "ilc_input", "u_ilc"]
    time = ["t", "time", "t_s"]
    reference = ["r", "reference", "y_d"]     # constrained law: the reference [m] (else e + output)
    output = ["y", "position", "output"]      #   the measured output [m]
    command = ["command", "command_v"]        #   measured controller command [V] (optional)
    current = ["current", "current_a"]        #   measured coil current [A] (optional)

Recorded iterations: a nanopos HDF5 log (last iteration), a MAT file (flat variables, or a
dSPACE ControlDesk-style struct with ``X.Data`` time and ``Y(i).Name/Data`` signals; MATLAB
v7.3 files, which are HDF5, with flat variables) or a CSV file with a header row (``t, e, u``
by default; ``# fs_hz = ...`` comment allowed; every column name once; numbers read by
:func:`numpy.loadtxt`).  Only regular files
are read (a FIFO, device or folder is refused at once), up to a size cap per format
(:data:`nanopos.validate.MAX_FILE_BYTES`).

The constrained law (:mod:`nanopos.control.ilc.constrained`) needs the loop's paths to the
command and current, so ``learning.loop`` must name a system (``single-axis``, ``xy``: its
first axis, or a system file) at the config's ``fs_hz``; the limits of ``[constraints]``
default to the system's (:func:`~nanopos.control.ilc.constrained.constraints_from_system`)
scaled by ``margin`` (default :data:`DEFAULT_MARGIN`).  The command, current and stroke
limits need the reference of the recorded iteration (``reference``, or ``error + output``;
a nanopos HDF5 log stores it) or the measured command / current.
"""

from __future__ import annotations

import io as _io
import math
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from nanopos.control.ilc import filters as F
from nanopos.control.ilc.constrained import LIMIT_KEYS
from nanopos.params import load_model_tf
from nanopos.control.ilc import update as U
from nanopos.fileio import read_csv_table, read_hdf5_numeric, reading_hdf5, write_text_atomic
from nanopos.errors import NanoposError, require
from nanopos.validate import MAX_FILE_BYTES, regular_file

LAWS = ("classical", "excess-zero", "norm-optimal", "gradient", "constrained")
LEARNING = ("phase-lead", "zpetc", "zmetc", "nmp-ignore", "shaped")
DEFAULT_SIGNALS = {"error": ["e", "error", "tracking_error"], "input": ["u", "ilc_input", "u_ilc"],
                   "time": ["t", "time", "t_s"],
                   # read for the constrained law only
                   "reference": ["r", "reference", "y_d"], "output": ["y", "position", "output"],
                   "command": ["command", "command_v"], "current": ["current", "current_a"]}
#: keys of the ``[constraints]`` table: the limits [SI, unit in the name] (a positive number, or
#: ``false`` for no limit), the coil resistance for the power limit, the margin and the weights of J
CONSTRAINT_KEYS = LIMIT_KEYS + ("coil_resistance_ohm", "margin", "error_weight", "input_weight", "rate_weight")
#: default ``margin`` of the constrained law (every limit x 0.9: room for noise and model error)
DEFAULT_MARGIN = 0.9
#: default weights q, r, s of the constrained law's cost q||e+||^2 + r||u+||^2 + s||u+ - u||^2
DEFAULT_WEIGHTS = {"error_weight": 1.0, "input_weight": 0.0, "rate_weight": 0.1}
_UNITS = {"m": "m", "v": "V", "a": "A", "w": "W", "s": "m/s", "ohm": "ohm"}


def quiet_paths(system_paths, system, loop_gain_factor: float):
    """``system_paths(system, loop_gain_factor)`` without scipy's note on the Lyapunov solve that scales
    the states ("eigenvalue pair whose sum is very close to zero": the loop's integrator pole pair;
    the scaling only conditions the QP, the paths are exact).

    Parameters
    ----------
    system_paths : callable
        :func:`nanopos.control.ilc.constrained.system_paths` (passed in, so this module imports it lazily).
    system : str or pathlib.Path
        A bundled system name (``single-axis``, ``xy``) or a system file.
    loop_gain_factor : float
        Scale of the feedback controller [-].

    Returns
    -------
    LoopPaths
        What ``system_paths`` returns: the closed loop's paths from the ILC input to error, command
        and current.
    """
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*eigenvalue pair whose sum is very close to",
                                category=RuntimeWarning)
        return system_paths(system, loop_gain_factor)


def check_constraints(table: dict, where: str, label: str = "[constraints]") -> dict:
    """A ``[constraints]`` table (or ``--constraint KEY=VALUE`` pairs) checked: one-line errors naming
    ``where`` (the file) and ``label`` (the table or option).

    Parameters
    ----------
    table : dict
        The table: keys of :data:`CONSTRAINT_KEYS`; limits positive numbers in the unit their name
        ends in (``_m``, ``_v``, ``_a``, ``_w``, ``_m_per_s``, ``_ohm``) or ``false``; ``margin`` in
        (0, 1]; ``error_weight`` > 0, ``input_weight`` and ``rate_weight`` >= 0, not both 0.
    where : str
        The file named at the start of an error ("" for none).
    label : str
        The table or option named in an error.

    Returns
    -------
    dict
        The table with numbers as floats and ``false`` as None (no limit).

    Raises
    ------
    NanoposError
        An unknown key or a value out of its range.
    """
    at = f"{where}: " if where else ""
    require(isinstance(table, dict), f"{at}{label} must be a table, got {table!r}")
    extra = sorted(set(table) - set(CONSTRAINT_KEYS))
    require(not extra, f"{at}unknown key(s) in {label}: {', '.join(extra)}; allowed: {', '.join(CONSTRAINT_KEYS)}")
    where = f"{at}{label}"
    out = {}
    for k, v in table.items():
        num = isinstance(v, (int, float)) and not isinstance(v, bool)
        fin = num and math.isfinite(v)
        if k in LIMIT_KEYS or k == "coil_resistance_ohm":
            unit = _UNITS[k.rsplit("_", 1)[-1]]
            require(v is False or (fin and v > 0), f"{where} {k} must be a positive finite number "
                    f"[{unit}] (or false for no limit), got {v!r}")
            out[k] = None if v is False else float(v)
        elif k == "margin":
            require(fin and 0 < v <= 1, f"{where} margin must be a number in (0, 1] (every limit x "
                                        f"margin), got {v!r}")
            out[k] = float(v)
        else:
            low = "> 0" if k == "error_weight" else ">= 0"
            require(fin and (v > 0 if k == "error_weight" else v >= 0),
                    f"{where} {k} must be a finite number {low}, got {v!r}")
            out[k] = float(v)
    w = {**DEFAULT_WEIGHTS, **{k: v for k, v in out.items() if k in DEFAULT_WEIGHTS}}
    require(w["input_weight"] + w["rate_weight"] > 0,
            f"{where} input_weight and rate_weight cannot both be 0 (the update would be unbounded)")
    return out


@dataclass
class IlcConfig:
    """A parsed offline-ILC configuration (see module docstring); built by :func:`load_config`.

    Attributes
    ----------
    fs_hz : float
        Loop / sample rate of the recorded iterations [Hz].
    n_samples : int
        Samples per iteration (>= 8).
    law : str
        One of :data:`LAWS`.
    boundary : str
        ``periodic`` (continuous operation) or ``pad`` (finite trials).
    learning : dict
        The ``[learning]`` table (``kind`` of :data:`LEARNING`, ``gain``, ``lead_samples``, ``loop``, ...).
    robustness : dict
        The ``[robustness]`` table (``kind`` butterworth or none, ``order``, ``cutoff_hz`` [Hz]).
    signals : dict of str to list of str
        Accepted names of each recorded signal, by role (:data:`DEFAULT_SIGNALS`).
    base : pathlib.Path or None
        Folder of the config file: a relative ``learning.loop`` path starts here.
    trial_mode : str
        How the rig runs its trials: ``reset``, ``settle`` or ``periodic`` (refused: needs a stream).
    constraints : dict
        The checked ``[constraints]`` table (:func:`check_constraints`), law ``constrained`` only.
    """

    fs_hz: float
    n_samples: int
    law: str = "classical"
    boundary: str = "periodic"
    learning: dict = field(default_factory=lambda: {"kind": "phase-lead", "gain": 0.5, "lead_samples": 6})
    robustness: dict = field(default_factory=lambda: {"kind": "butterworth", "order": 7, "cutoff_hz": 400.0})
    signals: dict = field(default_factory=lambda: dict(DEFAULT_SIGNALS))
    base: Path | None = None      # folder of the config file: relative learning.loop paths start here
    trial_mode: str = "settle"    # how the rig runs its trials: reset | settle | periodic
    constraints: dict = field(default_factory=dict)   # [constraints] (law = "constrained"), checked

    def __post_init__(self):
        from nanopos.control.ilc.analysis import TRIAL_MODES

        require(self.trial_mode in TRIAL_MODES,
                f"config: trial_mode must be one of {', '.join(TRIAL_MODES)}, got '{self.trial_mode}'")
        require(not (self.trial_mode == "reset" and self.boundary == "periodic"),
                "config: trial_mode = \"reset\" runs finite trials; use boundary = \"pad\" (the default for reset)")
        require(self.trial_mode != "periodic",
                "config: trial_mode = \"periodic\" needs the stream update over several consecutive periods, which "
                "`nanopos ilc update` (one recorded iteration) cannot make; record after settle periods "
                "(trial_mode = \"settle\") or reset between trials")
        require(isinstance(self.fs_hz, (int, float)) and math.isfinite(self.fs_hz) and self.fs_hz > 0,
                f"config: fs_hz must be a positive number, got {self.fs_hz!r}")
        require(isinstance(self.n_samples, int) and self.n_samples >= 8,
                f"config: n_samples must be an integer >= 8, got {self.n_samples!r}")
        require(self.law != "model-free", "config: law = \"model-free\" measures the adjoint with an extra trial on "
                "the rig (nanopos ilc run --law model-free --trial-mode reset); one recorded iteration cannot give it")
        require(self.law in LAWS, f"config: law must be one of {', '.join(LAWS)}, got '{self.law}'")
        require(self.boundary in F.BOUNDARIES, f"config: boundary must be one of {', '.join(F.BOUNDARIES)}")
        kind = self.learning.get("kind", "phase-lead")
        require(kind in LEARNING, f"config: learning.kind must be one of {', '.join(LEARNING)}, got '{kind}'")
        require(not self.constraints or self.law == "constrained",
                f"config: [constraints] applies to law = \"constrained\"; this config has law = \"{self.law}\"")
        if self.law == "constrained":
            misplaced = sorted(set(self.learning) & {"input_weight", "rate_weight"})
            require(not misplaced, f"config: the constrained law's weights go in [constraints] "
                                   f"({', '.join(misplaced)} found in [learning])")
            self.constraints = check_constraints(self.constraints, "config")

    # ------------------------------------------------------------------ building
    def _loop(self):
        from nanopos.control.ilc import rig as R

        name = str(self.learning.get("loop", "single-axis"))
        k = float(self.learning.get("loop_gain_factor", 1.0))
        require(math.isfinite(k) and 0 < k <= 1e3, f"config: learning.loop_gain_factor must be in (0, 1000], got {k}")
        name = {"single_axis": "single-axis", "xy_axis": "xy"}.get(name, name)
        if name.endswith(".toml"):
            path = Path(name) if Path(name).is_absolute() or self.base is None else self.base / name
            if _is_model_file(path):
                import control

                return control.sample_system(control.ss(load_model_tf(path)), 1.0 / self.fs_hz, "zoh")
            name = str(path)
        elif name not in ("single-axis", "xy"):
            raise NanoposError(f"config: learning.loop must be single-axis, xy, a system file or a closed-loop "
                               f"model file (.toml), got '{name}'")
        return R.system_loop(name, 0, k, self.fs_hz)[0]

    def system(self):
        """The system ``learning.loop`` names (bundled name or file), for the constrained law.

        Returns
        -------
        str or pathlib.Path
            ``single-axis``, ``xy`` or the system file's path.
        """
        name = str(self.learning.get("loop", "single-axis"))
        name = {"single_axis": "single-axis", "xy_axis": "xy"}.get(name, name)
        if name.endswith(".toml"):
            path = Path(name) if Path(name).is_absolute() or self.base is None else self.base / name
            require(not _is_model_file(path), f"config: law = \"constrained\" needs the loop's plant, controller "
                    f"and limits: learning.loop must name a system (single-axis, xy or a system file), not the "
                    f"closed-loop model file {path}")
            return path
        require(name in ("single-axis", "xy"), f"config: learning.loop must be single-axis, xy or a system file "
                                               f"for law = \"constrained\", got '{name}'")
        return name

    def build_constraints(self):
        """The :class:`~nanopos.control.ilc.constrained.IlcConstraints` of ``[constraints]``: each key absent
        from the table is the system's (``learning.loop``), every limit x ``margin``."""
        from nanopos.control.ilc.constrained import constraints_from_system

        c = self.constraints
        over = {k: v for k, v in c.items() if k in LIMIT_KEYS or k == "coil_resistance_ohm"}
        return constraints_from_system(self.system(), float(c.get("margin", DEFAULT_MARGIN)), **over)

    def weights(self) -> dict:
        """error_weight, input_weight, rate_weight of the constrained law (``[constraints]``, else the defaults)."""
        return {k: float(self.constraints.get(k, v)) for k, v in DEFAULT_WEIGHTS.items()}

    def learning_filter(self) -> F.IlcFilter:
        """L(z) from ``[learning]``."""
        lr = self.learning
        kind = lr.get("kind", "phase-lead")
        gain = float(lr.get("gain", 0.5))
        if kind == "phase-lead":
            return F.phase_lead(gain, int(lr.get("lead_samples", 0)), self.fs_hz)
        if kind == "shaped":
            return F.shaped_gain(float(lr.get("low_gain", gain)), float(lr.get("high_gain", gain / 2)),
                                 float(lr.get("corner_hz", 50.0)), int(lr.get("lead_samples", 0)), self.fs_hz)
        inv = {"zpetc": F.zpetc, "zmetc": F.zmetc, "nmp-ignore": F.nmp_ignore}[kind]
        return inv(self._loop(), gain)

    def q_filter(self) -> F.IlcFilter:
        """Q(z) from ``[robustness]``."""
        rb = self.robustness
        kind = rb.get("kind", "butterworth")
        if kind == "none":
            return F.unity_q(self.fs_hz)
        require(kind == "butterworth", f"config: robustness.kind must be butterworth or none, got '{kind}'")
        return F.butterworth_q(int(rb.get("order", 7)), float(rb.get("cutoff_hz", 400.0)), self.fs_hz)

    def build_law(self, reference=None):
        """The configured update law.

        Parameters
        ----------
        reference : ndarray, shape (n_samples,), optional
            The recorded iteration's reference [m]; used by the constrained law only.

        Returns
        -------
        object
            A :class:`~nanopos.control.ilc.update.ClassicalIlc`, ``ExcessZeroIlc``, ``NormOptimalIlc``,
            :class:`~nanopos.control.ilc.gradient.GradientIlc` or
            :class:`~nanopos.control.ilc.constrained.ConstrainedIlc`.
        """
        if self.law == "constrained":
            from nanopos.control.ilc.constrained import ConstrainedIlc, system_paths

            k = float(self.learning.get("loop_gain_factor", 1.0))
            require(math.isfinite(k) and 0 < k <= 1e3,
                    f"config: learning.loop_gain_factor must be in (0, 1000], got {k}")
            paths = quiet_paths(system_paths, self.system(), k)
            require(abs(paths.fs_hz - self.fs_hz) <= 1e-6 * self.fs_hz,
                    f"config: fs_hz = {self.fs_hz:g} Hz but the system {self.learning.get('loop', 'single-axis')} "
                    f"runs its loop at {paths.fs_hz:g} Hz (the constrained law's paths are the system's)")
            return ConstrainedIlc(paths, self.build_constraints(), reference, boundary=self.boundary,
                                  **self.weights())
        if self.law == "gradient":             # step γ = learning.gain / ||T||²∞ (0 < gain < 2)
            from nanopos.control.ilc.gradient import GradientIlc

            return GradientIlc(self._loop(), self.fs_hz, float(self.learning.get("gain", 1.0)), self.q_filter(),
                               self.boundary)
        if self.law == "norm-optimal":
            lr = self.learning
            return U.NormOptimalIlc(self._loop(), self.fs_hz, float(lr.get("input_weight", 0.0)),
                                    float(lr.get("rate_weight", 0.1)))
        L, Q = self.learning_filter(), self.q_filter()
        if self.law == "excess-zero":
            return U.ExcessZeroIlc(L, Q, self.boundary)
        return U.ClassicalIlc(L, Q, self.boundary)


# allowed keys of the config's tables and their kinds: "num" real number, "int" integer, "str" string
_TABLE_KEYS = {
    "learning": {"kind": "str", "gain": "num", "lead_samples": "int", "loop": "str", "loop_gain_factor": "num",
                 "low_gain": "num", "high_gain": "num", "corner_hz": "num", "input_weight": "num",
                 "rate_weight": "num"},
    "robustness": {"kind": "str", "order": "int", "cutoff_hz": "num"},
}
# longest iteration accepted [samples] (as the twin's run limit: 2000 s at 10 kHz)
MAX_SAMPLES = 20_000_000


def _check_types(p: Path, data: dict) -> None:
    """One-line errors for wrong TOML types, unknown keys and absurd sizes (before anything is built)."""
    for key in ("fs_hz",):
        v = data[key]
        require(isinstance(v, (int, float)) and not isinstance(v, bool), f"{p}: {key} must be a number, got {v!r}")
    for key in ("law", "boundary", "trial_mode"):
        if key in data:
            require(isinstance(data[key], str), f"{p}: {key} must be a string, got {data[key]!r}")
    n = data["n_samples"]
    require(isinstance(n, int) and not isinstance(n, bool) and 8 <= n <= MAX_SAMPLES,
            f"{p}: n_samples must be an integer in 8..{MAX_SAMPLES}, got {n!r}")
    for table, keys in _TABLE_KEYS.items():
        if table not in data:
            continue
        t = data[table]
        require(isinstance(t, dict), f"{p}: [{table}] must be a table, got {t!r}")
        extra = sorted(set(t) - set(keys))
        require(not extra, f"{p}: unknown key(s) in [{table}]: {', '.join(extra)}; allowed: {', '.join(keys)}")
        for k, v in t.items():
            kind = keys[k]
            ok = (isinstance(v, str) if kind == "str" else
                  isinstance(v, int) and not isinstance(v, bool) if kind == "int" else
                  isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v))
            want = {"str": "a string", "int": "an integer", "num": "a finite number"}[kind]
            require(ok, f"{p}: [{table}] {k} must be {want}, got {v!r}")
    if "constraints" in data:
        check_constraints(data["constraints"], str(p))
    if "signals" in data:
        sig = data["signals"]
        require(isinstance(sig, dict), f"{p}: [signals] must be a table, got {sig!r}")
        for k, v in sig.items():
            require(isinstance(v, str) or (isinstance(v, list) and v and all(isinstance(x, str) for x in v)),
                    f"{p}: [signals] {k} must be a name or a list of names, got {v!r}")


def load_config(path: str | Path) -> IlcConfig:
    """Parse an ``ilc.toml`` (errors name the file and the bad key).

    Parameters
    ----------
    path : str or pathlib.Path
        The configuration file (TOML, SI units; see the module docstring).

    Returns
    -------
    IlcConfig
        The checked configuration (for ``law = "constrained"`` its limits are built once here, so a
        bad override is refused at load time).

    Raises
    ------
    NanoposError
        One line naming the file and the key at fault.
    """
    from nanopos.validate import load_toml

    p = Path(path)
    data = load_toml(p, "ILC config file")
    known = {"fs_hz", "n_samples", "law", "boundary", "trial_mode", "learning", "robustness", "constraints", "signals"}
    extra = sorted(set(data) - known)
    require(not extra, f"{p}: unknown key(s) {', '.join(extra)}; allowed: {', '.join(sorted(known))}")
    require("fs_hz" in data and "n_samples" in data, f"{p}: fs_hz and n_samples are required")
    _check_types(p, data)
    signals = dict(DEFAULT_SIGNALS)
    for k, v in data.get("signals", {}).items():
        require(k in DEFAULT_SIGNALS, f"{p}: unknown signal role '{k}'; allowed: {', '.join(DEFAULT_SIGNALS)}")
        signals[k] = [v] if isinstance(v, str) else list(v)
    try:
        mode = data.get("trial_mode", "settle")
        cfg = IlcConfig(float(data["fs_hz"]), data["n_samples"], data.get("law", "classical"),
                        data.get("boundary", "pad" if mode == "reset" else "periodic"), dict(data.get("learning", {})),
                        dict(data.get("robustness", {"kind": "butterworth", "order": 7, "cutoff_hz": 400.0})),
                        signals, p.parent, mode, dict(data.get("constraints", {})))
        if cfg.law == "constrained":
            cfg.build_constraints()       # the system's limits with the overrides: refused here, in one line
        return cfg
    except NanoposError as exc:
        raise NanoposError(f"{p}: {exc}") from None


# ============================================================================ recorded data
@dataclass
class RecordedIteration:
    """One recorded iteration: error e [m], applied ILC input u [m], sample rate [Hz] (None if not recorded).

    Attributes
    ----------
    error : ndarray, shape (N,)
        Tracking error e [m].
    ilc_input : ndarray, shape (N,)
        The ILC input u [m] that was applied (zeros where the recording has none).
    fs_hz : float or None
        Sample rate [Hz] from the file or its time vector; None if the file does not say.
    source : str
        Where it was read from (file, and iteration for a nanopos log), named in errors.
    input_recorded : bool
        False: the recording has no input column and u = 0 is assumed (first iteration only).
    reference : ndarray, shape (N,), or None
        The reference y_d [m] (recorded, or error + output); read for the constrained law only.
    command_v : ndarray, shape (N,), or None
        Measured controller command [V]; constrained law only.
    current_a : ndarray, shape (N,), or None
        Measured coil current [A]; constrained law only.
    """

    error: np.ndarray
    ilc_input: np.ndarray
    fs_hz: float | None
    source: str
    input_recorded: bool = True  # False: no input column, u = 0 assumed (first iteration only)
    # read for the constrained law only (None: not recorded)
    reference: np.ndarray | None = None   # y_d [m] (recorded, or error + output)
    command_v: np.ndarray | None = None   # measured controller command [V]
    current_a: np.ndarray | None = None   # measured coil current [A]


def _pick(names: dict, wanted: list[str], source: str = ""):
    """The first signal named in ``wanted`` (case-insensitive); two names differing only in case are refused."""
    for w in wanted:
        hits = [k for k in names if k.lower() == w.lower()]
        if len(hits) > 1:
            raise NanoposError(f"{source}: signals {' and '.join(repr(h) for h in sorted(hits))} differ only in case; "
                               f"rename one so that '{w}' is unambiguous")
        if hits:
            return names[hits[0]]
    return None


def _fs_from_time(t: np.ndarray) -> float | None:
    t = np.asarray(t, float).ravel()
    if t.size < 2:
        return None
    d = np.diff(t)
    require(bool(np.all(np.isfinite(d))) and bool(np.all(d > 0)), "time vector must be finite and increasing")
    dt = float(np.median(d))
    require(float(np.max(np.abs(d - dt))) <= 1e-3 * dt, "time vector is not uniformly sampled")
    return 1.0 / dt


def _read_csv(p: Path, signals: dict, extra: bool = False) -> RecordedIteration:
    """A CSV recording (:func:`nanopos.fileio.read_csv_table`): a header row of column names, then rows
    of numbers; ``# fs_hz = ...`` (or ``# fs = ...``) gives the sample rate [Hz]."""
    table = read_csv_table(p, ignore_case=True)
    return _assemble(table.columns, signals, table.number("fs_hz", "fs"), str(p), extra)


def _read_mat(p: Path, signals: dict, extra: bool = False) -> RecordedIteration:
    import scipy.io

    try:
        m = scipy.io.loadmat(p, squeeze_me=True, struct_as_record=False)
    except NotImplementedError:  # MATLAB v7.3 = HDF5 (the reader the identification data share)
        m, _ = read_hdf5_numeric(p)
        m = {k: v for k, v in m.items() if "/" not in k and not k.startswith("#")}
    except Exception as exc:
        raise NanoposError(f"{p}: not a readable MAT file ({exc})") from None
    cols = {k: v for k, v in m.items() if not k.startswith("__")}
    fs = None
    # dSPACE ControlDesk export: one struct with X (time) and Y (named signals)
    for v in list(cols.values()):
        if hasattr(v, "X") and hasattr(v, "Y"):
            try:
                ys = np.atleast_1d(v.Y)
                flat = {str(getattr(y, "Name", f"y{i}")).split("/")[-1].strip('"'): np.asarray(y.Data)
                        for i, y in enumerate(ys)}
                flat["t"] = np.asarray(np.atleast_1d(v.X)[0].Data)
            except (AttributeError, IndexError, TypeError) as exc:
                raise NanoposError(f"{p}: malformed dSPACE-style struct (X.Data / Y(i).Name, Y(i).Data expected: "
                                   f"{exc})") from None
            cols = flat
            break
    if "fs_hz" in cols or "fs" in cols:
        fs = _scalar_fs(cols.get("fs_hz", cols.get("fs")), str(p))
    return _assemble({k: np.asarray(v) for k, v in cols.items()}, signals, fs, str(p), extra)


def _scalar_fs(v, source: str) -> float:
    """A recorded sample rate [Hz] as a positive float, or a one-line error."""
    try:
        a = np.asarray(v, dtype=float).ravel()
    except (TypeError, ValueError):
        raise NanoposError(f"{source}: the sample rate fs must be a number of Hz, got {v!r}") from None
    require(a.size == 1 and math.isfinite(a[0]) and a[0] > 0,
            f"{source}: the sample rate fs must be one positive number of Hz, got {v!r}")
    return float(a[0])


def _read_h5(p: Path, signals: dict, extra: bool = False) -> RecordedIteration:
    import h5py

    from nanopos.control.ilc.runner import LOG_FORMAT
    from nanopos.fileio import open_hdf5_readonly

    fh = open_hdf5_readonly(p)
    with reading_hdf5(p):   # any h5py error on a damaged file: one line naming it
        with fh as f:
            if f.attrs.get("format") == LOG_FORMAT:
                for k in ("e", "u"):
                    require(k in f and isinstance(f[k], h5py.Dataset) and f[k].ndim >= 2,
                            f"{p}: damaged ILC log (no '{k}' iterations dataset)")
                require("fs_hz" in f.attrs, f"{p}: damaged ILC log (no fs_hz attribute)")
                require(f["e"].shape[0] >= 1, f"{p}: the ILC log holds no iteration yet")
                src = f"{p} (iteration {f['e'].shape[0] - 1})"
                ref = None
                if extra and "reference" in f and isinstance(f["reference"], h5py.Dataset):
                    ref = _signal(f["reference"][()], "reference", src)
                return RecordedIteration(_signal(f["e"][-1], "error", src), _signal(f["u"][-1], "ILC input", src),
                                         _scalar_fs(f.attrs["fs_hz"], str(p)), src, reference=ref)
            cols = {k: f[k][()] for k in f.keys() if isinstance(f[k], h5py.Dataset)}
            fs = _scalar_fs(f.attrs["fs_hz"], str(p)) if "fs_hz" in f.attrs else None
    return _assemble(cols, signals, fs, str(p), extra)


def _signal(x, name: str, source: str) -> np.ndarray:
    """A recorded signal as a 1-D float array [SI], or a one-line error naming what is wrong."""
    a = np.asarray(x)
    require(a.dtype.kind in "biuf", f"{source}: the {name} must be real numbers, got {a.dtype.kind!r} data "
                                    f"({'complex' if a.dtype.kind == 'c' else a.dtype})")
    a = np.squeeze(a.astype(float))
    require(a.ndim == 1, f"{source}: the {name} must be one signal (a vector), got shape {np.shape(x)}")
    return a


def _assemble(cols: dict, signals: dict, fs: float | None, source: str, extra: bool = False) -> RecordedIteration:
    """The recording's signals by role (``extra``: also reference/output/command/current, for the constrained law)."""
    e = _pick(cols, signals["error"], source)
    require(e is not None, f"{source}: no error signal named {' / '.join(signals['error'])} "
                           f"(found: {', '.join(sorted(cols)) or 'nothing'})")
    u = _pick(cols, signals["input"], source)
    t = _pick(cols, signals["time"], source)
    if t is not None:
        try:
            fs_t = _fs_from_time(_signal(t, "time vector", source))
        except NanoposError as exc:
            raise NanoposError(f"{source}: {exc}" if not str(exc).startswith(source) else str(exc)) from None
        if fs is not None and fs_t is not None:
            require(abs(fs - fs_t) <= 1e-6 * fs, f"{source}: fs_hz {fs} disagrees with the time vector ({fs_t:.6g} Hz)")
        fs = fs_t if fs is None else fs
    e = _signal(e, "error", source)
    recorded = u is not None
    u = np.zeros_like(e) if u is None else _signal(u, "ILC input", source)
    require(u.shape == e.shape, f"{source}: error and ILC input have different lengths ({e.size} vs {u.size})")
    rec = RecordedIteration(e, u, fs, source, recorded)
    if extra:
        names = {"reference": "reference", "output": "output", "command": "command", "current": "current"}
        got = {}
        for role, what in names.items():
            x = _pick(cols, signals[role], source)
            if x is not None:
                got[role] = _signal(x, what, source)
                require(got[role].shape == e.shape, f"{source}: the {what} and the error have different lengths "
                                                    f"({got[role].size} vs {e.size})")
        rec.reference = got.get("reference", e + got["output"] if "output" in got else None)
        rec.command_v, rec.current_a = got.get("command"), got.get("current")
    return rec


def read_recorded_iteration(path: str | Path, config: IlcConfig) -> RecordedIteration:
    """Read and validate one recorded iteration against ``config`` (length, NaN, sample rate).

    Parameters
    ----------
    path : str or pathlib.Path
        A nanopos ILC log (``.h5``, its last iteration), a MAT file or a CSV file (module docstring).
    config : IlcConfig
        The configuration: signal names, ``n_samples`` and ``fs_hz`` to check against.

    Returns
    -------
    RecordedIteration
        The iteration (with reference, command and current where the constrained law reads them).

    Raises
    ------
    NanoposError
        An unreadable file, a missing signal, a wrong length or rate, or NaN samples.
    """
    p = Path(path)
    ext = p.suffix.lower()
    fmt = {".h5": "hdf5", ".hdf5": "hdf5", ".mat": "mat", ".csv": "csv"}.get(ext)
    if fmt is None:
        raise NanoposError(f"{p}: unsupported log type '{ext}'; use .h5, .mat or .csv")
    # an ILC log holds every iteration and only the last is read: no size cap for .h5
    regular_file(p, "recorded iteration", None if fmt == "hdf5" else MAX_FILE_BYTES[fmt])
    extra = config.law == "constrained"
    if ext in (".h5", ".hdf5"):
        rec = _read_h5(p, config.signals, extra)
    elif ext == ".mat":
        rec = _read_mat(p, config.signals, extra)
    elif ext == ".csv":
        rec = _read_csv(p, config.signals, extra)
    else:
        raise NanoposError(f"{p}: unsupported log type '{ext}'; use .h5, .mat or .csv")
    validate_iteration(rec, config)
    return rec


def validate_iteration(rec: RecordedIteration, config: IlcConfig) -> None:
    """Refuse NaNs, wrong length and a mismatched sample rate (one-line NanoposError).

    Parameters
    ----------
    rec : RecordedIteration
        The iteration read.
    config : IlcConfig
        Gives ``n_samples`` and ``fs_hz`` [Hz] (a rate within 1e-6 relative is accepted).

    Raises
    ------
    NanoposError
        The first problem found.
    """
    for name, x in (("error", rec.error), ("ILC input", rec.ilc_input), ("reference", rec.reference),
                    ("measured command", rec.command_v), ("measured current", rec.current_a)):
        if x is None:
            continue
        require(x.shape == rec.error.shape,
                f"{rec.source}: the {name} has {x.size} samples, the error {rec.error.size}")
        bad = int(np.count_nonzero(~np.isfinite(x)))
        require(bad == 0, f"{rec.source}: the {name} contains {bad} NaN/infinite sample(s); refusing to learn from it")
    require(rec.error.size == config.n_samples,
            f"{rec.source}: {rec.error.size} samples recorded, the config expects n_samples = {config.n_samples}")
    if rec.fs_hz is not None:
        require(abs(rec.fs_hz - config.fs_hz) <= 1e-6 * config.fs_hz,
                f"{rec.source}: recorded at {rec.fs_hz:.6g} Hz, the config expects fs_hz = {config.fs_hz:.6g} Hz")


def next_input(rec: RecordedIteration, config: IlcConfig) -> np.ndarray:
    """u_next [m] from one recorded iteration with the configured law.

    Parameters
    ----------
    rec : RecordedIteration
        The recorded iteration (error and applied input).
    config : IlcConfig
        The configuration that builds the law.

    Returns
    -------
    ndarray, shape (n_samples,)
        The ILC input for the next iteration [m].
    """
    return update_step(rec, config)[0]


def update_step(rec: RecordedIteration, config: IlcConfig):
    """(u_next [m], the constrained step's :class:`~nanopos.control.ilc.constrained.StepResult` or None).

    The constrained law takes the recorded reference and, where recorded, the measured command
    and current (the incremental form); a limit that needs a signal the recording lacks is
    refused in one line naming the signals it could use.

    Parameters
    ----------
    rec : RecordedIteration
        The recorded iteration.
    config : IlcConfig
        The configuration that builds the law.

    Returns
    -------
    u_next : ndarray, shape (n_samples,)
        The ILC input for the next iteration [m].
    step : StepResult or None
        The constrained step's result (active limits, duality gap); None for the other laws.

    Raises
    ------
    NanoposError
        A limit that needs a signal the recording lacks.
    """
    if config.law == "constrained":
        law = config.build_law(rec.reference)
        lim = law.limits
        names = lambda role: " / ".join(config.signals[role])  # noqa: E731
        if rec.reference is None:
            for need, measured, role, keys in ((lim.needs_command, rec.command_v, "command", "command_max_v"),
                                               (lim.needs_current, rec.current_a, "current",
                                                "current_max_a / power_max_w"),
                                               (lim.stroke_m is not None, None, None, "stroke_m")):
                if need and measured is None:
                    alt = f" or the measured {role} ({names(role)})" if role else ""
                    raise NanoposError(f"{rec.source}: the constrained law's {keys} limit needs the reference "
                                       f"({names('reference')}, or the output {names('output')}){alt}; the "
                                       "recording has neither (or set the limit to false in [constraints])")
        res = law.step(rec.ilc_input, rec.error, rec.command_v, rec.current_a)
        return res.u_next, res
    law = config.build_law()
    if hasattr(law, "L"):
        require(abs(law.L.fs - config.fs_hz) < 1e-9 * config.fs_hz, "learning filter rate differs from fs_hz")
    return law.update([rec.ilc_input], [rec.error]), None


def write_input_csv(path: str | Path, u: np.ndarray, fs_hz: float, force: bool = False,
                    notes: list[str] | tuple = ()) -> Path:
    """Write ``t_s, u_m`` CSV atomically; refuse to overwrite unless ``force``.

    Parameters
    ----------
    path : str or pathlib.Path
        The output CSV file.
    u : ndarray, shape (N,)
        The ILC input [m] (must be finite).
    fs_hz : float
        Sample rate [Hz], written as ``# fs_hz = ...`` and used for the ``t_s`` column [s].
    force : bool
        Replace an existing file.
    notes : sequence of str
        Extra ``#`` comment lines (e.g. the constrained step's limits and active flags).

    Returns
    -------
    pathlib.Path
        The file written.

    Raises
    ------
    NanoposError
        ``path`` is a folder or exists without ``force``, or ``u`` is not finite.
    """
    p = Path(path)
    require(not p.is_dir(), f"{p} is a folder; give --out a file name")
    require(not p.exists() or force, f"{p}: exists; pass --force to overwrite")
    require(bool(np.all(np.isfinite(u))), "refusing to write a non-finite ILC input")
    t = np.arange(len(u)) / fs_hz
    buf = _io.StringIO()
    buf.write(f"# fs_hz = {fs_hz:.10g}\n# nanopos ILC input for the next iteration [m]\n")
    for note in notes:
        buf.write("# " + " ".join(str(note).split()) + "\n")
    buf.write("t_s,u_m\n")
    np.savetxt(buf, np.column_stack([t, u]), delimiter=",", fmt="%.12g")
    return write_text_atomic(p, buf.getvalue(), overwrite=force)


def _is_model_file(path: Path) -> bool:
    """True for a model TOML (a [tf] table, as ``nanopos identify`` writes), False for a system file."""
    from nanopos.validate import load_toml

    require(path.exists(), f"config: learning.loop file {path} does not exist")
    data = load_toml(path, "learning.loop file")
    return "tf" in data and "axis" not in data


def config_template(loop: str = "single-axis", fs_hz: float = 10_000.0, n_samples: int = 5000,
                    law: str = "classical", limits: dict | None = None) -> str:
    """An annotated offline-ILC configuration (``nanopos ilc config --template``), SI units.

    Parameters
    ----------
    loop : str
        ``learning.loop``: ``single-axis``, ``xy``, a system file or a closed-loop model file.
    fs_hz : float
        Loop / sample rate [Hz].
    n_samples : int
        Samples per iteration.
    law : str
        One of :data:`LAWS`; ``constrained`` writes the ``[constraints]`` table active (else it is
        commented out).
    limits : dict, optional
        The system's limits to show as the defaults (``IlcConstraints.as_dict()``; None: no limit).

    Returns
    -------
    str
        The TOML text.
    """
    require(law in LAWS, f"law must be one of {', '.join(LAWS)}, got '{law}'")
    lim = dict(limits or {})
    c = "" if law == "constrained" else "# "

    def limit_line(key: str, what: str) -> str:
        v = lim.get(key)
        value = "false" if v is None else f"{float(v):.6g}"
        return f"{c}{key} = {value}".ljust(30) + f"# {what}"

    cons = "\n".join([
        f"{c}[constraints]".ljust(30) + "# law = \"constrained\": limits of the update, SI units in the key names;",
        "#".rjust(31) + " an absent key is the system's (learning.loop); false: no limit",
        limit_line("command_max_v", "controller command = DAC volts (min of DAC range, supply / amplifier gain)"),
        limit_line("current_max_a", "coil current (peak-force rating / force constant)"),
        limit_line("power_max_w", "coil power, as |i| <= sqrt(P / R) on every sample"),
        limit_line("stroke_m", "stage position |r - e| (the stroke)"),
        limit_line("input_max_m", "ILC input |u|"),
        limit_line("slew_max_m_per_s", "ILC input slew |du/dt|"),
        limit_line("error_band_m", "error band |e|"),
        f"{c}margin = {DEFAULT_MARGIN}".ljust(30) + "# every limit x margin, room for noise and model error (0..1]",
        f"{c}error_weight = 1.0".ljust(30) + "# q of J = q||e+||^2 + r||u+||^2 + s||u+ - u||^2",
        f"{c}input_weight = 0.0".ljust(30) + "# r",
        f"{c}rate_weight = 0.1".ljust(30) + "# s (larger: smaller, safer steps)",
    ])
    return f"""# nanopos offline ILC configuration: `nanopos ilc update --log TRIAL --config THIS --out u_next.csv`
fs_hz = {float(fs_hz)!r}            # loop / sample rate of the recorded iteration [Hz]
n_samples = {int(n_samples)}            # samples per iteration (one period of the reference)
law = "{law}"          # classical (Eq. 3.9) | excess-zero | norm-optimal | gradient | constrained
boundary = "periodic"      # periodic (continuous operation, as the thesis ran it) | pad (finite trials)
trial_mode = "settle"      # settle (record after the loop settled with the new input) | reset (pad boundary)

[learning]
kind = "phase-lead"        # phase-lead | zpetc | zmetc | nmp-ignore | shaped
gain = 0.5                 # learning gain lambda [-]
lead_samples = 6           # phase lead gamma [samples] (phase-lead, shaped)
loop = "{loop}"   # T(z) for zpetc/zmetc/nmp-ignore/norm-optimal (and the constrained law's system): single-axis | xy | a system file | a closed-loop model .toml
loop_gain_factor = 1.0     # scale of the feedback controller [-]

[robustness]
kind = "butterworth"       # butterworth (zero-phase Q) | none
order = 7
cutoff_hz = 400.0          # Q cutoff [Hz]

{cons}

[signals]                  # column / variable names accepted in the recording
error = ["e", "error", "tracking_error"]
input = ["u", "ilc_input", "u_ilc"]
time = ["t", "time", "t_s"]
reference = ["r", "reference", "y_d"]   # constrained law: the reference [m] (or error + output)
output = ["y", "position", "output"]    # constrained law: the measured output [m]
command = ["command", "command_v"]      # constrained law: measured controller command [V] (optional)
current = ["current", "current_a"]      # constrained law: measured coil current [A] (optional)
"""
