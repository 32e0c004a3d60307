"""The thesis' ILC experiments (§3.5, §5.3-5.4) on the digital twin.

The rig-agnostic parts (laws, references, :func:`~nanopos.control.ilc.experiments.run_experiment`,
the K_t(x) feedforward) live in :mod:`nanopos.control.ilc.experiments`; this module builds the
rigs: ``"twin"`` (:class:`~nanopos.sim.SingleAxisTwin` / :class:`~nanopos.sim.XYTwin`, with
nonlinearities and noise) or ``"linear"`` (:func:`nanopos.control.ilc.experiments.linear_rig`,
the sampled P, C, F loop with encoder jitter).  ``loop_gain_factor`` scales the feedback
controller (1 = the printed Eqs. (3.2)/(5.3)); see docs/thesis-notes.md (Iterative learning control section).
"""

from __future__ import annotations

import numpy as np

from nanopos.control.ilc.experiments import linear_rig
from nanopos.errors import require
from nanopos.sim.twin import SingleAxisTwin, XYTwin

BACKENDS = ("twin", "linear")


def twin_rig(system: str = "single_axis", seed: int = 0, loop_gain_factor: float = 1.0, on_limit: str = "ignore"):
    """The twin as an ILC rig: F(s) on (single axis), controller x ``loop_gain_factor``.

    ``on_limit`` is passed to the twin: "ignore" (default, for the analysis runs of the report),
    "raise" (stop at the first iteration that exceeds the actuator/driver/DAC limits) or "warn".
    """
    require(system in ("single_axis", "xy"), f"system must be single_axis or xy, got '{system}'")
    if system == "single_axis":
        from nanopos.plant.linear import single_axis_controller

        return SingleAxisTwin(seed=seed, feedforward=True, on_limit=on_limit,
                              controller=loop_gain_factor * single_axis_controller())
    from nanopos.plant.linear import xy_controller

    return XYTwin(seed=seed, on_limit=on_limit, controller=loop_gain_factor * xy_controller())


def make_rig(system: str = "single_axis", backend: str = "twin", seed: int = 0, loop_gain_factor: float = 1.0,
             on_limit: str = "ignore"):
    """A rig for :class:`~nanopos.control.ilc.runner.IlcRun`: ``system`` single_axis | xy, ``backend`` twin | linear."""
    require(system in ("single_axis", "xy"), f"system must be single_axis or xy, got '{system}'")
    require(backend in BACKENDS, f"backend must be twin or linear, got '{backend}'")
    if backend == "twin":
        return twin_rig(system, seed, loop_gain_factor, on_limit)
    return linear_rig(system, seed, loop_gain_factor)


def twin_kt_ratio(rig):
    """ρ(x) = K_t(x)/K_t0 of the twin's physical plant (channel 0)."""
    coeffs = np.asarray(rig.plant.kt_poly[0], float)

    def rho(x):
        x = np.asarray(x, float)
        out = np.ones_like(x)
        xn = np.ones_like(x)
        for c in coeffs:
            xn = xn * x
            out = out + c * xn
        return out
    return rho
