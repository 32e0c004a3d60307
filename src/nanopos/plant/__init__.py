"""Plant models: the thesis' identified linear plants and (elsewhere) physical plants."""

from nanopos.plant.linear import (
    single_axis_controller,
    single_axis_feedforward,
    single_axis_plant,
    xy_controller,
    xy_plant,
)

__all__ = ["single_axis_plant", "single_axis_controller", "single_axis_feedforward", "xy_plant", "xy_controller"]
