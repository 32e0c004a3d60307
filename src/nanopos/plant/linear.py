"""The thesis' identified linear models as python-control objects.

All functions return SI transfer functions by default (volt in, metre out for plants;
metre in, volt out for controllers).  Pass ``si=False`` to get them exactly as printed
(volt to micrometre, micrometre to volt).  The loop gain P*C is the same either way.

``form="ss"`` returns a state space built as a cascade of the printed factors.  Use it
for anything numerical beyond evaluating the frequency response (sampling at the loop
rate, simulation, closed-loop poles): the expanded 11th-order polynomial of Eq. (5.2)
is too ill-conditioned to convert or sample directly (``control.ss(xy_plant())``
sampled at 10 kHz is wrong by orders of magnitude near 400 Hz).
"""

from __future__ import annotations

import control

from nanopos.plant.compose import tf_spec
from nanopos.system import load_system


def _spec(system, default: str, part: str, axis: int = 0):
    s = load_system(default if system is None else system)
    a = s.axis(axis)
    entry = getattr(a, part)
    if entry is None:
        from nanopos.errors import NanoposError

        raise NanoposError(f"system '{s.name}' axis {a.name} has no {part}")
    return tf_spec(entry, f"axis.{a.name}.{part}")


def single_axis_plant(si: bool = True, form: str = "tf", system=None):
    """P(s), Eq. (3.1): servo amplifier command [V] -> stage position [m] (printed: [um]).

    ``system``: another single-axis system (default: the bundled thesis stage).

    Parameters
    ----------
    si : bool, optional
        True: SI units ([m/V]); False: as printed.
    form : str, optional
        ``'tf'`` (transfer function) or ``'ss'`` (cascade of the printed factors).
    system : nanopos.system.System or str or path-like, optional
        System to take it from; default the bundled single-axis stage (axis 0).

    Returns
    -------
    control.TransferFunction or control.StateSpace
        The plant [m/V] (printed: [um/V]).

    Raises
    ------
    NanoposError
        If ``form`` is not ``'tf'`` or ``'ss'``, the system cannot be loaded, or its first
        axis has no plant.
    """
    return _build(_spec(system, "single-axis", "plant"), si, form)


def single_axis_controller(si: bool = True, form: str = "tf", system=None):
    """C(s), Eq. (3.2): position error [m] -> amplifier command [V] (printed: per um).

    Parameters
    ----------
    si : bool, optional
        True: SI units ([V/m]); False: as printed.
    form : str, optional
        ``'tf'`` (transfer function) or ``'ss'`` (cascade of the printed factors).
    system : nanopos.system.System or str or path-like, optional
        System to take it from; default the bundled single-axis stage (axis 0).

    Returns
    -------
    control.TransferFunction or control.StateSpace
        The controller [V/m] (printed: V per um).

    Raises
    ------
    NanoposError
        If ``form`` is not ``'tf'`` or ``'ss'``, the system cannot be loaded, or its first
        axis has no controller.
    """
    return _build(_spec(system, "single-axis", "controller"), si, form)


def single_axis_feedforward(system=None) -> control.TransferFunction:
    """F(s), Eq. (3.4): dimensionless lead-lag command pre-filter.

    Parameters
    ----------
    system : nanopos.system.System or str or path-like, optional
        System to take it from; default the bundled single-axis stage (axis 0).

    Returns
    -------
    control.TransferFunction
        F(s) [-].

    Raises
    ------
    NanoposError
        If the system cannot be loaded or its first axis has no feedforward.
    """
    return _spec(system, "single-axis", "feedforward").as_tf(True)


def _build(spec, si: bool, form: str):
    if form == "tf":
        return spec.as_tf(si)
    if form == "ss":
        return spec.as_ss(si)
    from nanopos.errors import NanoposError

    raise NanoposError(f"form must be 'tf' or 'ss', got {form!r}")


def xy_plant(si: bool = True, form: str = "tf", system=None):
    """G_yy(s), Eq. (5.2): current-driver command [V] -> Y position [m] (printed: [um]).

    Parameters
    ----------
    si : bool, optional
        True: SI units ([m/V]); False: as printed.
    form : str, optional
        ``'tf'`` (transfer function) or ``'ss'`` (cascade of the printed factors).
    system : nanopos.system.System or str or path-like, optional
        System to take it from; default the bundled xy stage (axis 0).

    Returns
    -------
    control.TransferFunction or control.StateSpace
        The plant [m/V] (printed: [um/V]).

    Raises
    ------
    NanoposError
        If ``form`` is not ``'tf'`` or ``'ss'``, the system cannot be loaded, or its first
        axis has no plant.
    """
    return _build(_spec(system, "xy", "plant"), si, form)


def xy_controller(si: bool = True, form: str = "tf", system=None):
    """C_yy(s), Eq. (5.3): Y position error [m] -> driver command [V] (printed: per um).

    Parameters
    ----------
    si : bool, optional
        True: SI units ([V/m]); False: as printed.
    form : str, optional
        ``'tf'`` (transfer function) or ``'ss'`` (cascade of the printed factors).
    system : nanopos.system.System or str or path-like, optional
        System to take it from; default the bundled xy stage (axis 0).

    Returns
    -------
    control.TransferFunction or control.StateSpace
        The controller [V/m] (printed: V per um).

    Raises
    ------
    NanoposError
        If ``form`` is not ``'tf'`` or ``'ss'``, the system cannot be loaded, or its first
        axis has no controller.
    """
    return _build(_spec(system, "xy", "controller"), si, form)
