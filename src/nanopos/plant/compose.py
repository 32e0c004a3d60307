"""Plants, controllers and filters composed from a system description (SI units).

From a :class:`nanopos.system.System`:

* :func:`lti` turns a controller/feedforward/plant entry (s- or z-domain TF, ZPK, SS or a model
  file written by ``nanopos identify``) into a python-control object;
* :func:`physics_plant` composes the linear plant of one axis from the physics::

      amplifier   voltage mode: dV_a/dt = w_a (G u - V_a);   current mode: di/dt = w_a (G u - i)
      coil        L di/dt = V_a - R i - K_t v_act            (voltage mode; K_e = K_t)
      mechanics   M q'' + D q' + K q = b K_t i               lumped:  M = m_stage + m_actuator,
                                                                      K = k, D = 2 zeta sqrt(k M)
                                                             mechanism: M, K of nanopos.flexure at the
                                                                      operating point, D = beta K
      sensor      y = c q                                    (quantization and noise: in the twin)

* :func:`axis_plant` returns the identified plant where the system gives one, else the physics;
* :func:`plant_model` builds the twin's :class:`~nanopos.plant.physical.PlantModel` (all axes).
"""

from __future__ import annotations

import math
from pathlib import Path

import control
import numpy as np

from nanopos.errors import NanoposError
from nanopos.params import TransferFunctionSpec
from nanopos.plant.physical import PlantModel
from nanopos.system import FilterSpec, System, load_system

PLANT_SOURCES = ("auto", "physics", "identified")


def _system(system) -> System:
    return load_system("single-axis" if system is None else system)


def tf_spec(spec: FilterSpec, name: str = "") -> TransferFunctionSpec:
    """The factored :class:`~nanopos.params.TransferFunctionSpec` of a ``kind = "tf"`` entry.

    Parameters
    ----------
    spec : FilterSpec
        System entry of kind "tf".
    name : str
        Name used in messages and for the spec.

    Returns
    -------
    TransferFunctionSpec
        Same gain, factors, SI conversion and unit.

    Raises
    ------
    NanoposError
        If ``spec`` is not of kind "tf".
    """
    if spec.kind != "tf":
        raise NanoposError(f"{name or 'filter'} is of kind '{spec.kind}', not a factored transfer function")
    return TransferFunctionSpec(name=name, source=spec.source, gain=spec.gain, num=spec.num, den=spec.den,
                                to_si=spec.to_si, si_unit=spec.unit, note=spec.note)


def _model_file(spec: FilterSpec):
    from nanopos.params import load_model_tf
    from nanopos.system.loader import is_controller_file

    f = Path(spec.file)
    if is_controller_file(f):
        raise NanoposError(f"{f} is a controller file (nanopos control shape); only [axis.NAME.controller] can "
                           "name one: a plant or feedforward entry needs a model file (nanopos identify --out)")
    return load_model_tf(spec.file, spec.name)


