"""nanopos: models, design tools, controllers and a digital twin for flexure-based,
large-range nanopositioning systems (after the thesis "Dynamics and Control of
Flexure-based Large Range Nanopositioning Systems").

SI units are used everywhere inside the package; conversions happen only at the edges
(CLI, plots, report).  See docs/architecture.md for the module map.

The main entry points are importable from the package itself; each is imported on first use
(module ``__getattr__``), so ``import nanopos`` stays cheap:

>>> import nanopos
>>> s = nanopos.load_system("single-axis")                     # a System (nanopos.system)
>>> L = nanopos.single_axis_plant() * nanopos.single_axis_controller()
>>> m = nanopos.loop_margins(L)                                 # margins of Eqs. (3.1)-(3.2)

The names and the modules that define them are in ``_ENTRY_POINTS`` below (and on the API
reference's front page, docs/api/nanopos.md).
"""

__version__ = "0.1.0"

# name -> module that defines it (imported on first attribute access)
_ENTRY_POINTS = {
    # system descriptions
    "load_system": "nanopos.system.loader",
    "System": "nanopos.system.schema",
    # plants and controllers
    "physics_plant": "nanopos.plant.compose",
    "plant_model": "nanopos.plant.compose",
    "controller": "nanopos.plant.compose",
    "feedforward": "nanopos.plant.compose",
    "single_axis_plant": "nanopos.plant.linear",
    "single_axis_controller": "nanopos.plant.linear",
    "single_axis_feedforward": "nanopos.plant.linear",
    "xy_plant": "nanopos.plant.linear",
    "xy_controller": "nanopos.plant.linear",
    # digital twin and experiments
    "StageTwin": "nanopos.sim.twin",
    "SingleAxisTwin": "nanopos.sim.twin",
    "XYTwin": "nanopos.sim.twin",
    "SimRecord": "nanopos.sim.twin",
    "Hold": "nanopos.sim.experiments",
    "Step": "nanopos.sim.experiments",
    "Sine": "nanopos.sim.experiments",
    "Circle": "nanopos.sim.experiments",
    "Chirp": "nanopos.sim.experiments",
    # loop analysis
    "loop_margins": "nanopos.control.analysis",
    "sampled_loop": "nanopos.control.analysis",
    "peak_sensitivity": "nanopos.control.analysis",
    "is_closed_loop_stable": "nanopos.control.analysis",
    # iterative learning control
    "IlcRun": "nanopos.control.ilc.runner",
    "read_log": "nanopos.control.ilc.runner",
    "ClassicalIlc": "nanopos.control.ilc.update",
    "zpetc": "nanopos.control.ilc.filters",
    "phase_lead": "nanopos.control.ilc.filters",
    "butterworth_q": "nanopos.control.ilc.filters",
    "convergence_criterion": "nanopos.control.ilc.analysis",
    "system_loop": "nanopos.control.ilc.rig",
    "LinearLoopRig": "nanopos.control.ilc.rig",
    # identification
    "read_recording": "nanopos.identify.io",
    "read_model_toml": "nanopos.identify.io",
    "periodic_estimate": "nanopos.identify.frf",
    "h1_estimate": "nanopos.identify.frf",
    "fit_tf": "nanopos.identify.fit",
    # C99 export
    "export_c": "nanopos.export.api",
}

__all__ = ["__version__", *_ENTRY_POINTS]

TYPE_CHECKING = False  # not typing.TYPE_CHECKING: importing typing would double the import time
if TYPE_CHECKING:  # for type checkers and the API reference; at run time __getattr__ imports them
    from nanopos.control.analysis import is_closed_loop_stable, loop_margins, peak_sensitivity, sampled_loop
    from nanopos.control.ilc.analysis import convergence_criterion
    from nanopos.control.ilc.filters import butterworth_q, phase_lead, zpetc
    from nanopos.control.ilc.rig import LinearLoopRig, system_loop
    from nanopos.control.ilc.runner import IlcRun, read_log
    from nanopos.control.ilc.update import ClassicalIlc
    from nanopos.export.api import export_c
    from nanopos.identify.fit import fit_tf
    from nanopos.identify.frf import h1_estimate, periodic_estimate
    from nanopos.identify.io import read_model_toml, read_recording
    from nanopos.plant.compose import controller, feedforward, physics_plant, plant_model
    from nanopos.plant.linear import (single_axis_controller, single_axis_feedforward, single_axis_plant,
                                      xy_controller, xy_plant)
    from nanopos.sim.experiments import Chirp, Circle, Hold, Sine, Step
    from nanopos.sim.twin import SimRecord, SingleAxisTwin, StageTwin, XYTwin
    from nanopos.system.loader import load_system
    from nanopos.system.schema import System


def __getattr__(name: str):
    module = _ENTRY_POINTS.get(name)
    if module is None:
        raise AttributeError(f"module 'nanopos' has no attribute {name!r}")
    import importlib

    value = getattr(importlib.import_module(module), name)
    globals()[name] = value            # later look-ups skip __getattr__
    return value


def __dir__():
    return sorted(set(globals()) | set(_ENTRY_POINTS))
