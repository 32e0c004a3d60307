"""The thesis' identified linear models as python-control objects.

All functions return SI transfer functions by default (volt in, metre out for plants;
metre in, volt out for controllers).  Pass ``si=False`` to get them exactly as printed
(volt to micrometre, micrometre to volt).  The loop gain P*C is the same either way.
"""

from __future__ import annotations

import control

from nanopos import params


def single_axis_plant(si: bool = True) -> control.TransferFunction:
    """P(s), Eq. (3.1): servo amplifier command [V] -> stage position [m] (printed: [um])."""
    return params.load("single_axis").tf("P").as_tf(si)


def single_axis_controller(si: bool = True) -> control.TransferFunction:
    """C(s), Eq. (3.2): position error [m] -> amplifier command [V] (printed: per um)."""
    return params.load("single_axis").tf("C").as_tf(si)


def single_axis_feedforward() -> control.TransferFunction:
    """F(s), Eq. (3.4): dimensionless lead-lag command pre-filter."""
    return params.load("single_axis").tf("F").as_tf(True)


def xy_plant(si: bool = True) -> control.TransferFunction:
    """G_yy(s), Eq. (5.2): current-driver command [V] -> Y position [m] (printed: [um])."""
    return params.load("xy").tf("Gyy").as_tf(si)


def xy_controller(si: bool = True) -> control.TransferFunction:
    """C_yy(s), Eq. (5.3): Y position error [m] -> driver command [V] (printed: per um)."""
    return params.load("xy").tf("Cyy").as_tf(si)
