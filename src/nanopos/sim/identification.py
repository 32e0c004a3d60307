"""Identification experiments on the digital twin (§3.2.1 Fig. 3.1, §5.2 Fig. 5.3).

The rig-agnostic workflow (:func:`~nanopos.identify.experiment.chirp_identification`,
:func:`~nanopos.identify.experiment.closed_loop_identification`) and the thesis' model
structure (:func:`~nanopos.identify.experiment.twin_setup`: Eq. (3.1) 2/5; Eq. (5.2) 9/11
with the fixed (s - 7500)/(s + 7500) pair) live in :mod:`nanopos.identify.experiment`;
this module runs them on :class:`~nanopos.sim.SingleAxisTwin` and the Y axis of
:class:`~nanopos.sim.XYTwin`.
"""

from __future__ import annotations

import numpy as np

from nanopos.errors import NanoposError
from nanopos.identify.experiment import (TWIN_SYSTEMS, ChirpDesign, IdentificationResult, Progress,
                                         chirp_identification, closed_loop_identification, twin_setup)
from nanopos.sim.twin import SingleAxisTwin, XYTwin


def twin_rig(system: str, seed: int = 0):
    """(rig callable u[V] -> y[m], fs [Hz]) for the twin; XY drives and reads the Y axis.

    Each call resets the twin to rest first, so an experiment (and a rescaled rerun) is
    independent of the previous one.
    """
    if system not in TWIN_SYSTEMS:
        raise NanoposError(f"unknown twin '{system}'; choose from {', '.join(TWIN_SYSTEMS)}")
    if system == "single-axis":
        twin = SingleAxisTwin(seed=seed)

        def rig(u):
            twin.reset()
            return np.asarray(twin.run_open_loop(u), dtype=float)

        return rig, float(twin.fs)
    twin = XYTwin(seed=seed)

    def rig(u):
        twin.reset()
        U = np.column_stack([np.zeros_like(u), u])
        Y = np.asarray(twin.run_open_loop(U), dtype=float)
        return Y[:, 1]

    return rig, float(twin.fs)


def identify_on_twin(system: str = "single-axis", seed: int = 0, design: ChirpDesign | None = None,
                     method: str = "sk", nb: int | None = None, na: int | None = None,
                     progress: Progress | None = None, delay_s: float | str = "estimate") -> IdentificationResult:
    """Chirp identification of the twin with the thesis' model structure (see :func:`twin_setup`).

    The default design is :class:`ChirpDesign` with the system's actuator range ``u_max``.
    """
    setup = twin_setup(system)
    design = design or ChirpDesign(u_max=setup["u_max"])
    rig, fs = twin_rig(system, seed)
    prior = setup["prior"]

    def prior_gain(f_hz):
        return np.abs(prior(2j * np.pi * np.asarray(f_hz)))

    return chirp_identification(rig, fs, nb if nb is not None else setup["nb"],
                                na if na is not None else setup["na"], design, prior_gain, setup["known"],
                                delay_s, method, progress=progress)


def identify_on_twin_closed_loop(system: str = "single-axis", seed: int = 0, n_periods: int = 10,
                                 progress: Progress | None = None, **kw) -> IdentificationResult:
    """:func:`closed_loop_identification` on the twin under its thesis controller (Eq. 3.2 / 5.3)."""
    from nanopos.plant import linear

    setup = twin_setup(system)
    if system == "single-axis":
        twin = SingleAxisTwin(seed=seed)
        C = linear.single_axis_controller()

        def run(r):
            rec = twin.run_closed_loop(r)
            return rec.u, rec.y
    else:
        twin = XYTwin(seed=seed)
        C = linear.xy_controller()

        def run(r):
            rec = twin.run_closed_loop(np.column_stack([np.zeros_like(r), r]))
            return np.asarray(rec.u)[:, 1], np.asarray(rec.y)[:, 1]

    kw.setdefault("u_max", setup["u_max"])
    return closed_loop_identification(run, float(twin.fs), setup["nb"], setup["na"], setup["prior"], C,
                                      n_periods=n_periods, known=setup["known"], progress=progress, **kw)


def twin_plant_tf(system: str):
    """Position transfer function [m/V] of the twin's own plant (single-axis, or the Y axis of XY)."""
    if system not in TWIN_SYSTEMS:
        raise NanoposError(f"unknown twin '{system}'; choose from {', '.join(TWIN_SYSTEMS)}")
    if system == "single-axis":
        return SingleAxisTwin(seed=0).plant.position_tf(channel=0)
    return XYTwin(seed=0).plant.position_tf(channel=1)
