"""Discrete realisations of a controller, obtained as the twin obtains them (Tustin at the loop rate).

Three realisations of one controller H(z) (SI: error [m] -> command [V]):

* ``"sos"``: a cascade of second-order sections built from the *factored* model (each printed
  factor's roots mapped by the bilinear transform z = (2 f_s + s) / (2 f_s - s), the same map
  ``control.sample_system(..., "tustin")`` applies to the expanded polynomials in the twin), with
  a separate input gain; a pole at exactly z = 1 (an integrator) gets a first-order section of
  its own so that rounding the coefficients cannot move it;
* ``"ss"``: the twin's own state space, :func:`nanopos.sim.engine.discrete_controller` of the
  transfer function the twin uses (``nanopos.plant.compose.lti(..., "tf")``), bit for bit;
* ``"tf"``: the expanded direct-form polynomials (analysis only: this is the realisation that
  rounding destroys at 10 kHz, see :mod:`nanopos.export.numerics`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy import signal

from nanopos.errors import NanoposError
from nanopos.system import FilterSpec, load_system

FORMS = ("sos", "ss", "tf")


@dataclass
class Source:
    """One exportable filter: its system entry, loop rate [Hz] and a line naming where it came from.

    Attributes
    ----------
    spec : FilterSpec
        The filter's system entry (:class:`nanopos.system.FilterSpec`: factored tf, zpk, ss or a
        fitted model), in SI units after its ``to_si`` factor.
    fs_hz : float
        Loop rate in Hz at which the filter is discretised.
    description : str
        One line naming where the filter came from (system and axis, or file).
    label : str
        Short name of the filter (the axis name, ``"ff"`` for a pre-filter); default
        ``"controller"``.
    """

    spec: FilterSpec
    fs_hz: float
    description: str
    label: str = "controller"


@dataclass
class Realisation:
    """A discrete realisation of one SISO filter at ``fs_hz`` [Hz] (SI units in and out).

    sos: (n, 6) sections [b0 b1 b2 1 a1 a2] after the input ``gain``; ss: A, B, C, D (the twin's
    matrices); tf: ``b``, ``a`` (expanded, a[0] = 1, gain included).  ``poles``/``zeros``: the
    exact discrete poles and zeros computed from the factors (the reference for the numerics).

    Attributes
    ----------
    form : str
        ``"sos"``, ``"ss"`` or ``"tf"``.
    fs_hz : float
        Loop rate in Hz.
    poles : ndarray of complex, shape (n_p,)
        Exact discrete poles (z-plane) from the factors.
    zeros : ndarray of complex, shape (n_z,)
        Exact discrete zeros (z-plane) from the factors.
    gain : float
        Input gain of the SOS cascade in V/m (``"sos"`` only; 1.0 otherwise).
    sos : ndarray, shape (n, 6), optional
        Unit-gain sections ``[b0 b1 b2 1 a1 a2]`` (``"sos"`` only).
    A : ndarray, shape (n, n), optional
        Discrete state matrix (``"ss"`` only).
    B : ndarray, shape (n, 1), optional
        Input matrix, error [m] to state (``"ss"`` only).
    C : ndarray, shape (1, n), optional
        Output matrix, state to command [V] (``"ss"`` only).
    D : ndarray, shape (1, 1), optional
        Feed-through in V/m (``"ss"`` only).
    b : ndarray, optional
        Expanded numerator, highest power of z first, gain included (``"tf"`` only).
    a : ndarray, optional
        Expanded denominator with ``a[0] = 1`` (``"tf"`` only).
    description : str
        One line naming where the filter came from.
    info : dict
        Extra data; ``info["k"]`` is the zpk gain k of H(z) (see :meth:`gain_total`).
    """

    form: str
    fs_hz: float
    poles: np.ndarray
    zeros: np.ndarray
    gain: float = 1.0
    sos: np.ndarray | None = None
    A: np.ndarray | None = None
    B: np.ndarray | None = None
    C: np.ndarray | None = None
    D: np.ndarray | None = None
    b: np.ndarray | None = None
    a: np.ndarray | None = None
    description: str = ""
    info: dict = field(default_factory=dict)

    @property
    def n_states(self) -> int:
        """Number of state variables the realisation carries between samples."""
        if self.form == "sos":
            return 2 * self.sos.shape[0]
        if self.form == "ss":
            return self.A.shape[0]
        return len(self.a) - 1

    def coefficients(self) -> np.ndarray:
        """Every coefficient the generated code stores, flattened (for the rounding analysis)."""
        if self.form == "sos":
            return np.concatenate([[self.gain], self.sos[:, [0, 1, 2, 4, 5]].ravel()])
        if self.form == "ss":
            return np.concatenate([m.ravel() for m in (self.A, self.B, self.C, self.D)])
        return np.concatenate([self.b, self.a])

    def integrator_sign(self) -> float:
        """Sign of the controller's low-frequency action (residue at z = 1, else H(1)); +1 if zero."""
        z, p, k = self.zeros, self.poles, self.gain_total()
        at_one = np.abs(p - 1.0) < 1e-12
        rest_p = p[~at_one]
        val = k * np.prod(1.0 - z) / np.prod(1.0 - rest_p) if rest_p.size or z.size else k
        val = float(np.real(val))
        return -1.0 if val < 0 else 1.0

    def gain_total(self) -> float:
        """The zpk gain k of H(z) = k prod(z - z_i) / prod(z - p_i)."""
        return float(self.info.get("k", self.gain))