def lti(spec: FilterSpec, dt: float, form: str = "ss", name: str = ""):
    """python-control object of a system entry: continuous (domain "s") or sampled at ``dt`` [s] ("z").

    ``form="ss"`` (default) gives a well-conditioned state space (s-domain factored TFs as a
    cascade of their factors); ``"tf"`` a transfer function.

    Parameters
    ----------
    spec : FilterSpec
        System entry (kind "tf", "zpk", "ss" or "model").
    dt : float
        Sample time [s] of a z-domain entry (ignored for domain "s").
    form : {"ss", "tf"}
        State space or transfer function.
    name : str
        Name used in messages.

    Returns
    -------
    control.StateSpace or control.TransferFunction
        SISO system in SI units (``to_si`` applied).

    Raises
    ------
    NanoposError
        If ``form`` is invalid, the entry cannot be realised, is not SISO, or has
        non-finite coefficients.
    """
    if form not in ("ss", "tf"):
        raise NanoposError(f"form must be 'ss' or 'tf', got {form!r}")
    ts = dt if spec.domain == "z" else 0
    if spec.kind == "tf" and spec.domain == "s":
        s = tf_spec(spec, name)
        with np.errstate(all="ignore"):
            try:
                out = s.as_ss(True) if form == "ss" else s.as_tf(True)
            except (ValueError, ArithmeticError) as exc:
                raise NanoposError(f"{name or 'filter'}: cannot be realised ({exc})") from None
        return _finite(out, name)
    if spec.kind == "tf":
        num, den = tf_spec(spec, name).polynomials()
        sys = control.tf(num * spec.to_si, den, ts)
    elif spec.kind == "zpk":
        sys = control.zpk(list(spec.zeros), list(spec.poles), spec.gain * spec.to_si, dt=ts)
    elif spec.kind == "ss":
        try:
            sys = control.ss(np.array(spec.A, float).reshape(len(spec.A), -1) if spec.A else np.zeros((0, 0)),
                             np.array(spec.B, float), np.array(spec.C, float), np.array(spec.D, float) * 1.0, ts)
        except (ValueError, control.ControlDimension) as exc:
            raise NanoposError(f"{name or 'state space'}: inconsistent A, B, C, D ({exc})") from None
        sys = sys * spec.to_si if spec.to_si != 1.0 else sys
    else:
        sys = _model_file(spec)
        if spec.domain == "z":
            sys = control.tf(sys.num, sys.den, dt)
    if sys.ninputs != 1 or sys.noutputs != 1:
        raise NanoposError(f"{name or 'filter'} must be SISO, got {sys.noutputs}x{sys.ninputs}")
    return _finite(control.ss(sys) if form == "ss" else control.tf(sys), name)


