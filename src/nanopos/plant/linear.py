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

from nanopos import params


def single_axis_plant(si: bool = True, form: str = "tf"):
    """P(s), Eq. (3.1): servo amplifier command [V] -> stage position [m] (printed: [um])."""
    return _build(params.load("single_axis").tf("P"), si, form)


def single_axis_controller(si: bool = True, form: str = "tf"):
    """C(s), Eq. (3.2): position error [m] -> amplifier command [V] (printed: per um)."""
    return _build(params.load("single_axis").tf("C"), si, form)


def single_axis_feedforward() -> control.TransferFunction:
    """F(s), Eq. (3.4): dimensionless lead-lag command pre-filter."""
    return params.load("single_axis").tf("F").as_tf(True)


def _build(spec, si: bool, form: str):
    if form == "tf":
        return spec.as_tf(si)
    if form == "ss":
        return spec.as_ss(si)
    from nanopos.errors import NanoposError

    raise NanoposError(f"form must be 'tf' or 'ss', got {form!r}")


def xy_plant(si: bool = True, form: str = "tf"):
    """G_yy(s), Eq. (5.2): current-driver command [V] -> Y position [m] (printed: [um])."""
    return _build(params.load("xy").tf("Gyy"), si, form)


def xy_controller(si: bool = True, form: str = "tf"):
    """C_yy(s), Eq. (5.3): Y position error [m] -> driver command [V] (printed: per um)."""
    return _build(params.load("xy").tf("Cyy"), si, form)