# ----------------------------------------------------------------------------- sources
def load_sources(controller: str | Path, axis: int | str | None = None, fs_hz: float | None = None,
                 feedforward: bool = False) -> list[Source]:
    """The filters to export from a system name/file, a controller file or a fitted model file.

    Parameters
    ----------
    controller : str or Path
        ``"single-axis"``, ``"xy"``, a system TOML, a controller TOML (``[controller]``, as
        written by ``nanopos control shape --out``) or a model TOML (``[tf.NAME]``, as written by
        ``nanopos identify``).
    axis : int or str, optional
        One axis of a system (index or name); every axis when None.
    fs_hz : float, optional
        Loop rate [Hz] for controller/model files (default 10 kHz); a system gives its own.
    feedforward : bool
        Also return the system's command pre-filter (axis 0), e.g. F(s) of Eq. (3.4).

    Returns
    -------
    list of Source
        One :class:`Source` per axis of a system (plus the pre-filter, labelled ``"ff"``, when
        ``feedforward`` is set and the system has one), or a single source for a controller or
        model file.

    Raises
    ------
    NanoposError
        If the file does not exist, a model file has no ``[tf.NAME]`` table, the loop rate is not
        a positive finite number, or ``fs_hz`` does not match a system's own rate.
    """
    p = Path(str(controller))
    if p.suffix == ".toml":
        if not p.is_file():
            raise NanoposError(f"{p}: no such controller, system or model file")
        from nanopos.validate import load_toml

        doc = load_toml(p, "controller file")
        if "controller" in doc:
            from nanopos.system.loader import load_controller_file

            from nanopos.system.loader import check_controller_rate

            spec = load_controller_file(p)
            rate = _rate(fs_hz, doc)
            check_controller_rate(p, spec, rate)
            return [Source(spec, rate, f"controller file {p.name} ({spec.source})")]
        if "tf" in doc and "axis" not in doc:
            names = sorted(doc["tf"]) if isinstance(doc["tf"], dict) else []
            if not names:
                raise NanoposError(f"{p}: a model file needs a [tf.NAME] table")
            name = "fit" if "fit" in names else names[0]
            spec = FilterSpec(kind="model", file=str(p), name=name, source=f"fitted model {p.name} [tf.{name}]")
            return [Source(spec, _rate(fs_hz, doc), f"fitted model {p.name} [tf.{name}]")]
    s = load_system(str(controller))
    if fs_hz is not None and abs(fs_hz - s.rate_hz) > 1e-9 * s.rate_hz:
        raise NanoposError(f"system '{s.name}' runs at {s.rate_hz:g} Hz; --fs {fs_hz:g} would not match the twin")
    axes = list(s.axes) if axis is None else [s.axis(axis)]
    out = [Source(a.controller, s.rate_hz, f"system '{s.name}' axis {a.name} controller ({a.controller.source})",
                  label=f"{a.name}") for a in axes]
    ff = s.axes[0].feedforward
    if feedforward and ff is not None:
        out.append(Source(ff, s.rate_hz, f"system '{s.name}' axis {s.axes[0].name} feedforward ({ff.source})",
                          label="ff"))
    return out


