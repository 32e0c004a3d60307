"""The thesis' ILC experiments (§3.5, §5.3-5.4) on the digital twin.

The rig-agnostic parts (laws, references, :func:`~nanopos.control.ilc.experiments.run_experiment`,
the K_t(x) feedforward) live in :mod:`nanopos.control.ilc.experiments`; this module builds the
rigs: ``"twin"`` (:class:`~nanopos.sim.SingleAxisTwin` / :class:`~nanopos.sim.XYTwin`, with
nonlinearities and noise) or ``"linear"`` (:func:`nanopos.control.ilc.experiments.linear_rig`,
the sampled P, C, F loop with encoder jitter).  ``loop_gain_factor`` scales the feedback
controller (1 = the printed Eqs. (3.2)/(5.3)); see docs/thesis-notes.md (Iterative learning control section).
The twin rigs get a ``rest()`` (:func:`rest_twin`) for the ``reset`` trial mode.
"""

from __future__ import annotations

import numpy as np

from nanopos.control.ilc.experiments import linear_rig
from nanopos.errors import require
from nanopos.sim.twin import SingleAxisTwin, XYTwin

BACKENDS = ("twin", "linear")


def _thesis_name(system: str) -> str:
    """'single_axis' for 'single-axis'/'single_axis', 'xy' for 'xy' (the thesis stages)."""
    name = str(system).replace("-", "_")
    require(name in ("single_axis", "xy"), f"system must be single-axis or xy, got '{system}'")
    return name


def rest_twin(twin) -> None:
    """Bring a twin to rest between ILC trials, with its noise streams and clock going on.

    :meth:`~nanopos.sim.twin.SingleAxisTwin.reset` also restarts the noise from the seed, which
    would repeat the same noise in every trial of the ``reset`` trial mode; this keeps the noise
    generator and the sample counter of the state before the reset.
    """
    before = twin.get_state()
    twin.reset()
    state = twin.get_state()
    for key in ("rng_words", "rng_extra", "k"):
        state[key] = before[key]
    twin.set_state(state)


def with_rest(twin):
    """``twin`` with a ``rest()`` method (:func:`rest_twin`) for the ``reset`` trial mode of IlcRun."""
    twin.rest = lambda: rest_twin(twin)
    return twin


def twin_rig(system: str = "single-axis", seed: int = 0, loop_gain_factor: float = 1.0, on_limit: str = "ignore"):
    """The twin as an ILC rig: F(s) on (single axis), controller x ``loop_gain_factor``.

    ``on_limit`` is passed to the twin: "ignore" (default, for the analysis runs of the report),
    "raise" (stop at the first iteration that exceeds the actuator/driver/DAC limits) or "warn".

    Parameters
    ----------
    system : str, default "single-axis"
        ``"single-axis"`` or ``"xy"`` (``"single_axis"`` accepted).
    seed : int, default 0
        Seed of the twin's noise streams.
    loop_gain_factor : float, default 1.0
        Factor on the feedback controller (1: the printed Eq. (3.2) / (5.3)).
    on_limit : {"ignore", "raise", "warn"}
        Passed to the twin (see above).

    Returns
    -------
    SingleAxisTwin or XYTwin
        The twin, with a ``rest()`` method (:func:`with_rest`).

    Raises
    ------
    NanoposError
        If ``system`` is not a thesis stage.
    """
    system = _thesis_name(system)
    if system == "single_axis":
        from nanopos.plant.linear import single_axis_controller

        return with_rest(SingleAxisTwin(seed=seed, feedforward=True, on_limit=on_limit,
                                        controller=loop_gain_factor * single_axis_controller()))
    from nanopos.plant.linear import xy_controller

    return with_rest(XYTwin(seed=seed, on_limit=on_limit, controller=loop_gain_factor * xy_controller()))


def system_rig(system, backend: str = "twin", seed: int = 0, loop_gain_factor: float = 1.0,
               on_limit: str = "ignore", plant: str = "auto"):
    """A rig for any :class:`~nanopos.system.System`: its :class:`~nanopos.sim.twin.StageTwin`
    (``backend="twin"``) or the sampled linear loops of its axes (``"linear"``, sensor noise of the
    system), feedback controllers scaled by ``loop_gain_factor``.

    Parameters
    ----------
    system : System or str or path
        The system description (as :func:`nanopos.system.load_system` takes it).
    backend : {"twin", "linear"}
        The twin (default) or the sampled linear loops.
    seed : int, default 0
        Seed of the noise streams (linear: axis j uses ``seed + j``).
    loop_gain_factor : float, default 1.0
        Factor on every axis' feedback controller.
    on_limit : {"ignore", "raise", "warn"}
        Passed to the twin (``backend="twin"`` only; the linear loops always limit the stage to
        the system's stroke).
    plant : {"auto", "physics", "identified"}
        Which plant the system's axes use (see :func:`nanopos.plant.compose.plant_model`).

    Returns
    -------
    StageTwin or LinearLoopRig or MultiAxisRig
        The twin (with a ``rest()`` method), or one linear loop per axis (several axes: a
        :class:`~nanopos.control.ilc.rig.MultiAxisRig`).

    Raises
    ------
    NanoposError
        If ``backend`` is unknown or the system is invalid.
    """
    from nanopos.control.ilc import rig as R
    from nanopos.plant import compose
    from nanopos.sim.twin import StageTwin
    from nanopos.system import load_system

    require(backend in BACKENDS, f"backend must be twin or linear, got '{backend}'")
    s = load_system(system)
    if backend == "twin":
        ctrls = [loop_gain_factor * compose.controller(s, j) for j in range(s.n_axes)]
        return with_rest(StageTwin(s, seed, plant=plant, on_limit=on_limit, controller=ctrls))
    noise = s.electronics["sensor_noise_rms"]
    rigs = []
    for j in range(s.n_axes):
        T, S, F = R.system_loop(s, j, loop_gain_factor, plant=plant)
        rigs.append(R.LinearLoopRig(T, S, F, noise, s.electronics["sensor_quantization"], seed + j, s.rate_hz,
                                    s.limits["stroke"]))
    return rigs[0] if len(rigs) == 1 else R.MultiAxisRig(rigs)


def make_rig(system: str = "single-axis", backend: str = "twin", seed: int = 0, loop_gain_factor: float = 1.0,
             on_limit: str = "ignore"):
    """A rig for :class:`~nanopos.control.ilc.runner.IlcRun`: ``system`` single-axis | xy, ``backend`` twin | linear.

    Parameters
    ----------
    system : str, default "single-axis"
        ``"single-axis"`` or ``"xy"`` (``"single_axis"`` accepted).
    backend : {"twin", "linear"}
        :func:`twin_rig` (default) or :func:`nanopos.control.ilc.experiments.linear_rig`.
    seed : int, default 0
        Seed of the noise streams.
    loop_gain_factor : float, default 1.0
        Factor on the feedback controller (1: the printed Eq. (3.2) / (5.3)).
    on_limit : {"ignore", "raise", "warn"}
        Passed to the rig (linear: ``"raise"`` limits the stage to the system's stroke).

    Returns
    -------
    SingleAxisTwin or XYTwin or LinearLoopRig or MultiAxisRig
        The rig.

    Raises
    ------
    NanoposError
        If ``system`` is not a thesis stage or ``backend`` is unknown.
    """
    system = _thesis_name(system)
    require(backend in BACKENDS, f"backend must be twin or linear, got '{backend}'")
    if backend == "twin":
        return twin_rig(system, seed, loop_gain_factor, on_limit)
    return linear_rig(system, seed, loop_gain_factor, on_limit)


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
