"""The system description: one stage as a tree of frozen dataclasses (SI units).

A *system* is what a precision-motion engineer writes down about a stage::

    System
    ├── meta            name, description
    ├── loop            rate [Hz], computation delay [samples]
    ├── electronics     amplifier mode/gain/bandwidth/SNR/THD, DAC bits/range, sensor step/noise
    ├── limits          mean and peak coil power [W], supply voltage [V], current [A], stroke [m]
    ├── disturbances    floor vibration, amplifier 1/f and power-dependent noise, thermal drift
    └── axes            one Axis per motion axis ("x", "y", ...)
        ├── actuator    voice coil (K_t, R, L, moving mass, peak force) or an MMA
        ├── flexure     lumped (mass, stiffness, damping) or a mechanism file of the builder
        ├── plant       "physics" (composed from the above) or an identified model
        ├── controller  s- or z-domain transfer function / zpk / state space, or a model file
        └── feedforward optional command pre-filter (same forms)

Every scalar is a :class:`Quantity` (value, unit, source).  The schema below fixes the one
canonical key and unit of each physical quantity; :mod:`nanopos.system.loader` reads TOML into
this tree and refuses anything else with a one-line message naming the key.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace
from typing import Any

from nanopos.errors import NanoposError


@dataclass(frozen=True)
class Quantity:
    """One scalar: SI ``value``, its ``unit`` and where it comes from (``source``).

    Attributes
    ----------
    value : float
        The value, in the SI unit ``unit``.
    unit : str
        The key's canonical unit (one of the alternatives of :attr:`Spec.unit`, e.g. ``"V/V"``).
    source : str
        Provenance: ``"user"`` (default), ``"default"``/``"schema default"``, ``"user override"``, a
        datasheet, or the source of a referenced bundled parameter.
    note : str
        Optional remark; empty if none.
    """

    value: float
    unit: str
    source: str = "user"
    note: str = ""

    def __float__(self) -> float:
        return float(self.value)


@dataclass(frozen=True)
class Spec:
    """Schema entry of one scalar key: canonical unit, allowed range, default, meaning.

    Attributes
    ----------
    unit : str
        Canonical SI unit of the key (alternatives separated by ``|``, e.g. ``"V/V|A/V"``).
    lo, hi : float
        Allowed range, in ``unit``: ``lo <= value <= hi`` (``value > lo`` with ``lo_open``);
        ``hi`` may be ``inf``.
    help : str
        Meaning of the key, used in messages and in written TOML comments.
    default : float or None
        Value used when the key is not given; None: required (unless the section is optional).
    lo_open : bool
        True: the value must be > ``lo`` (not >=).
    integer : bool
        True: the value must be a whole number.
    """

    unit: str
    lo: float
    hi: float
    help: str
    default: float | None = None      # None: required (unless the section is optional)
    lo_open: bool = False             # True: value must be > lo (not >=)
    integer: bool = False

    def allowed(self) -> str:
        lo = f"> {self.lo:g}" if self.lo_open else f">= {self.lo:g}"
        rng = f"{lo} and <= {self.hi:g}" if math.isfinite(self.hi) else lo
        kind = "an integer" if self.integer else "a number"
        return f"{kind} {rng} [{self.unit}]"

    def check(self, key: str, value: Any) -> float:
        """``value`` as a float if it is a number within this entry's range, else a one-line error.

        Parameters
        ----------
        key : str
            Key path shown in the message (e.g. ``"stage.toml: axis.x.flexure.stiffness"``).
        value : int or float
            The value, in :attr:`unit` (bool refused).

        Returns
        -------
        float
            The value, in :attr:`unit`.

        Raises
        ------
        NanoposError
            If ``value`` is not a finite number in the allowed range, or not whole for an
            :attr:`integer` entry.
        """
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise NanoposError(f"{key} must be {self.allowed()}, got {value!r}")
        v = float(value)
        ok = math.isfinite(v) and (v > self.lo if self.lo_open else v >= self.lo) and v <= self.hi
        if not ok or (self.integer and v != int(v)):
            raise NanoposError(f"{key} must be {self.allowed()}, got {value!r}")
        return v


INF = math.inf

#: canonical keys per section (one key per physical quantity; these names are used everywhere)
SCHEMA: dict[str, dict[str, Spec]] = {
    "loop": {
        "rate": Spec("Hz", 10.0, 1e7, "feedback loop (sample) rate"),
        "delay_samples": Spec("samples", 0, 1, "computation delay of the controller (0 or 1 sample)", 0.0,
                              integer=True),
    },
    "electronics": {
        "amplifier_gain": Spec("V/V|A/V", 1e-6, 1e4, "amplifier gain (V/V voltage mode, A/V current mode)"),
        "amplifier_bandwidth": Spec("Hz", 1e-3, 1e8, "amplifier -3 dB bandwidth (first order)"),
        "amplifier_snr": Spec("dB", 0.0, 300.0, "amplifier signal-to-noise ratio at full output", 300.0),
        "amplifier_thd": Spec("dB", -300.0, 0.0, "amplifier total harmonic distortion (-300: none)", -300.0),
        "dac_bits": Spec("bit", 1, 32, "DAC resolution", 16.0, integer=True),
        "dac_range": Spec("V", 1e-3, 1e3, "DAC output range (+-)", 10.0),
        "sensor_quantization": Spec("m", 0.0, 1e-3, "position sensor quantization step (0: none)", 0.0),
        "sensor_noise_rms": Spec("m", 0.0, 1e-3, "position sensor reading noise RMS", 0.0),
    },
    "limits": {
        "power": Spec("W", 0.0, 1e6, "continuous (mean) coil power limit per axis, an error above it (0: not checked)", 0.0),
        "rated_power": Spec("W", 0.0, 1e6, "advisory continuous (mean) power rating per axis: a warning above it, "
                            "not an error (0: none)", 0.0),
        "peak_power": Spec("W", 0.0, 1e7, "peak coil power (0: not checked)", 0.0),
        "voltage": Spec("V", 0.0, 1e4, "amplifier supply voltage limit, the drive saturates here (0: none)", 0.0),
        "current": Spec("A", 0.0, 1e4, "peak coil current (0: from the actuator's peak force)", 0.0),
        "stroke": Spec("m", 1e-6, 1.0, "travel from the centre (+-)"),
    },
    "disturbances": {
        "floor_vibration_rms": Spec("m", 0.0, 1e-3, "output disturbance from floor vibration (relative stage/sensor "
                                    "motion), RMS over 0..fs/2 (0: off)", 0.0),
        "floor_vibration_corner": Spec("Hz", 0.0, 1e5, "floor-vibration PSD corner: flat below, falling as "
                                       "f^(-2 rolloff) above (the stage's first mode)", 20.0, lo_open=True),
        "floor_vibration_highpass": Spec("Hz", 0.0, 1e4, "floor-vibration PSD high-pass corner (isolation-table "
                                         "mount resonance); below the corner frequency", 1.0, lo_open=True),
        "floor_vibration_rolloff": Spec("-", 0.0, 10.0, "floor-vibration PSD roll-off order m above the corner "
                                        "(PSD ~ f^-2m)", 2.0, lo_open=True),
        "amplifier_flicker_corner": Spec("Hz", 0.0, 1e5, "1/f corner of the amplifier noise: PSD S_w (1 + f_k/f) "
                                         "(0: white)", 0.0),
        "amplifier_noise_power_exponent": Spec("-", 0.0, 5.0, "exponent a of the amplifier noise RMS vs delivered "
                                               "power, ((1 + P/P_s) / (1 + P_ref/P_s))^a (0: power-independent)", 0.0),
        "amplifier_noise_power_scale": Spec("W", 0.0, 1e6, "power P_s at which the load-dependent amplifier noise "
                                            "equals the quiescent part", 20.0, lo_open=True),
        "amplifier_noise_power_ref": Spec("W", 0.0, 1e6, "electrical power at which the amplifier SNR was measured",
                                          0.0),
        "thermal_delta_t": Spec("K", -100.0, 100.0, "temperature change of the encoder scale", 0.0),
        "thermal_drift_rate": Spec("K/s", -1.0, 1.0, "temperature ramp of the encoder scale during a run "
                                   "(slow drift of the reading away from the scale origin; 0: none)", 0.0),
        "sensor_scale_expansion": Spec("1/K", 0.0, 1e-3, "thermal expansion coefficient of the sensor scale "
                                       "(0: none)", 0.0),
    },
    "actuator": {
        "force_constant": Spec("N/A", 1e-6, 1e4, "force constant K_t (= back-EMF constant)"),
        "resistance": Spec("ohm", 1e-6, 1e5, "coil resistance R"),
        "inductance": Spec("H", 1e-9, 10.0, "coil inductance L"),
        "moving_mass": Spec("kg", 0.0, 1e3, "actuator moving mass (magnet or coil) added to a lumped flexure's mass; with a "
                                                  "mechanism flexure put it in the mechanism's stage mass", 0.0),
        "peak_force": Spec("N", 0.0, 1e6, "peak force rating (0: not checked)", 0.0),
    },
    "flexure": {
        "mass": Spec("kg", 1e-6, 1e3, "moving stage mass (without the actuator's moving mass)"),
        "stiffness": Spec("N/m", 1e-3, 1e9, "bearing stiffness in the motion direction"),
        "damping_ratio": Spec("-", 0.0, 10.0, "damping ratio of the suspension mode", 0.01),
    },
    "mechanism": {
        "damping_beta": Spec("s", 0.0, 1.0, "stiffness-proportional damping D = beta K", 2e-5),
        "operating_point": Spec("m", -1.0, 1.0, "operating point (motion-direction position)", 0.0),
    },
}

ACTUATOR_KINDS = ("voice_coil", "mma")
FLEXURE_KINDS = ("lumped", "mechanism")
PLANT_KINDS = ("physics", "tf", "model")
FILTER_KINDS = ("tf", "zpk", "ss", "model")
DOMAINS = ("s", "z")
AMPLIFIER_MODES = ("voltage", "current")


def _q(section: str, key: str, value: float, source: str = "schema default") -> Quantity:
    return Quantity(float(value), SCHEMA[section][key].unit, source)


@dataclass(frozen=True)
class Section:
    """A section of scalar quantities (keys of :data:`SCHEMA` [section]).

    ``sec["key"]`` is the SI value of a key (a one-line error naming the section if absent).

    Attributes
    ----------
    values : dict of str to Quantity
        The quantities by key (keys given or defaulted).
    section : str
        Key path of the section (e.g. ``"loop"``, ``"axis.x.actuator"``), for messages.
    """

    values: dict[str, Quantity]
    section: str

    def __getitem__(self, key: str) -> float:
        try:
            return self.values[key].value
        except KeyError:
            raise NanoposError(f"[{self.section}] has no key '{key}'; known: {', '.join(sorted(self.values))}") from None

    def quantity(self, key: str) -> Quantity:
        self[key]
        return self.values[key]

    def get(self, key: str, default: float | None = None) -> float | None:
        """The SI value of ``key``, or ``default`` when the section does not hold it.

        Parameters
        ----------
        key : str
            Key of the section.
        default : float or None, default None
            Returned when ``key`` is absent.

        Returns
        -------
        float or None
            The value in the key's SI unit, or ``default``.
        """
        q = self.values.get(key)
        return default if q is None else q.value


@dataclass(frozen=True)
class FilterSpec:
    """A controller, feedforward or identified plant: one of several LTI forms (SI units).

    kind "tf": factored ``gain``, ``num``/``den`` factor lists (highest power first) and
    ``to_si`` (as the thesis prints them); "zpk": ``zeros``/``poles`` [rad/s or z] and
    ``gain``; "ss": ``A``, ``B``, ``C``, ``D``; "model": ``file`` written by ``nanopos identify``
    (``name`` of its [tf] table).  ``domain`` "s" or "z" (z: sampled at the loop rate).

    Attributes
    ----------
    kind : str
        ``"tf"``, ``"zpk"``, ``"ss"`` or ``"model"`` (an identified plant may also be
        ``"physics"`` in the file; such an entry is stored as None).
    domain : str
        ``"s"`` (continuous, default) or ``"z"`` (discrete, sampled at the loop rate).
    gain : float
        Gain of a ``tf`` (factored form) or ``zpk`` entry, default 1.0.
    num, den : tuple of tuple of float
        ``tf``: numerator / denominator factors, each a tuple of coefficients (highest power
        first), as printed.
    zeros, poles : tuple of float
        ``zpk``: zeros and poles, in rad/s (domain "s") or in the z-plane (domain "z").
    A, B, C, D : tuple of tuple of float
        ``ss``: state-space matrices, one tuple per row.
    to_si : float
        Factor that converts the printed filter to SI units (default 1.0).
    file : str
        ``model``: the model TOML file written by ``nanopos identify`` (a relative path is
        resolved against the system file's folder).
    name : str
        ``model``: name of the ``[tf.NAME]`` table in ``file`` (default ``"fit"``).
    unit : str
        SI unit of the filter (e.g. ``"m/V"``); empty if not stated.
    source : str
        Provenance (default ``"user"``).
    note : str
        Optional remark; empty if none.
    """

    kind: str
    domain: str = "s"
    gain: float = 1.0
    num: tuple = ()
    den: tuple = ()
    zeros: tuple = ()
    poles: tuple = ()
    A: tuple = ()
    B: tuple = ()
    C: tuple = ()
    D: tuple = ()
    to_si: float = 1.0
    file: str = ""
    name: str = "fit"
    unit: str = ""
    source: str = "user"
    note: str = ""


class _Component:
    """A part with a ``kind`` and a :class:`Section` of scalars; ``part["key"]`` is the SI value."""

    values: Section

    def __getitem__(self, key: str) -> float:
        return self.values[key]


@dataclass(frozen=True)
class Actuator(_Component):
    """kind "voice_coil" or "mma"; scalars of SCHEMA["actuator"]; ``design``: MMA parameter-set name.

    ``actuator["key"]`` is the SI value of a scalar.

    Attributes
    ----------
    kind : str
        ``"voice_coil"`` or ``"mma"``.
    values : Section
        The scalars of ``SCHEMA["actuator"]``: force constant [N/A], resistance [ohm],
        inductance [H], moving mass [kg], peak force [N].
    design : str
        MMA parameter-set name or file; empty if none.
    """

    kind: str
    values: Section
    design: str = ""


@dataclass(frozen=True)
class Flexure(_Component):
    """kind "lumped" (mass, stiffness, damping ratio) or "mechanism" (builder file/name, ports).

    ``flexure["key"]`` is the SI value of a scalar.

    Attributes
    ----------
    kind : str
        ``"lumped"`` or ``"mechanism"``.
    values : Section
        Lumped: the scalars of ``SCHEMA["flexure"]`` (mass [kg], stiffness [N/m], damping
        ratio [-]); mechanism: those of ``SCHEMA["mechanism"]`` (damping beta [s], operating
        point [m]).
    mechanism : str
        Mechanism: a bundled mechanism name (``mech1``, ``mech2``, ``xy``) or a mechanism
        ``.toml`` file; empty for a lumped flexure.
    input, output : str
        Mechanism: names of the input (force) and output (measured) ports; empty: the
        mechanism's default.
    thickness : float or None
        Mechanism: beam thickness of the mechanism's flexures [m] (0 < thickness <= 0.1);
        None: the mechanism's own.
    """

    kind: str
    values: Section
    mechanism: str = ""
    input: str = ""
    output: str = ""
    thickness: float | None = None


@dataclass(frozen=True)
class Axis:
    """One motion axis: actuator, flexure, plant choice, controller, feedforward.

    Attributes
    ----------
    name : str
        Axis name (``"x"``, ``"y"``, ...).
    actuator : Actuator
        The axis' actuator.
    flexure : Flexure
        The axis' flexure (suspension).
    controller : FilterSpec
        The feedback controller.
    plant : FilterSpec or None
        An identified plant model; None (or kind ``"physics"`` in the file): the plant is
        composed from the physics.
    feedforward : FilterSpec or None
        Optional command pre-filter; None: none.
    """

    name: str
    actuator: Actuator
    flexure: Flexure
    controller: FilterSpec
    plant: FilterSpec | None = None          # None or kind "physics": composed from the physics
    feedforward: FilterSpec | None = None


@dataclass(frozen=True)
class System:
    """A whole stage; see the module docstring.  Build with :func:`nanopos.system.load_system`.

    Attributes
    ----------
    name : str
        ``meta.name`` (default: the file's stem).
    description : str
        ``meta.description``; empty if none.
    amplifier_mode : str
        ``"voltage"`` (the amplifier drives the coil voltage) or ``"current"`` (a current loop
        drives the coil current).
    loop : Section
        ``[loop]``: rate [Hz], delay_samples [samples].
    electronics : Section
        ``[electronics]``: amplifier, DAC and sensor scalars (see :data:`SCHEMA`).
    limits : Section
        ``[limits]``: power [W], peak power [W], voltage [V], current [A], stroke [m].
    disturbances : Section
        ``[disturbances]``: floor vibration, amplifier noise and thermal drift scalars.
    axes : tuple of Axis
        The motion axes, in file order.
    path : str
        Where the description came from (file path or bundled name); empty if not given.
    raw : dict
        The parsed TOML document (not compared, not shown in the repr).
    """

    name: str
    description: str
    amplifier_mode: str
    loop: Section
    electronics: Section
    limits: Section
    disturbances: Section
    axes: tuple[Axis, ...]
    path: str = ""
    raw: dict = field(default_factory=dict, compare=False, repr=False)

    # -- convenience -------------------------------------------------------------------
    @property
    def rate_hz(self) -> float:
        """Loop (sample) rate [Hz]."""
        return self.loop["rate"]

    @property
    def dt(self) -> float:
        """Sample period [s]."""
        return 1.0 / self.rate_hz

    @property
    def n_axes(self) -> int:
        return len(self.axes)

    def axis(self, name: str | int = 0) -> Axis:
        """The axis called ``name`` (or by index)."""
        if isinstance(name, int):
            if not 0 <= name < len(self.axes):
                raise NanoposError(f"system '{self.name}' has {len(self.axes)} axes; index {name} is out of range")
            return self.axes[name]
        for a in self.axes:
            if a.name == name:
                return a
        raise NanoposError(f"system '{self.name}' has no axis '{name}'; axes: {', '.join(a.name for a in self.axes)}")

    def current_limit_a(self) -> float | None:
        """The coil-current limit [A] the twins enforce: ``limits.current`` where it is set, else
        the smallest actuator rating peak_force / force_constant over the axes (``limits.current``
        = 0 means exactly that); None when neither is given (not checked)."""
        cur = self.limits.get("current")
        if cur:
            return float(cur)
        if self.axes and all(a.actuator.values.get("peak_force") for a in self.axes):
            return float(min(a.actuator["peak_force"] / a.actuator["force_constant"] for a in self.axes))
        return None

    def checks_off(self) -> list[str]:
        """The limit checks this system switches off (a rating of 0 or not given)."""
        off = [f"limits.{k}" for k in ("power", "peak_power", "voltage") if not self.limits.get(k)
               and not (k == "power" and self.limits.get("rated_power"))]   # an advisory rating is checked
        if self.current_limit_a() is None:
            off.append("limits.current")
        return off

    def with_values(self, overrides: dict[str, float] | None = None, **kw: float) -> "System":
        """A copy with scalar values replaced by dotted key (``"axis.x.flexure.stiffness"``).

        Keyword form uses ``__`` for dots: ``with_values(loop__rate=5e3)``.  Each value is
        validated against the schema; the source becomes "user override".

        Parameters
        ----------
        overrides : dict of str to float, optional
            Dotted keys -> values in the keys' SI units (see
            :func:`nanopos.system.loader.apply_overrides`).
        **kw : float
            More overrides, ``__`` standing for ``.`` in the key; they win over ``overrides``.

        Returns
        -------
        System
            A new, validated system with the values replaced.

        Raises
        ------
        NanoposError
            If a key is unknown or a value is out of range.
        """
        from nanopos.system.loader import apply_overrides

        items = dict(overrides or {})
        items.update({k.replace("__", "."): v for k, v in kw.items()})
        return apply_overrides(self, items)


def section_replace(sec: Section, key: str, q: Quantity) -> Section:
    """A copy of ``sec`` with the quantity of ``key`` set to ``q`` (added if absent).

    Parameters
    ----------
    sec : Section
        The section.
    key : str
        Key to set (not checked against the schema here).
    q : Quantity
        The new quantity.

    Returns
    -------
    Section
        A new section; ``sec`` is unchanged.
    """
    vals = dict(sec.values)
    vals[key] = q
    return replace(sec, values=vals)


def dataclass_keys(cls) -> list[str]:
    return [f.name for f in fields(cls)]