def _finite(sys, name: str):
    """``sys`` if its realisation is finite and its poles are finite, else a one-line error."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        ss = control.ss(sys) if isinstance(sys, control.TransferFunction) else sys
        mats = [np.asarray(m, float) for m in (ss.A, ss.B, ss.C, ss.D)]
        ok = all(np.all(np.isfinite(m)) for m in mats) and np.all(np.isfinite(ss.poles()))
    if not ok:
        raise NanoposError(f"{name or 'filter'}: its coefficients give non-finite values (a leading coefficient "
                           "near zero, or badly scaled numbers); write each factor with a leading 1")
    return sys


def controller(system=None, axis: int | str = 0, form: str = "tf"):
    """The feedback controller of one axis [V/m] (``form="tf"`` as the thesis twins used it).

    Parameters
    ----------
    system : System, str or pathlib.Path, optional
        System description (a loaded :class:`nanopos.system.System`, a bundled name or a TOML
        path); default the bundled "single-axis".
    axis : int or str
        Axis index or name.
    form : {"ss", "tf"}
        State space or transfer function.

    Returns
    -------
    control.TransferFunction or control.StateSpace
        The controller [V/m], discrete at the system's dt [s] for a z-domain entry.

    Raises
    ------
    NanoposError
        If the axis is unknown or its controller cannot be realised.
    """
    s = _system(system)
    a = s.axis(axis)
    return lti(a.controller, s.dt, form, f"axis.{a.name}.controller")


def feedforward(system=None, axis: int | str = 0, form: str = "tf"):
    """The command pre-filter of one axis [-], or None when the system has none.

    A pre-filter acts on the command outside the loop, so it must be stable: a pole on or right
    of the imaginary axis (on or outside the unit circle, discrete) is refused in one line.

    Parameters
    ----------
    system : System, str or pathlib.Path, optional
        System description (a loaded :class:`nanopos.system.System`, a bundled name or a TOML
        path); default the bundled "single-axis".
    axis : int or str
        Axis index or name.
    form : {"ss", "tf"}
        State space or transfer function.

    Returns
    -------
    control.TransferFunction, control.StateSpace or None
        The pre-filter (dimensionless), or None.

    Raises
    ------
    NanoposError
        If the pre-filter is unstable or cannot be realised.
    """
    s = _system(system)
    a = s.axis(axis)
    if a.feedforward is None:
        return None
    where = f"axis.{a.name}.feedforward"
    F = lti(a.feedforward, s.dt, form, where)
    p = np.asarray(control.poles(F), complex)
    bad = p[np.abs(p) >= 1.0] if control.isdtime(F, strict=True) else p[p.real >= 0.0]
    if bad.size:
        raise NanoposError(f"{where}: a command pre-filter must be stable, but it has a pole at {bad[0]:.6g} "
                           f"{'(|z| >= 1)' if control.isdtime(F, strict=True) else 'rad/s (real part >= 0)'}")
    return F


def identified_plant(system=None, axis: int | str = 0, form: str = "ss"):
    """The identified plant of one axis [m/V] (e.g. Eq. 3.1), or None when the system gives none.

    Parameters
    ----------
    system : System, str or pathlib.Path, optional
        System description (a loaded :class:`nanopos.system.System`, a bundled name or a TOML
        path); default the bundled "single-axis".
    axis : int or str
        Axis index or name.
    form : {"ss", "tf"}
        State space or transfer function.

    Returns
    -------
    control.StateSpace, control.TransferFunction or None
        Command [V] to position [m], or None.
    """
    s = _system(system)
    a = s.axis(axis)
    if a.plant is None:
        return None
    if a.plant.kind == "model":
        _warn_unmodelled_delay(s, a)
    return lti(a.plant, s.dt, form, f"axis.{a.name}.plant")


def model_delay_note(fitted_s: float, dt: float, delay_samples: int) -> str:
    """What a model file's fitted delay holds beside what the sampled loop already models.

    The fit's pure delay (``[identify] delay_s``) holds the hold's half sample (T/2, which the
    ZOH-sampled loop models), any computation delay the recording went through (the loop's
    ``delay_samples`` x T, when the excitation ran through the rig's controller task) and the
    amplifier/transport lag; only the rational part of the model becomes the plant.

    Parameters
    ----------
    fitted_s : float
        The fitted delay [s].
    dt : float
        Loop sample time T [s].
    delay_samples : int
        The system's computation delay [samples].

    Returns
    -------
    str
        One line for the user, with the unmodelled remainder [µs] for both readings.
    """
    rest_with = fitted_s - dt / 2 - delay_samples * dt
    rest_without = fitted_s - dt / 2
    head = (f"the plant model's fitted delay of {fitted_s * 1e6:.1f} us ([identify] delay_s) is not part of the "
            f"plant: the sampled loop models the hold's {dt * 5e5:.1f} us")
    where = " (docs/getting-started.md, Your own stage)"

    def rest(x):
        return f"{x * 1e6:.1f} us stay unmodelled" if x >= 0 else f"the fit found {-x * 1e6:.1f} us less than the loop models"

    if delay_samples == 0:
        return f"{head} and no computation delay; {rest(rest_without)}{where}"
    return (f"{head} and delay_samples = {delay_samples} ({delay_samples * dt * 1e6:.0f} us); "
            f"{rest(rest_with)} if the recording went through that computation delay, "
            f"{rest(rest_without)} if not{where}")


def _warn_unmodelled_delay(s: System, a) -> None:
    """Warn (once per message) when a model-file plant carries a fitted delay the loop does not hold."""
    import warnings

    from nanopos.params import model_delay_s

    fitted = model_delay_s(a.plant.file)
    d = int(s.loop["delay_samples"])
    tol = 0.05 * s.dt                 # either reading explaining the fitted delay: nothing to say
    if fitted > 0 and abs(fitted - s.dt / 2 - d * s.dt) > tol and abs(fitted - s.dt / 2) > tol:
        warnings.warn(f"axis.{a.name}.plant: " + model_delay_note(fitted, s.dt, d), UserWarning, stacklevel=3)


# ----------------------------------------------------------------------------- physics
def mechanics(system=None, axis: int | str = 0, y_op: float | None = None):
    """(M, D, K, b, c) of one axis' suspension: force at the actuator [N] -> sensed position [m].

    Parameters
    ----------
    system : System, str or pathlib.Path, optional
        System description (a loaded :class:`nanopos.system.System`, a bundled name or a TOML
        path); default the bundled "single-axis".
    axis : int or str
        Axis index or name.
    y_op : float, optional
        Operating point [m] of the mechanism; default the axis' ``operating_point``.

    Returns
    -------
    M : numpy.ndarray
        Mass matrix [kg], (n, n) (1 x 1 for a lumped flexure, the actuator's moving mass included).
    D : numpy.ndarray
        Damping matrix [N·s/m], (n, n) (β·K for a mechanism).
    K : numpy.ndarray
        Stiffness matrix [N/m], (n, n).
    b : numpy.ndarray
        Input vector, (n,).
    c : numpy.ndarray
        Output vector, (n,).
    """
    s = _system(system)
    a = s.axis(axis)
    fl = a.flexure
    if fl.kind == "lumped":
        M = fl["mass"] + a.actuator.values.get("moving_mass", 0.0)
        k = fl["stiffness"]
        c = 2 * fl["damping_ratio"] * math.sqrt(k * M)
        one = np.ones((1, 1))
        return M * one, c * one, k * one, np.ones(1), np.ones(1)
    from nanopos.flexure import analysis as FA

    yo = fl["operating_point"] if y_op is None else float(y_op)
    fm = FA.model(fl.mechanism, yo, thickness=fl.thickness)
    b, c = (v[0] for v in fm.siso(fl.input or None, fl.output or None))
    M, K = fm.lin.M[0], fm.lin.K[0]
    return M, fl["damping_beta"] * K, K, np.asarray(b, float), np.asarray(c, float)


def _physics(s: System, axes, mech) -> control.StateSpace:
    """State space of axes sharing one suspension ``mech`` = (M, D, K, Bm (n, k), Cm (k, n)).

    Inputs [u V x k, dF N x k, dV V x k], outputs [x m x k, i A x k, v m/s x k, V_a V x k] (V_a
    is 0 in current mode).  Each axis has its own amplifier and coil; the mechanics couple them.
    """
    M, D, K, Bm, Cm = mech
    n, k = M.shape[0], len(axes)
    Mi = np.linalg.inv(M)
    G, wa = s.electronics["amplifier_gain"], 2 * math.pi * s.electronics["amplifier_bandwidth"]
    ne = 2 if s.amplifier_mode == "voltage" else 1                # [Va, i] or [i] per axis
    N = ne * k + 2 * n
    A, B, C = np.zeros((N, N)), np.zeros((N, 3 * k)), np.zeros((4 * k, N))
    q, qd = slice(ne * k, ne * k + n), slice(ne * k + n, N)
    A[q, qd] = np.eye(n)
    A[qd, q] = -Mi @ K
    A[qd, qd] = -Mi @ D
    for j, a in enumerate(axes):
        kt, R, L = a.actuator["force_constant"], a.actuator["resistance"], a.actuator["inductance"]
        e0, ii = ne * j, ne * j + ne - 1
        A[e0, e0], B[e0, j] = -wa, wa * G
        if ne == 2:
            A[ii, e0], A[ii, ii], B[ii, 2 * k + j] = 1 / L, -R / L, 1 / L
            A[ii, qd] = -kt * Bm[:, j] / L          # back-EMF K_e v_act, v_act = b_j^T q'
            C[3 * k + j, e0] = 1.0
        A[qd, ii] = Mi @ Bm[:, j] * kt
        B[qd, k + j] = Mi @ Bm[:, j]
        C[j, q] = Cm[j]
        C[k + j, ii] = 1.0
        C[2 * k + j, qd] = Bm[:, j]
    return control.ss(A, B, C, np.zeros((4 * k, 3 * k)))


def _axis_physics(s: System, a, mech) -> control.StateSpace:
    """State space of one axis, inputs [u V, dF N, dV V], outputs [x m, i A, v m/s, V_a V]."""
    M, D, K, b, c = mech
    return _physics(s, [a], (M, D, K, b[:, None], c[None, :]))


def shared_mechanism(system=None, y_op=None) -> tuple | None:
    """(M, D, K, Bm, Cm) of all axes when they share one mechanism file, else None.

    Cross-axis coupling and parasitic motion then come from the mechanism: Bm (n, k) maps the
    k actuator forces [N], Cm (k, n) gives the k sensed positions [m].  ``y_op`` (k,) [m]: the
    operating point of each axis' output (default: each axis' ``operating_point``).

    Parameters
    ----------
    system : System, str or pathlib.Path, optional
        System description; default the bundled "single-axis".
    y_op : array_like, optional
        Operating point of each axis' output [m], shape (k,).

    Returns
    -------
    tuple or None
        (M [kg], D [N·s/m], K [N/m], Bm (n, k), Cm (k, n)), or None if the axes do not share
        one mechanism.

    Raises
    ------
    NanoposError
        If axes sharing a mechanism do not each name their input and output port.
    """
    s = _system(system)
    fls = [a.flexure for a in s.axes]
    if len(fls) < 2 or any(f.kind != "mechanism" for f in fls) or len({(f.mechanism, f.thickness) for f in fls}) > 1:
        return None
    from nanopos.flexure import analysis as FA

    ins, outs = [f.input for f in fls], [f.output for f in fls]
    if not all(ins) or not all(outs):
        raise NanoposError("axes sharing a mechanism must each name their input and output port")
    yo = np.array([f["operating_point"] for f in fls]) if y_op is None else np.asarray(y_op, float)
    cm = FA.compile_description(fls[0].mechanism if fls[0].thickness is None
                                else FA._lib.description(fls[0].mechanism, fls[0].thickness))
    fm = FA.linear_models(cm, yo[None, :], op_inputs=ins, op_outputs=outs)
    Bm = np.column_stack([fm.siso(i, outs[0])[0][0] for i in ins])
    Cm = np.vstack([fm.siso(ins[0], o)[1][0] for o in outs])
    M, K = fm.lin.M[0], fm.lin.K[0]
    return M, fls[0]["damping_beta"] * K, K, Bm, Cm


def physics_plant(system=None, axis: int | str = 0, y_op: float | None = None) -> control.StateSpace:
    """Linear plant of one axis composed from the physics: command [V] -> position [m].

    Parameters
    ----------
    system : System, str or pathlib.Path, optional
        System description (a loaded :class:`nanopos.system.System`, a bundled name or a TOML
        path); default the bundled "single-axis".
    axis : int or str
        Axis index or name.
    y_op : float, optional
        Operating point [m] of the mechanism; default the axis' ``operating_point``.

    Returns
    -------
    control.StateSpace
        Command [V] to position [m].
    """
    s = _system(system)
    a = s.axis(axis)
    full = _axis_physics(s, a, mechanics(s, axis, y_op))
    return control.ss(full.A, full.B[:, [0]], full.C[[0], :], np.zeros((1, 1)))


def axis_plant(system=None, axis: int | str = 0, source: str = "auto"):
    """The plant of one axis [m/V]: "identified", "physics" or "auto".

    "identified" is the system's model, "physics" the plant composed from the physics, and
    "auto" the identified plant where given, else the physics.

    Parameters
    ----------
    system : System, str or pathlib.Path, optional
        System description (a loaded :class:`nanopos.system.System`, a bundled name or a TOML
        path); default the bundled "single-axis".
    axis : int or str
        Axis index or name.
    source : {"auto", "physics", "identified"}
        Which plant.

    Returns
    -------
    control.StateSpace
        Command [V] to position [m].

    Raises
    ------
    NanoposError
        If ``source`` is not allowed, or "identified" is asked for an axis without a plant.
    """
    if source not in PLANT_SOURCES:
        raise NanoposError(f"plant source must be one of {', '.join(PLANT_SOURCES)}, got {source!r}")
    s = _system(system)
    ident = identified_plant(s, axis) if source != "physics" else None
    if source == "identified" and ident is None:
        raise NanoposError(f"system '{s.name}' axis {s.axis(axis).name} gives no identified plant "
                           "([axis.NAME.plant]); use source='physics'")
    return ident if ident is not None else physics_plant(s, axis)


def _with_auxiliary(s: System, a, P) -> control.StateSpace:
    """An identified plant P [V -> m] with the amplifier/coil states for the power checks.

    Voltage mode: V_a = G w_a/(s + w_a) u and i = V_a/(R + L s) (back-EMF ignored: used only
    for the limit checks); current mode: i = G w_a/(s + w_a) u.
    """
    P = control.ss(P)
    n = P.nstates
    R, L = a.actuator["resistance"], a.actuator["inductance"]
    G, wa = s.electronics["amplifier_gain"], 2 * math.pi * s.electronics["amplifier_bandwidth"]
    ne = 2 if s.amplifier_mode == "voltage" else 1
    A = np.zeros((n + ne, n + ne))
    B = np.zeros((n + ne, 3))
    C = np.zeros((4, n + ne))
    A[:n, :n], B[:n, 0], C[0, :n] = P.A, P.B[:, 0], P.C[0]
    A[n, n], B[n, 0] = -wa, wa * G
    if ne == 2:
        A[n + 1, n], A[n + 1, n + 1] = 1 / L, -R / L
        C[3, n] = 1.0
    C[1, n + ne - 1] = 1.0
    C[2, :n] = P.C[0] @ P.A
    return control.ss(A, B, C, np.zeros((4, 3)))


def plant_model(system=None, source: str = "auto") -> PlantModel:
    """The twin's plant for every axis of ``system`` (no cross-axis coupling between axes).

    Axes that share one mechanism file (physics source) are composed together, with the
    mechanism's coupling.

    Parameters
    ----------
    system : System, str or pathlib.Path, optional
        System description (a loaded :class:`nanopos.system.System`, a bundled name or a TOML
        path); default the bundled "single-axis".
    source : {"auto", "physics", "identified"}
        Which plant (see :func:`axis_plant`).

    Returns
    -------
    PlantModel
        All axes, inputs and outputs as in :class:`nanopos.plant.physical.PlantModel`.

    Raises
    ------
    NanoposError
        If ``source`` is not allowed or an axis lacks the requested plant.
    """
    s = _system(system)
    shared = shared_mechanism(s) if source == "physics" or (source == "auto" and all(
        a.plant is None for a in s.axes)) else None
    if shared is not None:
        return _plant_model(s, _physics(s, s.axes, shared), ["physics (shared mechanism)"] * s.n_axes)
    blocks, how = [], []
    for j, a in enumerate(s.axes):
        P = axis_plant(s, j, source)
        physics = source == "physics" or (source == "auto" and a.plant is None)
        blocks.append(_axis_physics(s, a, mechanics(s, j)) if physics else _with_auxiliary(s, a, P))
        how.append("physics" if physics else "identified")
    return _plant_model(s, _stack(blocks), how)


def _plant_model(s: System, sys: control.StateSpace, how: list[str]) -> PlantModel:
    kt = np.array([a.actuator["force_constant"] for a in s.axes])
    nch = len(s.axes)
    return PlantModel(sys=sys, nch=nch, drive=s.amplifier_mode, kt0=kt, kt_poly=np.zeros((nch, 1)),
                      fr_poly=np.zeros((nch, 1)),
                      coil_resistance=np.array([a.actuator["resistance"] for a in s.axes]),
                      coil_inductance=np.array([a.actuator["inductance"] for a in s.axes]), back_emf=kt,
                      description=f"{s.name}: " + ", ".join(f"{a.name} {h}" for a, h in zip(s.axes, how)),
                      info={"system": s.name, "plants": how})


def _stack(blocks) -> control.StateSpace:
    """Block-diagonal union with inputs grouped [u.., dF.., dV..] and outputs [x.., i.., v.., V_a..]."""
    k = len(blocks)
    ns = [b.nstates for b in blocks]
    N = sum(ns)
    A = np.zeros((N, N))
    B = np.zeros((N, 3 * k))
    C = np.zeros((4 * k, N))
    o = 0
    for j, blk in enumerate(blocks):
        sl = slice(o, o + ns[j])
        A[sl, sl] = blk.A
        for g in range(3):
            B[sl, g * k + j] = blk.B[:, g]
        for g in range(4):
            C[g * k + j, sl] = blk.C[g]
        o += ns[j]
    return control.ss(A, B, C, np.zeros((4 * k, 3 * k)))