def _rate(fs_hz: float | None, doc: dict) -> float:
    if fs_hz is None:
        design = doc.get("design", {}) if isinstance(doc.get("design"), dict) else {}
        # `nanopos control shape` records loop_rate_hz; fs_hz / fs are read as before
        fs_hz = design.get("loop_rate_hz", design.get("fs_hz", design.get("fs", 10_000.0)))
    try:
        fs = float(fs_hz)
    except (TypeError, ValueError):
        raise NanoposError(f"loop rate must be a number [Hz], got {fs_hz!r}") from None
    if not (math.isfinite(fs) and fs > 0):
        raise NanoposError(f"loop rate must be positive and finite [Hz], got {fs_hz!r}")
    return fs


# ----------------------------------------------------------------------------- exact zpk
def _factor_roots(factors) -> tuple[np.ndarray, float]:
    """Roots of each factor (highest power first) and the product of their leading coefficients."""
    roots, lead = [], 1.0
    for f in factors:
        f = np.trim_zeros(np.asarray(f, float), "f")
        if f.size == 0:
            raise NanoposError("a transfer-function factor is all zeros")
        lead *= f[0]
        roots.extend(np.roots(f))
    return np.asarray(roots, complex), lead


def _spec_zpk(spec: FilterSpec) -> tuple[np.ndarray, np.ndarray, float, str]:
    """(zeros, poles, gain, domain) of a system entry, from its factors where it has them."""
    if spec.kind == "tf":
        z, ln = _factor_roots(spec.num)
        p, ld = _factor_roots(spec.den)
        return z, p, spec.gain * spec.to_si * ln / ld, spec.domain
    if spec.kind == "zpk":
        return (np.asarray(spec.zeros, complex), np.asarray(spec.poles, complex), spec.gain * spec.to_si,
                spec.domain)
    if spec.kind == "model":
        from nanopos.params import load_model_tf
        from nanopos.validate import load_toml

        load_model_tf(spec.file, spec.name)              # validates the model file (one-line errors)
        tf = load_toml(Path(spec.file), "model file")["tf"][spec.name]
        z, ln = _factor_roots(tf.get("num", ()))
        p, ld = _factor_roots(tf.get("den", ()))
        return z, p, float(tf.get("gain", 1.0)) * float(tf.get("to_si", 1.0)) * ln / ld, spec.domain
    A = np.array(spec.A, float).reshape(len(spec.A), -1) if spec.A else np.zeros((0, 0))
    z, p, k = signal.ss2zpk(A, np.array(spec.B, float).reshape(A.shape[0], -1),
                            np.array(spec.C, float).reshape(1, -1), np.array(spec.D, float).reshape(1, 1))
    return np.asarray(z, complex), np.asarray(p, complex), float(k) * spec.to_si, spec.domain


