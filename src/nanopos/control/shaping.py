"""Loop-shaping controller design (issue 12, item 3).

Building blocks (continuous-time ``control.TransferFunction`` objects, SI units, frequencies
in hertz at this API's edge): :func:`gain`, :func:`integrator`, :func:`weak_integrator`,
:func:`lead`, :func:`lag`, :func:`notch`, :func:`skewed_notch`, :func:`lowpass1`,
:func:`lowpass2` and :func:`pid`.  A :class:`Controller` is a gain times a chain of
:class:`Block` s (kind + parameters), so that it can be written to and read back from a
controller file with its design recorded.

:func:`shape` tunes a controller to a target crossover frequency f_c [Hz] and phase margin
[deg] on a plant given as a measured FRF (:class:`~nanopos.control.frf_loop.FrfData`) or as
an LTI model: with a weak integrator (zero at f_c/5 by default), the user's notches and a
second-order low-pass roll-off, the lead network (1 to 3 equal stages, centred at or around
f_c) is solved for exactly the phase that the target margin needs at f_c and the gain for
|L(f_c)| = 1.  Among the placements (stages, centre, roll-off) the one that meets the phase
and gain margins, the limit on the peak of |S| and on the controller's high-frequency gain
with the lowest |S| peak is kept.  Everything is evaluated on the sampled loop: the plant
sampled by ZOH (or the measured FRF, which contains the hold), the controller as its Tustin
implementation at the loop rate and the implementation delay ``z^-d``; the chosen design is
then checked with :func:`nanopos.control.analysis.loop_margins` on
:func:`nanopos.control.analysis.sampled_loop` (or on the FRF loop).

Controller files (TOML) hold one ``[controller]`` table in the system description's filter
format (:class:`nanopos.system.FilterSpec`: kind "tf", factored gain/num/den, V/m), read by
:func:`read_controller_file`, and a ``[design]`` table with the targets, the blocks and the
achieved margins (informative, not read back).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field, replace
from pathlib import Path

import control
import numpy as np

from nanopos.control import analysis as an
from nanopos.control import frf_loop as fl
from nanopos.errors import NanoposError

TWO_PI = 2 * np.pi
MAX_STAGE_PHASE_DEG = 70.0       # most phase one lead stage is asked for
LEAD_STAGES = (1, 2, 3)
LEAD_CENTRES = (0.7, 0.85, 1.0, 1.2, 1.45)   # lead centre / f_c
LOWPASS_FACTORS = (None, 3.0, 5.0, 8.0)      # low-pass corner / f_c ("auto")
LOWPASS_ZETA = 0.7
INTEGRATOR_FACTOR = 5.0          # weak-integrator zero at f_c / this ("auto")
PM_TOL_DEG = 0.5
PENALTY_TOL = 1e-9            # relative shortfall of a screened design counted as none
DEFAULT_MAX_S_PEAK_DB = 6.0


# --------------------------------------------------------------------------- checks
def _pos(name: str, v, unit: str = "Hz") -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)) or not (
            math.isfinite(float(v)) and v > 0):
        raise NanoposError(f"{name} must be a positive finite number [{unit}], got {v!r}")
    return float(v)


F_BLOCK_HZ = (1e-6, 1e9)          # block frequencies accepted [Hz]


def _w(f_hz: float, name: str = "frequency") -> float:
    f = _pos(name, f_hz)
    if not F_BLOCK_HZ[0] <= f <= F_BLOCK_HZ[1]:
        raise NanoposError(f"{name} must be in [{F_BLOCK_HZ[0]:g}, {F_BLOCK_HZ[1]:g}] Hz, got {f:g}")
    return TWO_PI * f


# --------------------------------------------------------------------------- building blocks
def gain(k: float) -> control.TransferFunction:
    """Static gain k [V/m or -].

    Parameters
    ----------
    k : float
        Gain, finite and non-zero [V/m or -].

    Returns
    -------
    control.TransferFunction
        k/1.

    Raises
    ------
    NanoposError
        If ``k`` is zero or not finite.
    """
    if not (math.isfinite(k) and k != 0):
        raise NanoposError(f"gain must be a finite non-zero number, got {k!r}")
    return control.tf([float(k)], [1.0])


def integrator(f_hz: float) -> control.TransferFunction:
    """Pure integrator ω_i/s with unit gain at ``f_hz`` [Hz].

    Parameters
    ----------
    f_hz : float
        Unit-gain frequency [Hz].

    Returns
    -------
    control.TransferFunction
        ω_i/s (dimensionless).

    Raises
    ------
    NanoposError
        If ``f_hz`` is not a positive frequency in the allowed range.
    """
    w = _w(f_hz, "integrator frequency")
    return control.tf([w], [1.0, 0.0])


def weak_integrator(f_hz: float) -> control.TransferFunction:
    """Weak (PI) integrator (s + ω_i)/s: integral action below ``f_hz`` [Hz], unit gain above.

    Parameters
    ----------
    f_hz : float
        Zero frequency [Hz].

    Returns
    -------
    control.TransferFunction
        (s + ω_i)/s (dimensionless).

    Raises
    ------
    NanoposError
        If ``f_hz`` is not a positive frequency in the allowed range.
    """
    w = _w(f_hz, "integrator frequency")
    return control.tf([1.0, w], [1.0, 0.0])


def lead(f_hz: float, ratio: float) -> control.TransferFunction:
    """Lead network centred at ``f_hz`` [Hz] with pole/zero ratio ``ratio``, unit gain at the centre.

    C = (s/ω_z + 1)/(s/ω_p + 1)/sqrt(ratio), ω_z = ω_0/sqrt(ratio), ω_p = ω_0·sqrt(ratio); the
    phase at the centre is asin((ratio - 1)/(ratio + 1)).  ``ratio`` < 1 gives the mirror
    image, a lag of the same shape.

    Parameters
    ----------
    f_hz : float
        Centre frequency f_0 [Hz].
    ratio : float
        Pole/zero ratio ω_p/ω_z (dimensionless, > 0).

    Returns
    -------
    control.TransferFunction
        The lead (dimensionless).

    Raises
    ------
    NanoposError
        If ``f_hz`` is not a positive frequency in the allowed range or ``ratio`` <= 0.
    """
    w0 = _w(f_hz, "lead centre frequency")
    a = _pos("lead ratio", ratio, "-")
    wz, wp = w0 / math.sqrt(a), w0 * math.sqrt(a)
    return control.tf([1.0 / wz, 1.0], [1.0 / wp, 1.0]) * (1.0 / math.sqrt(a))


def lead_ratio(phase_deg: float) -> float:
    """Pole/zero ratio of a lead stage whose phase at its centre is ``phase_deg`` (|phase| < 90°).

    Parameters
    ----------
    phase_deg : float
        Phase at the centre [deg], in (-90, 90).

    Returns
    -------
    float
        Ratio (1 + sin φ)/(1 - sin φ) [-].

    Raises
    ------
    NanoposError
        If ``phase_deg`` is not in (-90, 90).
    """
    if not (math.isfinite(phase_deg) and abs(phase_deg) < 90):
        raise NanoposError(f"lead phase must be in (-90, 90) deg, got {phase_deg!r}")
    s = math.sin(math.radians(phase_deg))
    return (1 + s) / (1 - s)


def lag(f_hz: float, ratio: float) -> control.TransferFunction:
    """Lag (s + ω_z)/(s + ω_z/ratio): zero at ``f_hz`` [Hz], low-frequency gain ``ratio`` (> 1), unit at HF.

    Parameters
    ----------
    f_hz : float
        Zero frequency [Hz].
    ratio : float
        Low-frequency gain (dimensionless, > 0).

    Returns
    -------
    control.TransferFunction
        The lag (dimensionless).

    Raises
    ------
    NanoposError
        If ``f_hz`` is not a positive frequency in the allowed range or ``ratio`` <= 0.
    """
    wz = _w(f_hz, "lag zero frequency")
    a = _pos("lag ratio", ratio, "-")
    return control.tf([1.0, wz], [1.0, wz / a])


def notch(f_hz: float, depth_db: float = -20.0, width: float = 0.5) -> control.TransferFunction:
    """Notch (s² + 2ζ_z ω s + ω²)/(s² + 2ζ_p ω s + ω²) at ``f_hz`` [Hz].

    Parameters
    ----------
    f_hz : float
        Centre frequency [Hz].
    depth_db : float
        Gain at the centre [dB], negative (ζ_z = ζ_p·10^(depth/20)).
    width : float
        Relative -3 dB width of a deep notch, Δf/f = 2ζ_p, in (0, 2].

    Returns
    -------
    control.TransferFunction
        The notch (dimensionless, unit gain at DC and HF).

    Raises
    ------
    NanoposError
        If ``f_hz`` is out of range, ``depth_db`` is not negative or ``width`` not in (0, 2].
    """
    w = _w(f_hz, "notch frequency")
    if not (math.isfinite(depth_db) and depth_db < 0):
        raise NanoposError(f"notch depth must be a negative number of dB, got {depth_db!r}")
    if not (math.isfinite(width) and 0 < width <= 2):
        raise NanoposError(f"notch width must be a relative bandwidth in (0, 2], got {width!r}")
    zp = width / 2
    zz = zp * 10 ** (depth_db / 20)
    return control.tf([1.0, 2 * zz * w, w * w], [1.0, 2 * zp * w, w * w])


def skewed_notch(f_zero_hz: float, f_pole_hz: float, zeta_zero: float = 0.02,
                 zeta_pole: float = 0.3) -> control.TransferFunction:
    """Skewed notch: complex zeros at ``f_zero_hz`` and poles at ``f_pole_hz`` [Hz], unit DC gain.

    The high-frequency gain is (f_pole/f_zero)²: a skewed notch cancels a
    resonance/anti-resonance pair, or notches with less phase lag below it (f_pole > f_zero).

    Parameters
    ----------
    f_zero_hz : float
        Frequency of the complex zeros [Hz].
    f_pole_hz : float
        Frequency of the complex poles [Hz].
    zeta_zero : float
        Damping ratio of the zeros, in [0, 2].
    zeta_pole : float
        Damping ratio of the poles, in (0, 2].

    Returns
    -------
    control.TransferFunction
        The skewed notch (dimensionless).

    Raises
    ------
    NanoposError
        If a frequency is out of range or a damping ratio outside its interval.
    """
    wz, wp = _w(f_zero_hz, "skewed-notch zero frequency"), _w(f_pole_hz, "skewed-notch pole frequency")
    for n, z in (("zeta_zero", zeta_zero), ("zeta_pole", zeta_pole)):
        if not (math.isfinite(z) and 0 <= z <= 2):
            raise NanoposError(f"skewed notch {n} must be a damping ratio in [0, 2], got {z!r}")
    if zeta_pole == 0:
        raise NanoposError("skewed notch zeta_pole must be > 0 (undamped poles would make the filter unstable)")
    return control.tf(np.array([1.0, 2 * zeta_zero * wz, wz * wz]) * (wp * wp) / (wz * wz),
                      [1.0, 2 * zeta_pole * wp, wp * wp])


def lowpass1(f_hz: float) -> control.TransferFunction:
    """First-order low-pass ω/(s + ω), corner ``f_hz`` [Hz].

    Parameters
    ----------
    f_hz : float
        Corner frequency [Hz].

    Returns
    -------
    control.TransferFunction
        The low-pass (dimensionless).

    Raises
    ------
    NanoposError
        If ``f_hz`` is not a positive frequency in the allowed range.
    """
    w = _w(f_hz, "low-pass frequency")
    return control.tf([w], [1.0, w])


def lowpass2(f_hz: float, zeta: float = LOWPASS_ZETA) -> control.TransferFunction:
    """Second-order low-pass ω²/(s² + 2ζωs + ω²), corner ``f_hz`` [Hz].

    Parameters
    ----------
    f_hz : float
        Corner frequency [Hz].
    zeta : float
        Damping ratio ζ, in (0, 2].

    Returns
    -------
    control.TransferFunction
        The low-pass (dimensionless).

    Raises
    ------
    NanoposError
        If ``f_hz`` is out of range or ``zeta`` not in (0, 2].
    """
    w = _w(f_hz, "low-pass frequency")
    if not (math.isfinite(zeta) and 0 < zeta <= 2):
        raise NanoposError(f"low-pass damping ratio must be in (0, 2], got {zeta!r}")
    return control.tf([w * w], [1.0, 2 * zeta * w, w * w])


def pid(kp: float, ki: float = 0.0, kd: float = 0.0, f_d_hz: float | None = None) -> control.TransferFunction:
    """Parallel PID kp + ki/s + kd·s/(1 + s/ω_d) [V/m]; the derivative is filtered at ``f_d_hz`` [Hz].

    Parameters
    ----------
    kp : float
        Proportional gain [V/m].
    ki : float
        Integral gain [V/(m·s)].
    kd : float
        Derivative gain [V·s/m].
    f_d_hz : float, optional
        Derivative filter frequency [Hz]; required when ``kd`` is non-zero.

    Returns
    -------
    control.TransferFunction
        The PID [V/m].

    Raises
    ------
    NanoposError
        If a gain is not finite, all gains are zero, or ``kd`` is given without a valid
        ``f_d_hz``.
    """
    for n, v in (("kp", kp), ("ki", ki), ("kd", kd)):
        if not math.isfinite(v):
            raise NanoposError(f"PID {n} must be finite, got {v!r}")
    if kp == ki == kd == 0:
        raise NanoposError("PID needs at least one non-zero gain (kp, ki, kd)")
    out = control.tf([float(kp)], [1.0])
    if ki:
        out = out + control.tf([float(ki)], [1.0, 0.0])
    if kd:
        if f_d_hz is None:
            raise NanoposError("PID with kd needs the derivative filter frequency f_d_hz")
        wd = _w(f_d_hz, "derivative filter frequency")
        out = out + control.tf([float(kd), 0.0], [1.0 / wd, 1.0])
    return control.tf(out)


BLOCKS = {"gain": gain, "integrator": integrator, "weak_integrator": weak_integrator, "lead": lead, "lag": lag,
          "notch": notch, "skewed_notch": skewed_notch, "lowpass1": lowpass1, "lowpass2": lowpass2, "pid": pid}


# --------------------------------------------------------------------------- controller
@dataclass(frozen=True)
class Block:
    """One building block: ``kind`` (a key of :data:`BLOCKS`) and its keyword parameters.

    Attributes
    ----------
    kind : str
        A key of :data:`BLOCKS` (``"gain"``, ``"lead"``, ``"notch"``, ...).
    params : tuple of (str, float)
        Keyword parameters of that block's function as ``(name, value)`` pairs (sorted by name
        when made by :meth:`make`), in the function's units (frequencies in Hz).
    """

    kind: str
    params: tuple = ()

    @classmethod
    def make(cls, kind: str, **params) -> "Block":
        """Block of ``kind`` with ``params`` (checked by building its transfer function once).

        Parameters
        ----------
        kind : str
            A key of :data:`BLOCKS` ("lead", "notch", ...).
        **params : float
            Keyword parameters of that block's function (None values are dropped).

        Returns
        -------
        Block
            The block, parameters stored as sorted ``(name, float)`` pairs.

        Raises
        ------
        NanoposError
            If ``kind`` is unknown or the parameters do not fit or are invalid.
        """
        if kind not in BLOCKS:
            raise NanoposError(f"unknown block kind {kind!r}; allowed: {', '.join(BLOCKS)}")
        b = cls(kind, tuple(sorted((k, float(v)) for k, v in params.items() if v is not None)))
        try:
            b.tf()
        except TypeError as exc:
            raise NanoposError(f"block {kind}: {exc}") from None
        return b

    def tf(self) -> control.TransferFunction:
        """The block's transfer function.

        Returns
        -------
        control.TransferFunction
            ``BLOCKS[kind](**params)`` (dimensionless, [V/m] for "gain"/"pid").
        """
        return BLOCKS[self.kind](**dict(self.params))

    def as_dict(self) -> dict:
        """``{"kind": ..., <params>}`` (for the controller file's [design] table).

        Returns
        -------
        dict
            Kind and parameters (frequencies [Hz]).
        """
        return {"kind": self.kind, **dict(self.params)}

    def describe(self) -> str:
        """One line, e.g. ``lead(f_hz=240, ratio=4.6)``.

        Returns
        -------
        str
            Kind and parameters.
        """
        return f"{self.kind}(" + ", ".join(f"{k}={v:.4g}" for k, v in self.params) + ")"


def _roots(tf: control.TransferFunction) -> tuple[np.ndarray, np.ndarray, float]:
    num = np.trim_zeros(np.atleast_1d(np.asarray(tf.num[0][0], float)), "f")
    den = np.trim_zeros(np.atleast_1d(np.asarray(tf.den[0][0], float)), "f")
    return np.roots(num), np.roots(den), float(num[0] / den[0])


@dataclass(frozen=True)
class Controller:
    """A controller k·Π blocks [V/m] (continuous time; discretised at the loop rate when run).

    Attributes
    ----------
    blocks : tuple of Block
        The blocks, multiplied in order (default none).
    k : float
        Gain k [V/m] (default 1.0).
    """

    blocks: tuple[Block, ...] = ()
    k: float = 1.0

    def tf(self) -> control.TransferFunction:
        """k·Π blocks as one transfer function (for display; use :meth:`ss` for numerics).

        Returns
        -------
        control.TransferFunction
            C(s) [V/m].
        """
        out = control.tf([self.k], [1.0])
        for b in self.blocks:
            out = out * b.tf()
        return control.tf(out)

    def ss(self) -> control.StateSpace:
        """Balanced cascade of the blocks' realisations (well conditioned for sampling).

        Returns
        -------
        control.StateSpace
            C(s) [V/m].
        """
        out = control.ss([], [], [], [[self.k]])
        for b in self.blocks:
            out = an.conditioned_ss(b.tf()) * out
        return an._balance(out)

    def zpk(self) -> tuple[np.ndarray, np.ndarray, float]:
        """(zeros, poles [rad/s], k): C = k·Π(s - z)/Π(s - p).

        Returns
        -------
        zeros : numpy.ndarray
            Zeros [rad/s].
        poles : numpy.ndarray
            Poles [rad/s].
        k : float
            Gain of the factored form.
        """
        zs, ps, k = [], [], self.k
        for b in self.blocks:
            z, p, kb = _roots(b.tf())
            zs.append(z)
            ps.append(p)
            k *= kb
        return (np.concatenate(zs) if zs else np.zeros(0), np.concatenate(ps) if ps else np.zeros(0), k)

    def at_s(self, s: np.ndarray) -> np.ndarray:
        """C(s) at complex points ``s`` (products of the blocks' polynomials).

        Parameters
        ----------
        s : numpy.ndarray
            Complex points [rad/s].

        Returns
        -------
        numpy.ndarray
            C(s) [V/m], same shape as ``s``.
        """
        out = np.full(np.shape(s), self.k, dtype=complex)
        for b in self.blocks:
            t = b.tf()
            out = out * np.polyval(t.num[0][0], s) / np.polyval(t.den[0][0], s)
        return out

    def response(self, f_hz, fs_hz: float | None = None) -> np.ndarray:
        """C at ``f_hz`` [Hz]: continuous, or its Tustin implementation at the loop rate ``fs_hz``.

        Parameters
        ----------
        f_hz : float or array_like
            Frequencies [Hz].
        fs_hz : float, optional
            Loop rate [Hz]; None for the continuous response.

        Returns
        -------
        numpy.ndarray
            Complex response [V/m], same shape as ``f_hz``.
        """
        f = np.asarray(f_hz, float)
        fe = f if fs_hz is None else fl.tustin_frequency_hz(f, fs_hz)
        return self.at_s(TWO_PI * 1j * fe)

    def with_gain(self, k: float) -> "Controller":
        """The same blocks with gain ``k``.

        Parameters
        ----------
        k : float
            New gain [V/m].

        Returns
        -------
        Controller
            A copy with ``k`` replaced.
        """
        return replace(self, k=float(k))

    def describe(self) -> str:
        """One line: the gain [V/m] and the blocks.

        Returns
        -------
        str
            E.g. ``"12000 V/m x lead(f_hz=240, ratio=4.6)"``.
        """
        return f"{self.k:.6g} V/m x " + " x ".join(b.describe() for b in self.blocks) if self.blocks else \
            f"{self.k:.6g} V/m"


# --------------------------------------------------------------------------- controller files
def _factors(roots: np.ndarray) -> list[list[float]]:
    from nanopos.identify.io import real_factors

    return [[float(c) + 0.0 for c in f] for f in real_factors(np.asarray(roots, complex), 1e-7)]


def controller_spec(controller: Controller, domain: str = "s", fs_hz: float | None = None,
                    source: str = "nanopos control shape", note: str = ""):
    """The controller as a :class:`nanopos.system.FilterSpec` (kind "tf", factored, V/m).

    ``domain="z"`` writes its Tustin discretisation at ``fs_hz`` (each factor mapped by
    s = 2f_s(z - 1)/(z + 1); a strictly proper C gets zeros at z = -1).

    Parameters
    ----------
    controller : Controller
        The controller k·Π blocks [V/m].
    domain : {"s", "z"}
        Continuous factors, or their Tustin discretisation.
    fs_hz : float, optional
        Loop rate [Hz]; required for ``domain="z"``.
    source : str
        The spec's ``source`` field.
    note : str
        The spec's ``note`` field.

    Returns
    -------
    nanopos.system.FilterSpec
        Factored transfer function [V/m].

    Raises
    ------
    NanoposError
        If ``domain`` is not "s" or "z", or "z" is asked for without a positive ``fs_hz``.
    """
    from nanopos.system import FilterSpec

    z, p, k = controller.zpk()
    if domain == "z":
        if fs_hz is None:
            raise NanoposError("a z-domain controller needs the loop rate (fs)")
        c = 2.0 * _pos("loop rate", fs_hz)
        k = float(np.real(k * np.prod(c - z) / np.prod(c - p)))
        z = np.concatenate([(c + z) / (c - z), -np.ones(p.size - z.size)])
        p = (c + p) / (c - p)
    elif domain != "s":
        raise NanoposError(f"controller domain must be 's' or 'z', got {domain!r}")
    return FilterSpec(kind="tf", domain=domain, gain=float(k), num=tuple(tuple(f) for f in _factors(z)),
                      den=tuple(tuple(f) for f in _factors(p)), unit="V/m", source=source, note=note)


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        v = float(v)
        return repr(v) if math.isfinite(v) else ("nan" if math.isnan(v) else ("inf" if v > 0 else "-inf"))
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {_toml_value(x)}" for k, x in v.items()) + " }"
    if v is None:
        return '"none"'
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


def controller_toml(spec, design: dict | None = None) -> str:
    """Text of a controller file: ``[controller]`` (FilterSpec fields) and ``[design]``.

    In ``design``, dict values become sub-tables ``[design.KEY]`` and lists of dicts arrays of
    tables ``[[design.KEY]]``.

    Parameters
    ----------
    spec : nanopos.system.FilterSpec
        The controller (e.g. from :func:`controller_spec`), SI units (V/m).
    design : dict, optional
        Contents of the ``[design]`` table (e.g. :func:`design_table`).

    Returns
    -------
    str
        TOML text, ending in a newline.
    """
    lines = ["# nanopos controller file: [controller] in the system description's filter format (SI, V/m);",
             "# [design] records how it was designed (not read back).", "[controller]",
             f"kind = {_toml_value(spec.kind)}", f"domain = {_toml_value(spec.domain)}",
             f"gain = {_toml_value(spec.gain)}", f"num = {_toml_value([list(f) for f in spec.num])}",
             f"den = {_toml_value([list(f) for f in spec.den])}", f"unit = {_toml_value(spec.unit)}",
             f"source = {_toml_value(spec.source)}"]
    if spec.note:
        lines.append(f"note = {_toml_value(spec.note)}")
    if not design:
        return "\n".join(lines) + "\n"
    tables = {k: v for k, v in design.items() if isinstance(v, dict)}
    arrays = {k: v for k, v in design.items() if isinstance(v, list) and v and all(isinstance(x, dict) for x in v)}
    lines += ["", "[design]"] + [f"{k} = {_toml_value(v)}" for k, v in design.items()
                                 if k not in tables and k not in arrays]
    for k, v in tables.items():
        lines += ["", f"[design.{k}]"] + [f"{kk} = {_toml_value(vv)}" for kk, vv in v.items()]
    for k, v in arrays.items():
        for item in v:
            lines += ["", f"[[design.{k}]]"] + [f"{kk} = {_toml_value(vv)}" for kk, vv in item.items()]
    return "\n".join(lines) + "\n"


def write_controller_file(path: str | Path, spec, design: dict | None = None, overwrite: bool = False) -> Path:
    """Write a controller file (see :func:`controller_toml`) atomically; checks it reads back.

    Parameters
    ----------
    path : str or pathlib.Path
        Output file, ending in ``.toml``.
    spec : nanopos.system.FilterSpec
        The controller [V/m].
    design : dict, optional
        Contents of the ``[design]`` table.
    overwrite : bool
        Replace an existing file.

    Returns
    -------
    pathlib.Path
        The path written.

    Raises
    ------
    NanoposError
        If the name does not end in ``.toml``, the ``[controller]`` table does not validate, or
        the file exists and ``overwrite`` is False (see
        :func:`nanopos.fileio.write_text_atomic`).
    """
    from nanopos.fileio import write_text_atomic

    p = Path(path)
    if p.suffix != ".toml":
        raise NanoposError(f"controller file must end in .toml, got '{p.name}'")
    text = controller_toml(spec, design)
    import tomllib

    from nanopos.system.loader import _filter

    _filter(tomllib.loads(text)["controller"], p, "controller")
    return write_text_atomic(p, text, overwrite=overwrite)


def read_controller_file(path: str | Path):
    """The ``[controller]`` table of a controller file as a :class:`nanopos.system.FilterSpec`.

    Validated by the system loader (same keys, kinds and messages as ``[axis.NAME.controller]``);
    a ``kind = "model"`` file is resolved relative to the controller file.  Turn it into a
    python-control object with ``nanopos.plant.compose.lti(spec, dt)``.

    Parameters
    ----------
    path : str or pathlib.Path
        The controller file (``.toml``).

    Returns
    -------
    nanopos.system.FilterSpec
        The controller [V/m].

    Raises
    ------
    NanoposError
        If the file cannot be read or its ``[controller]`` table does not validate.
    """
    from nanopos.system.loader import load_controller_file

    return load_controller_file(path)


def controller_lti(spec, fs_hz: float | None):
    """python-control object of a controller spec (``compose.lti``; a z-domain one needs ``fs_hz``).

    Parameters
    ----------
    spec : nanopos.system.FilterSpec
        The controller [V/m].
    fs_hz : float or None
        Loop rate [Hz]; required for a z-domain spec.

    Returns
    -------
    control.StateSpace
        The controller [V/m]; discrete with dt = 1/``fs_hz`` [s] for a z-domain spec.

    Raises
    ------
    NanoposError
        If the spec is in the z domain and ``fs_hz`` is None.
    """
    from nanopos.plant.compose import lti

    if spec.domain == "z" and fs_hz is None:
        raise NanoposError("the controller is in the z domain: give the loop rate (--fs)")
    return lti(spec, 1.0 / fs_hz if fs_hz else 1.0, "ss", "controller")


# --------------------------------------------------------------------------- loop summaries
def _f(x) -> float:
    return float(x)


def margins_dict(m: an.LoopMargins) -> dict:
    """The margins of :class:`~nanopos.control.analysis.LoopMargins` as a dict, units in the keys.

    Parameters
    ----------
    m : LoopMargins
        The margins.

    Returns
    -------
    dict
        Floats: gains [dB], phases [deg], frequencies [Hz] (inf and nan kept), lists of the
        crossings and margins, and ``closed_loop_stable`` (bool or None).
    """
    return {"gain_margin_db": _f(m.gain_margin_db), "phase_crossover_hz": _f(m.phase_crossover_hz),
            "upper_gain_margin_db": _f(m.upper_gain_margin_db),
            "upper_phase_crossover_hz": _f(m.upper_phase_crossover_hz),
            "lower_gain_margin_db": _f(m.lower_gain_margin_db),
            "lower_phase_crossover_hz": _f(m.lower_phase_crossover_hz),
            "phase_margin_deg": _f(m.phase_margin_deg), "gain_crossover_hz": _f(m.gain_crossover_hz),
            "gain_crossovers_hz": [float(x) for x in m.gain_crossovers_hz],
            "phase_margins_deg": [float(x) for x in m.phase_margins_deg],
            "phase_crossovers_hz": [float(x) for x in m.phase_crossovers_hz],
            "gain_margins_db": [float(x) for x in m.gain_margins_db],
            "stability_margin": _f(m.stability_margin), "stability_margin_hz": _f(m.stability_margin_hz),
            "closed_loop_stable": m.closed_loop_stable}


def loop_summary(L) -> dict:
    """Margins, |S| and |T| peaks, bandwidths, disk margin and stability of an LTI loop (units in keys).

    Parameters
    ----------
    L : control.LTI
        SISO loop (continuous or sampled, e.g. :func:`nanopos.control.analysis.sampled_loop`).

    Returns
    -------
    dict
        :func:`margins_dict` keys plus ``s_peak_db``, ``s_peak_hz``, ``t_peak_db``,
        ``t_peak_hz``, ``closed_loop_bandwidth_hz`` (|T| -3 dB), ``sensitivity_bandwidth_hz``
        (|S| = -3 dB from below; nan if none), ``disk_margin_alpha``, ``disk_gain_margin_db``,
        ``disk_phase_margin_deg``, ``stability_from``.
    """
    m = an.loop_margins(L)
    out = margins_dict(m)
    f = an.default_grid(L)
    h = an.freqresp(L, f)
    S, T = np.abs(1 / (1 + h)), np.abs(h / (1 + h))
    out.update({"s_peak_db": float(20 * np.log10(S.max())), "s_peak_hz": float(f[np.argmax(S)]),
                "t_peak_db": float(20 * np.log10(T.max())), "t_peak_hz": float(f[np.argmax(T)])})
    out["closed_loop_bandwidth_hz"] = an.closed_loop_bandwidth_hz(L, f_hz=f)
    try:
        out["sensitivity_bandwidth_hz"] = an.sensitivity_bandwidth_hz(L, f_hz=f)
    except NanoposError:
        out["sensitivity_bandwidth_hz"] = float("nan")
    dm = an.disk_margin(L)
    out.update({"disk_margin_alpha": dm["alpha"], "disk_gain_margin_db": dm["gain_margin_db"],
                "disk_phase_margin_deg": dm["phase_margin_deg"], "stability_from": "closed-loop poles"})
    return out


def hf_gain_db(controller: Controller, crossover_hz: float, fs_hz: float | None = None) -> float:
    """Largest controller gain above the crossover relative to its gain there [dB].

    max over f_c <= f < f_Nyquist (continuous: up to 1000·f_c and s → ∞) of |C(f)|/|C(f_c)|.

    Parameters
    ----------
    controller : Controller
        The controller.
    crossover_hz : float
        Crossover frequency f_c [Hz].
    fs_hz : float, optional
        Loop rate [Hz] (Tustin response up to the Nyquist frequency); None: continuous.

    Returns
    -------
    float
        Relative gain [dB]; inf for an improper continuous controller.
    """
    hi = 0.999 * fs_hz / 2 if fs_hz else 1e3 * crossover_hz
    f = np.logspace(np.log10(crossover_hz), np.log10(max(hi, crossover_hz * 1.001)), 2000)
    c = np.abs(controller.response(f, fs_hz))
    peak = float(c.max())
    if not fs_hz:
        z, p, k = controller.zpk()
        if z.size == p.size:
            peak = max(peak, abs(k))
        elif z.size > p.size:
            return float("inf")
    return float(20 * np.log10(peak / c[0]))


# --------------------------------------------------------------------------- the plant on a grid
@dataclass(frozen=True)
class _Plant:
    """The plant (with the delay factor) on the screening grid, and exactly at one frequency."""

    f_hz: np.ndarray
    h: np.ndarray
    fs_hz: float | None
    delay_samples: float
    model: object = None
    data: fl.FrfData | None = None
    spline: object = None

    def at(self, f_hz: float) -> complex:
        d = np.exp(-2j * np.pi * f_hz * self.delay_samples / self.fs_hz) if self.delay_samples else 1.0
        if self.data is not None:
            return complex(self.spline(1j * TWO_PI * f_hz)) * d
        return complex(an.freqresp(self.model, f_hz)) * d


MAX_SCREEN_POINTS = 40_000


def _model_plant(P, fs_hz: float | None, delay: float, fc: float) -> _Plant:
    an._check_siso(P, "plant")
    if control.isdtime(P, strict=True):
        if fs_hz is not None and abs(1 / P.dt - fs_hz) > 1e-9 * fs_hz:
            raise NanoposError(f"the plant is sampled at {1 / P.dt:g} Hz, the loop runs at {fs_hz:g} Hz")
        fs_hz, Pd = 1.0 / P.dt, P
    elif fs_hz is not None:
        Pd = control.sample_system(an.conditioned_ss(P), 1.0 / fs_hz, "zoh")
    else:
        Pd = P
    if delay and fs_hz is None:
        raise NanoposError("a delay in samples needs the loop rate (fs)")
    lo, hi = an.frequency_span_hz(Pd)
    lo = min(lo, fc / 1e3)
    hi = 0.999999 * fs_hz / 2 if fs_hz else max(hi, fc * 1e3)
    n = int(min(MAX_SCREEN_POINTS, max(4000, 4000 * np.log10(hi / lo))))
    f = np.logspace(np.log10(lo), np.log10(hi), n)
    d = np.exp(-2j * np.pi * f * delay / fs_hz) if delay else 1.0
    return _Plant(f, an.freqresp(Pd, f) * d, fs_hz, delay, model=Pd)


def _frf_plant(data, fs_hz: float | None, delay: float, fc: float) -> _Plant:
    data = data if isinstance(data, fl.FrfData) else fl.FrfData(data)
    fl._check_frf(data.frf)
    fs = data.fs_hz if fs_hz is None else fs_hz
    f = np.asarray(data.frf.f_hz, float)
    if delay and fs is None:
        raise NanoposError("a delay in samples needs the loop rate (fs)")
    if fs is not None and f[-1] >= fs / 2:
        raise NanoposError(f"the FRF reaches {f[-1]:g} Hz, at or above the Nyquist frequency {fs / 2:g} Hz "
                           "of the loop rate")
    if not f[0] < fc < f[-1]:
        raise NanoposError(f"crossover {fc:g} Hz must lie inside the FRF's band {f[0]:g}-{f[-1]:g} Hz")
    d = np.exp(-2j * np.pi * f * delay / fs) if delay else 1.0
    spline = control.FrequencyResponseData(data.frf.response, TWO_PI * f, smooth=True)
    return _Plant(f, data.frf.response * d, fs, delay, data=replace(data, fs_hz=fs), spline=spline)


def _prepare_plant(plant, fs_hz, delay_samples, fc) -> _Plant:
    if fs_hz is not None:
        _pos("loop rate (fs)", fs_hz)
    if not (isinstance(delay_samples, (int, float, np.integer, np.floating)) and math.isfinite(delay_samples)
            and delay_samples >= 0):
        raise NanoposError(f"delay must be >= 0 samples, got {delay_samples!r}")
    if fs_hz is not None and fc >= 0.45 * fs_hz:
        raise NanoposError(f"crossover {fc:g} Hz must be below 0.45 x the loop rate ({0.45 * fs_hz:g} Hz)")
    if isinstance(plant, (fl.FrfData, fl.FRF)):
        pl = _frf_plant(plant, fs_hz, float(delay_samples), fc)
    else:
        pl = _model_plant(plant, fs_hz, float(delay_samples), fc)
    if pl.fs_hz is not None and fc >= 0.45 * pl.fs_hz:
        raise NanoposError(f"crossover {fc:g} Hz must be below 0.45 x the loop rate ({0.45 * pl.fs_hz:g} Hz)")
    return pl


# --------------------------------------------------------------------------- screening
def _interp(f: np.ndarray, L: np.ndarray, i: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Frequencies and L values at fractions ``t`` between grid points i and i+1 (log f, linear L)."""
    fx = np.exp(np.log(f[i]) + t * np.log(f[i + 1] / f[i]))
    return fx, L[i] + t * (L[i + 1] - L[i])


def screen_loop(f_hz: np.ndarray, L: np.ndarray) -> dict:
    """Fast margins of a loop sampled on a dense grid (interpolated crossings; for the design search).

    Parameters
    ----------
    f_hz : numpy.ndarray
        Increasing frequencies [Hz].
    L : numpy.ndarray
        Complex loop response at ``f_hz`` (dimensionless), same shape.

    Returns
    -------
    dict
        ``phase_margin_deg`` (smallest |.| over the gain crossovers), ``gain_crossovers_hz``,
        ``gain_margin_db`` (nearest to 0 dB over the phase crossovers), ``s_peak_db`` and
        ``nyquist_net`` (signed crossings of the real axis left of -1, see
        :func:`nanopos.control.frf_loop.nyquist_crossings`).
    """
    lm = np.log(np.abs(L))
    i = np.where(np.sign(lm[:-1]) * np.sign(lm[1:]) < 0)[0]
    fx, Lx = _interp(f_hz, L, i, lm[i] / (lm[i] - lm[i + 1]))
    pms = np.array([an._phase_margin_at(h) for h in Lx])
    pm = float(pms[np.argmin(np.abs(pms))]) if pms.size else float("inf")
    im = np.imag(L)
    j = np.where(np.sign(im[:-1]) * np.sign(im[1:]) < 0)[0]
    _, Ly = _interp(f_hz, L, j, im[j] / (im[j] - im[j + 1]))
    neg = np.real(Ly) < 0
    gms = -20 * np.log10(np.abs(Ly[neg]))
    gm = float(gms[np.argmin(np.abs(gms))]) if gms.size else float("inf")
    left = np.real(Ly) < -1
    net = int(np.sum(np.where(im[j][left] < 0, 1, -1)))
    return {"phase_margin_deg": pm, "gain_crossovers_hz": fx, "gain_margin_db": gm,
            "s_peak_db": float(20 * np.log10(np.max(np.abs(1 / (1 + L))))), "nyquist_net": net}


@dataclass(frozen=True)
class ShapeTargets:
    """Design targets and limits (SI; frequencies in Hz, angles in deg, gains in dB).

    Attributes
    ----------
    crossover_hz : float
        Target gain crossover f_c.
    phase_margin_deg : float
        Target phase margin at f_c (and the least over all crossovers).
    min_gain_margin_db : float or None
        Least |gain margin| (upper and lower), None: no requirement.
    max_s_peak_db : float or None
        Largest allowed peak of |S|.
    max_hf_gain_db : float or None
        Largest allowed controller gain above f_c relative to |C(f_c)| (:func:`hf_gain_db`).
    """

    crossover_hz: float
    phase_margin_deg: float
    min_gain_margin_db: float | None = None
    max_s_peak_db: float | None = DEFAULT_MAX_S_PEAK_DB
    max_hf_gain_db: float | None = None

    def check(self) -> "ShapeTargets":
        """Validate the targets.

        Returns
        -------
        ShapeTargets
            ``self``.

        Raises
        ------
        NanoposError
            If the crossover is not positive, the phase margin not in (0, 90) deg, a gain margin
            or |S| peak limit not a positive number of dB, or the high-frequency limit not finite.
        """
        _pos("crossover", self.crossover_hz)
        if not (math.isfinite(self.phase_margin_deg) and 0 < self.phase_margin_deg < 90):
            raise NanoposError(f"phase margin must be in (0, 90) deg, got {self.phase_margin_deg!r}")
        for name, v in (("gain margin", self.min_gain_margin_db), ("|S| peak limit", self.max_s_peak_db)):
            if v is not None and not (math.isfinite(v) and v > 0):
                raise NanoposError(f"{name} must be a positive number of dB, got {v!r}")
        if self.max_hf_gain_db is not None and not math.isfinite(self.max_hf_gain_db):
            raise NanoposError(f"high-frequency gain limit must be a finite number of dB, got {self.max_hf_gain_db!r}")
        return self


def violations(achieved: dict, t: ShapeTargets) -> list[str]:
    """What ``achieved`` (a loop summary with ``hf_gain_db``) misses of the targets ``t``, one line each.

    Parameters
    ----------
    achieved : dict
        Loop summary (:func:`loop_summary` keys plus ``hf_gain_db``; units in the keys).
    t : ShapeTargets
        The targets.

    Returns
    -------
    list of str
        One message per missed target; empty if all are met.
    """
    out = []
    fc = t.crossover_hz
    xs = np.asarray(achieved.get("gain_crossovers_hz", []), float)
    if not xs.size or np.min(np.abs(xs / fc - 1)) > 0.01:
        out.append(f"no gain crossover within 1 % of {fc:g} Hz")
    if achieved["phase_margin_deg"] < t.phase_margin_deg - PM_TOL_DEG:
        out.append(f"phase margin {achieved['phase_margin_deg']:.1f} deg < {t.phase_margin_deg:g} deg")
    gm = achieved["gain_margin_db"]
    if t.min_gain_margin_db is not None and abs(gm) < t.min_gain_margin_db - 0.05:
        out.append(f"gain margin {gm:.1f} dB, |.| < {t.min_gain_margin_db:g} dB")
    if t.max_s_peak_db is not None and achieved["s_peak_db"] > t.max_s_peak_db + 0.05:
        out.append(f"|S| peak {achieved['s_peak_db']:.1f} dB > {t.max_s_peak_db:g} dB")
    if t.max_hf_gain_db is not None and achieved["hf_gain_db"] > t.max_hf_gain_db + 0.05:
        out.append(f"high-frequency gain {achieved['hf_gain_db']:.1f} dB > {t.max_hf_gain_db:g} dB")
    if achieved.get("closed_loop_stable") is False:
        out.append("closed loop unstable")
    return out


#: penalty of a design whose crossing count is unreliable on the lines and non-zero (possibly unstable)
UNVERIFIED_PENALTY = 1.0


def _penalty(a: dict, t: ShapeTargets) -> float:
    """How far a screened design is from meeting ``t`` (0: meets it)."""
    p = max(0.0, t.phase_margin_deg - a["phase_margin_deg"]) / t.phase_margin_deg
    if t.min_gain_margin_db is not None:
        p += max(0.0, t.min_gain_margin_db - abs(a["gain_margin_db"])) / t.min_gain_margin_db
    if t.max_s_peak_db is not None:
        p += max(0.0, a["s_peak_db"] - t.max_s_peak_db) / t.max_s_peak_db
    if t.max_hf_gain_db is not None:
        p += max(0.0, a["hf_gain_db"] - t.max_hf_gain_db) / max(abs(t.max_hf_gain_db), 1.0)
    # a shortfall at rounding level (the lead is solved for exactly the target phase: 37 - 1e-14 deg)
    # is a met target, so that all designs meeting the limits compete on the |S| peak alone
    p = 0.0 if p < PENALTY_TOL else p
    if a.get("closed_loop_stable") is False:
        return p + 10.0
    # an unverified count that says unstable: not discarded (the lines may be wrong), but a design
    # whose count says stable is preferred
    return p + (UNVERIFIED_PENALTY if a.get("closed_loop_stable") is None and a.get("nyquist_net", 0) else 0.0)


# --------------------------------------------------------------------------- tuning
def lead_ratio_off_centre(phase_deg: float, x: float) -> float:
    """Ratio of a lead whose phase is ``phase_deg`` at ``x`` times its centre frequency.

    φ = atan(x·u) - atan(x/u) with u = sqrt(ratio) gives u² - c·u - 1 = 0, c = (1 + x²)·tan φ / x.

    Parameters
    ----------
    phase_deg : float
        Phase φ wanted [deg].
    x : float
        Frequency where it is wanted, relative to the lead's centre (dimensionless).

    Returns
    -------
    float
        Pole/zero ratio (dimensionless).
    """
    c = (1 + x * x) * math.tan(math.radians(phase_deg)) / x
    u = (c + math.sqrt(c * c + 4)) / 2
    return u * u


@dataclass(frozen=True)
class ShapeResult:
    """A tuned controller and how its loop meets the targets.

    Attributes
    ----------
    controller : Controller
        k·Π blocks (continuous; implemented by Tustin at ``fs_hz``).
    targets : ShapeTargets
        The targets the controller was checked against.
    achieved : dict
        Summary of the verified loop (:func:`loop_summary` or
        :func:`nanopos.control.frf_loop.analyze_frf` keys, plus ``hf_gain_db``).
    violations : tuple of str
        Targets missed (empty: all met).
    loop : FrfLoop or control.LTI
        The verified loop (FRF data, or the sampled loop L(z), or L(s) without a rate).
    fs_hz : float or None
        Loop rate [Hz]; None: a continuous loop.
    delay_samples : float
        Implementation delay [samples].
    candidates : int
        Placements screened.
    plant_kind : str
        ``"model"`` (an LTI plant, default) or ``"frf"`` (FRF data).
    unverified : tuple of str
        Checks the data could not decide (the closed-loop stability of an FRF loop whose
        lines do not resolve the Nyquist curve, or whose band stops short of a crossover),
        each with its reason; such a design is not rejected for them (empty: all verified).
    """

    controller: Controller
    targets: ShapeTargets
    achieved: dict
    violations: tuple[str, ...]
    loop: object
    fs_hz: float | None
    delay_samples: float
    candidates: int = 0
    plant_kind: str = "model"
    unverified: tuple[str, ...] = field(default=())

    @property
    def met(self) -> bool:
        return not self.violations


def _candidate(pl: _Plant, base: Controller, n: int, beta: float, t: ShapeTargets):
    """(controller, screened summary) for n lead stages centred at beta·f_c, or None if not realisable."""
    fc = t.crossover_hz
    lb = pl.at(fc) * complex(base.response(fc, pl.fs_hz))
    need = (-180.0 + t.phase_margin_deg - math.degrees(np.angle(lb)) + 180.0) % 360.0 - 180.0
    if abs(need) / n > MAX_STAGE_PHASE_DEG:
        return None
    fw = float(fl.tustin_frequency_hz(fc, pl.fs_hz)) if pl.fs_hz else fc
    ratio = lead_ratio_off_centre(need / n, 1.0 / beta)
    if not 1e-4 < ratio < 1e4:
        return None
    C = replace(base, blocks=base.blocks + (Block.make("lead", f_hz=beta * fw, ratio=ratio),) * n)
    C = C.with_gain(1.0 / abs(pl.at(fc) * complex(C.response(fc, pl.fs_hz))))
    L = pl.h * C.response(pl.f_hz, pl.fs_hz)
    a = screen_loop(pl.f_hz, L)
    a["hf_gain_db"] = hf_gain_db(C, fc, pl.fs_hz)
    a["closed_loop_stable"] = a["nyquist_net"] == 0
    if pl.data is not None and not fl.winding_resolution(pl.f_hz, L).reliable:
        a["closed_loop_stable"] = None  # the lines cannot decide it: no penalty, reported as unverified
    return C, a


def _base_blocks(t: ShapeTargets, integrator_hz, notches, fs_hz) -> list[Block]:
    fc = t.crossover_hz
    out = []
    fi = fc / INTEGRATOR_FACTOR if integrator_hz == "auto" else integrator_hz
    if fi:
        out.append(Block.make("weak_integrator", f_hz=_pos("integrator frequency", fi)))
    for nt in notches:
        out.append(nt if isinstance(nt, Block) else Block.make("notch", **_notch_args(nt)))
    return out


def _notch_args(nt) -> dict:
    if isinstance(nt, dict):
        return nt
    nt = (nt,) if np.isscalar(nt) else tuple(nt)
    if not 1 <= len(nt) <= 3:
        raise NanoposError(f"a notch is (f_hz[, depth_db[, width]]), got {nt!r}")
    return dict(zip(("f_hz", "depth_db", "width"), nt))


def _lowpass_options(t: ShapeTargets, lowpass_hz, fs_hz) -> list[float | None]:
    if lowpass_hz == "auto":
        top = 0.4 * fs_hz if fs_hz else math.inf
        return [None] + [m * t.crossover_hz for m in LOWPASS_FACTORS if m and m * t.crossover_hz < top]
    return [_pos("low-pass frequency", lowpass_hz)] if lowpass_hz else [None]


def shape(plant, crossover_hz: float, phase_margin_deg: float, *, fs_hz: float | None = None,
          delay_samples: float = 0, notches=(), integrator_hz: float | str | None = "auto",
          lowpass_hz: float | str | None = "auto", min_gain_margin_db: float | None = None,
          max_s_peak_db: float | None = DEFAULT_MAX_S_PEAK_DB, max_hf_gain_db: float | None = None) -> ShapeResult:
    """Tune a loop-shaping controller to a crossover and phase margin (see the module docstring).

    Parameters
    ----------
    plant : FrfData, FRF or control.LTI
        Measured plant FRF [m/V] (sampled: it contains the hold) or a model (continuous:
        sampled by ZOH at ``fs_hz``; or discrete at the loop rate).
    crossover_hz, phase_margin_deg : float
        Targets: gain crossover [Hz] and phase margin [deg].
    fs_hz : float, optional
        Loop rate [Hz] (default the FRF's or discrete plant's; None with a continuous
        model: a continuous design and check).
    delay_samples : float
        Implementation delay [samples].
    notches : sequence
        Notches to include: :class:`Block` s or (f_hz[, depth_db[, width]]) tuples.
    integrator_hz : float, "auto" or None
        Weak-integrator zero [Hz] ("auto": f_c/5; None or 0: no integrator).
    lowpass_hz : float, "auto" or None
        Second-order roll-off corner [Hz] ("auto": tried at none, 3, 5, 8 x f_c).
    min_gain_margin_db, max_s_peak_db, max_hf_gain_db : float or None
        Limits (see :class:`ShapeTargets`).

    Returns
    -------
    ShapeResult
        The tuned controller, verified as :func:`verify` does.
    """
    t = ShapeTargets(_pos("crossover", crossover_hz), float(phase_margin_deg), min_gain_margin_db, max_s_peak_db,
                     max_hf_gain_db).check()
    pl = _prepare_plant(plant, fs_hz, delay_samples, t.crossover_hz)
    fixed = _base_blocks(t, integrator_hz, notches, pl.fs_hz)
    best, tried = None, 0
    for lp in _lowpass_options(t, lowpass_hz, pl.fs_hz):
        base = Controller(tuple(fixed) + ((Block.make("lowpass2", f_hz=lp, zeta=LOWPASS_ZETA),) if lp else ()))
        for n in LEAD_STAGES:
            for beta in LEAD_CENTRES:
                cand = _candidate(pl, base, n, beta, t)
                tried += 1
                if cand is None:
                    continue
                key = (_penalty(cand[1], t), cand[1]["s_peak_db"])
                if best is None or key < best[0]:
                    best = (key, cand[0])
    if best is None:
        raise NanoposError(f"no lead of up to {len(LEAD_STAGES)} x {MAX_STAGE_PHASE_DEG:g} deg gives "
                           f"{t.phase_margin_deg:g} deg phase margin at {t.crossover_hz:g} Hz on this plant")
    return verify(plant, best[1], t, fs_hz=pl.fs_hz, delay_samples=delay_samples, candidates=tried)


def verify(plant, controller: Controller, targets: ShapeTargets, *, fs_hz: float | None = None,
           delay_samples: float = 0, candidates: int = 0) -> ShapeResult:
    """Check a controller on the sampled loop (or FRF loop) against ``targets``.

    Parameters
    ----------
    plant : FrfData, FRF or control.LTI
        As for :func:`shape` [m/V].
    controller : Controller
        The controller [V/m].
    targets : ShapeTargets
        The targets.
    fs_hz : float, optional
        Loop rate [Hz].
    delay_samples : float
        Implementation delay [samples].
    candidates : int
        Number of placements screened (recorded in the result).

    Returns
    -------
    ShapeResult
        The controller, its verified loop, the achieved summary and the missed targets.
    """
    if isinstance(plant, (fl.FrfData, fl.FRF)):
        loop = fl.frf_loop(plant, controller.ss(), fs_hz, delay_samples)
        achieved = fl.analyze_frf(loop)
        kind = "frf"
    else:
        loop = sampled_or_continuous_loop(plant, controller.ss(), fs_hz, delay_samples)
        achieved = loop_summary(loop)
        kind = "model"
    achieved["hf_gain_db"] = hf_gain_db(controller, targets.crossover_hz, fs_hz)
    unverified = ((achieved.get("stability_note") or "closed-loop stability undecided",)
                  if achieved.get("closed_loop_stable") is None else ())
    return ShapeResult(controller, targets, achieved, tuple(violations(achieved, targets)), loop, fs_hz,
                       float(delay_samples), candidates, kind, unverified)


def sampled_or_continuous_loop(P, C, fs_hz: float | None = None, delay_samples: float = 0,
                               method: str = "tustin"):
    """The loop as it runs: L(z) = P_zoh·C_d·z^-d at ``fs_hz``, or L(s) = P·C without a loop rate.

    A C (or P) that is already discrete is used as is.

    Parameters
    ----------
    P : control.LTI
        Plant [m/V], continuous (sampled by ZOH) or discrete at the loop rate.
    C : control.LTI
        Controller [V/m], continuous (sampled by ``method``) or discrete at the loop rate.
    fs_hz : float, optional
        Loop rate [Hz]; default the rate of a discrete P or C, else a continuous loop.
    delay_samples : float
        Loop delay [samples], rounded to an integer.
    method : str
        ``control.sample_system`` method for a continuous C.

    Returns
    -------
    control.StateSpace
        Balanced loop L (dimensionless), discrete with dt = 1/``fs_hz`` [s] or continuous.

    Raises
    ------
    NanoposError
        If a delay is given without a loop rate, or a discrete system's rate differs from
        ``fs_hz``.
    """
    discrete = [control.isdtime(x, strict=True) for x in (P, C)]
    if fs_hz is None and any(discrete):
        fs_hz = 1.0 / (P.dt if discrete[0] else C.dt)
    if fs_hz is None:
        if delay_samples:
            raise NanoposError("a delay in samples needs the loop rate (fs)")
        return an._balance(an.conditioned_ss(P) * an.conditioned_ss(C))
    if not any(discrete):
        return an.sampled_loop(P, C, fs_hz, method, int(round(delay_samples)))
    dt = 1.0 / fs_hz
    for x, d in zip((P, C), discrete):
        if d and abs(x.dt - dt) > 1e-9 * dt:
            raise NanoposError(f"a discrete system is sampled at {1 / x.dt:g} Hz, the loop runs at {fs_hz:g} Hz")
    Pd = P if discrete[0] else control.sample_system(an.conditioned_ss(P), dt, "zoh")
    Cd = C if discrete[1] else control.sample_system(an.conditioned_ss(C), dt, method)
    L = an.conditioned_ss(Pd) * an.conditioned_ss(Cd)
    if delay_samples:
        L = L * control.ss(control.tf([1], [1] + [0] * int(round(delay_samples)), dt))
    return an._balance(L)


def design_table(result: ShapeResult) -> dict:
    """The ``[design]`` table of a controller file: targets, blocks, loop rate, achieved margins.

    Parameters
    ----------
    result : ShapeResult
        A tuned or verified controller.

    Returns
    -------
    dict
        Targets and achieved values with units in the keys (``loop_rate_hz``,
        ``target_phase_margin_deg``, ...), ``blocks`` and ``gain_v_per_m`` [V/m].
    """
    t, a = result.targets, result.achieved
    keep = ("phase_margin_deg", "gain_crossover_hz", "gain_margin_db", "phase_crossover_hz", "upper_gain_margin_db",
            "lower_gain_margin_db", "s_peak_db", "t_peak_db", "closed_loop_bandwidth_hz", "sensitivity_bandwidth_hz",
            "hf_gain_db", "disk_gain_margin_db", "disk_phase_margin_deg")
    out = {"tool": "nanopos control shape", "plant": result.plant_kind,
           "loop_rate_hz": float(result.fs_hz or 0.0), "delay_samples": float(result.delay_samples),
           "discretisation": "tustin" if result.fs_hz else "none (continuous check)",
           "target_crossover_hz": t.crossover_hz, "target_phase_margin_deg": t.phase_margin_deg}
    for k, v in (("target_min_gain_margin_db", t.min_gain_margin_db), ("target_max_s_peak_db", t.max_s_peak_db),
                 ("target_max_hf_gain_db", t.max_hf_gain_db)):
        if v is not None:
            out[k] = float(v)
    out["met"] = result.met
    out["violations"] = list(result.violations)
    out["verified"] = not result.unverified
    out["unverified"] = list(result.unverified)
    out["achieved"] = {k: float(a[k]) for k in keep if k in a}
    out["blocks"] = [b.as_dict() for b in result.controller.blocks]
    out["gain_v_per_m"] = float(result.controller.k)
    return out