def discrete_zpk(spec: FilterSpec, fs_hz: float) -> tuple[np.ndarray, np.ndarray, float]:
    """Exact discrete zeros, poles and gain of ``spec`` at ``fs_hz`` [Hz] (Tustin, no pre-warping).

    Parameters
    ----------
    spec : FilterSpec
        The filter's system entry; an s-domain entry is mapped by the bilinear transform, a
        z-domain one is used as is.
    fs_hz : float
        Loop rate in Hz.

    Returns
    -------
    zeros : ndarray of complex
        Discrete zeros.
    poles : ndarray of complex
        Discrete poles; a pole within 1e-13 of z = 1 is set to exactly 1.
    gain : float
        zpk gain k of H(z) = k prod(z - z_i) / prod(z - p_i), SI units (V/m for a controller).

    Raises
    ------
    NanoposError
        If the filter has more zeros than poles (improper).
    """
    z, p, k, domain = _spec_zpk(spec)
    if z.size > p.size:
        raise NanoposError("the controller has more zeros than poles (improper); it cannot be realised")
    if domain == "s":
        z, p, k = signal.bilinear_zpk(z, p, k, fs_hz)
    p = np.where(np.abs(p - 1.0) < 1e-13, 1.0 + 0j, p)      # Tustin maps s = 0 to z = 1 exactly
    return np.asarray(z, complex), np.asarray(p, complex), float(np.real(k))


# ----------------------------------------------------------------------------- realisations
def _sos_from_zpk(z: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Second-order sections (unit gain) with each pole at z = 1 in a first-order section, last."""
    z, p = list(z), list(p)
    tail = []
    while any(abs(q - 1.0) == 0 for q in p):
        p.remove(next(q for q in p if abs(q - 1.0) == 0))
        real = [w for w in z if abs(w.imag) < 1e-12 * max(1.0, abs(w))]
        if real:
            w = min(real, key=lambda w: abs(w - 1.0))
            z.remove(w)
            tail.append([1.0, -w.real, 0.0, 1.0, -1.0, 0.0])
        else:
            tail.append([0.0, 1.0, 0.0, 1.0, -1.0, 0.0])
    body = np.zeros((0, 6))
    if p:
        zz = np.asarray(z, complex)
        while zz.size < len(p):              # keep the sections proper: pad zeros at the origin
            zz = np.append(zz, 0.0)
        body = signal.zpk2sos(zz, np.asarray(p, complex), 1.0)
    elif z:
        raise NanoposError("the controller has more zeros than poles besides its integrators")
    return np.vstack([body, np.asarray(tail, float).reshape(-1, 6)])


def realise(source: Source, form: str = "sos") -> Realisation:
    """The discrete realisation ``form`` ("sos", "ss" or "tf") of ``source`` at its loop rate.

    Parameters
    ----------
    source : Source
        The filter and its loop rate ``source.fs_hz`` [Hz].
    form : str
        ``"sos"`` (default), ``"ss"`` or ``"tf"``; see the module docstring.

    Returns
    -------
    Realisation
        The realisation, with the exact discrete poles and zeros and ``info["k"]`` the zpk gain.

    Raises
    ------
    NanoposError
        If ``form`` is unknown or the filter cannot be realised (improper).
    """
    if form not in FORMS:
        raise NanoposError(f"form must be one of {', '.join(FORMS)}, got {form!r}")
    fs = source.fs_hz
    z, p, k = discrete_zpk(source.spec, fs)
    base = dict(form=form, fs_hz=fs, poles=p, zeros=z, description=source.description, info={"k": k})
    if form == "sos":
        return Realisation(gain=k, sos=_sos_from_zpk(z, p), **base)
    if form == "ss":
        from nanopos.plant.compose import lti
        from nanopos.sim.engine import discrete_controller

        import warnings

        with warnings.catch_warnings():           # an expanded high-order model is ill-conditioned:
            warnings.simplefilter("ignore")      # the numerics check reports what that does
            A, B, C, D = discrete_controller(lti(source.spec, 1.0 / fs, "tf", source.label), 1.0 / fs)
        return Realisation(A=A, B=B, C=C, D=D, **base)
    b, a = signal.zpk2tf(z, p, k)
    return Realisation(b=np.real(b), a=np.real(a), **base)
