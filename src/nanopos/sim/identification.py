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


def open_loop_rig(system="single-axis", seed: int = 0, axis: int = -1):
    """(rig callable u[V] -> y[m], fs [Hz]): the twin driven open loop on one axis.

    ``system``: "single-axis" / "xy" (the thesis twins; XY drives and reads the Y axis) or any
    :class:`~nanopos.system.System` / system file (its :class:`~nanopos.sim.twin.StageTwin`;
    ``axis`` -1 = the last axis).  Each call resets the twin to rest first, so an experiment
    (and a rescaled rerun) is independent of the previous one.

    Parameters
    ----------
    system : str or System or path, default "single-axis"
        ``"single-axis"``, ``"xy"``, a :class:`~nanopos.system.System` or a system ``.toml`` file.
    seed : int, default 0
        Seed of the twin's noise streams.
    axis : int, default -1
        Axis driven and read (system twins; -1: the last axis).  The thesis XY twin always uses
        its Y axis.

    Returns
    -------
    rig : callable
        ``rig(u)``: amplifier command record [V], shape (N,) -> measured position [m], shape (N,).
    fs : float
        Sample rate of the twin [Hz].

    Raises
    ------
    NanoposError
        If ``system`` is an unknown name or ``axis`` is out of range.
    """
    from nanopos.sim.twin import StageTwin

    if isinstance(system, str) and system in TWIN_SYSTEMS:
        twin = SingleAxisTwin(seed=seed) if system == "single-axis" else XYTwin(seed=seed)
    elif isinstance(system, str) and not system.endswith(".toml"):
        raise NanoposError(f"unknown twin '{system}'; choose from {', '.join(TWIN_SYSTEMS)} or a system file")
    else:
        twin = StageTwin(system, seed)
    nch, j = twin.nch, (twin.nch - 1 if axis < 0 else axis)
    if not 0 <= j < nch:
        raise NanoposError(f"axis {axis} out of range: the twin has {nch} axes")

    def rig(u):
        twin.reset()
        if nch == 1:
            return np.asarray(twin.run_open_loop(u), dtype=float)
        U = np.zeros((np.asarray(u).size, nch))
        U[:, j] = u
        return np.asarray(twin.run_open_loop(U), dtype=float)[:, j]

    return rig, float(twin.fs)


def continuous_plant(P, what: str = "plant"):
    """A plant as a continuous transfer function, to be evaluated at s = 2πjf [m/V].

    A discrete plant (a ``domain = "z"`` entry, held by a ZOH) is mapped back exactly:
    [[A_c, B_c], [0, 0]] = logm([[A_d, B_d], [0, I]]) / T, the inverse of the ZOH discretisation.
    Evaluating the discrete transfer function at s = 2πjf instead (z = s) gave a flat, wrong
    magnitude and hence a wrong amplitude schedule.

    Parameters
    ----------
    P : control.LTI
        The plant, continuous or discrete (sample time T [s]).
    what : str
        Name used in messages.

    Returns
    -------
    control.TransferFunction
        The continuous plant.

    Raises
    ------
    NanoposError
        If a discrete plant has no real continuous equivalent (a pole on the negative real axis).
    """
    import control
    from scipy.linalg import logm

    if not P.isdtime(strict=True):
        return control.tf(P)
    ss = control.ss(P)
    n, m = ss.A.shape[0], ss.B.shape[1]
    M = np.block([[ss.A, ss.B], [np.zeros((m, n)), np.eye(m)]])
    Lm = logm(M) / float(P.dt)
    if np.max(np.abs(np.imag(Lm))) > 1e-9 * max(1.0, np.max(np.abs(Lm))):
        raise NanoposError(f"{what}: the discrete plant has no real continuous equivalent (a pole on the "
                           "negative real axis); give the plant in the s domain")
    Lm = np.real(Lm)
    return control.tf(control.ss(Lm[:n, :n], Lm[:n, n:], ss.C, ss.D))


def system_setup(system, axis: int = -1) -> dict:
    """Model structure for identifying a user system: orders of its composed plant, its prior and
    an input amplitude of 40 % of the DAC range [V].

    Parameters
    ----------
    system : System or str or path
        The system description (as :func:`nanopos.system.load_system` takes it).
    axis : int, default -1
        Axis index (-1: the last axis).

    Returns
    -------
    dict
        ``nb``, ``na``: numerator / denominator degrees of the axis plant; ``known``: None (no
        fixed factor); ``prior``: the composed plant, a :class:`control.TransferFunction`
        [m/V]; ``equation``: a description; ``u_max``: 0.4 x the DAC range [V].
    """
    import control

    from nanopos.plant import compose
    from nanopos.system import load_system

    s = load_system(system)
    j = s.n_axes - 1 if axis < 0 else axis
    P = continuous_plant(compose.axis_plant(s, j), f"{s.name} axis {s.axes[j].name} plant")
    nb = int(np.trim_zeros(np.asarray(P.num[0][0], float), "f").size - 1)
    na = int(np.asarray(P.den[0][0], float).size - 1)
    return {"nb": nb, "na": na, "known": None, "prior": P, "equation": f"{s.name} axis {s.axes[j].name} plant",
            "u_max": 0.4 * s.electronics["dac_range"]}


def identify_on_twin(system: str = "single-axis", seed: int = 0, design: ChirpDesign | None = None,
                     method: str = "sk", nb: int | None = None, na: int | None = None,
                     progress: Progress | None = None, delay_s: float | str = "estimate") -> IdentificationResult:
    """Chirp identification of the twin with the thesis' model structure (see :func:`twin_setup`).

    The default design is :class:`ChirpDesign` with the system's actuator range ``u_max``.

    Parameters
    ----------
    system : {"single-axis", "xy"}
        The thesis twin (XY: its Y axis).
    seed : int, default 0
        Seed of the twin's noise streams.
    design : ChirpDesign, optional
        Experiment design; default ``ChirpDesign(u_max=...)`` with the twin's ``u_max`` [V]
        (4 V single-axis, 2 V XY).
    method : {"sk", "aaa", "best"}
        Fitter (see :func:`~nanopos.identify.experiment.chirp_identification`).
    nb, na : int, optional
        Numerator / denominator degree of the model; default the thesis structure's.
    progress : callable, optional
        ``progress(message, fraction)`` is called as the run advances.
    delay_s : float or "estimate"
        Fixed delay [s], or ``"estimate"`` (default) to search it.

    Returns
    -------
    IdentificationResult
        The records, estimate, fit and its report.

    Raises
    ------
    NanoposError
        If ``system`` is not a thesis twin, or the identification fails (see
        :func:`~nanopos.identify.experiment.chirp_identification`).
    """
    setup = twin_setup(system)
    design = design or ChirpDesign(u_max=setup["u_max"])
    rig, fs = open_loop_rig(system, seed)
    prior = setup["prior"]

    def prior_gain(f_hz):
        return np.abs(prior(2j * np.pi * np.asarray(f_hz)))

    return chirp_identification(rig, fs, nb if nb is not None else setup["nb"],
                                na if na is not None else setup["na"], design, prior_gain, setup["known"],
                                delay_s, method, progress=progress)


def identify_on_twin_closed_loop(system: str = "single-axis", seed: int = 0, n_periods: int = 10,
                                 progress: Progress | None = None, **kw) -> IdentificationResult:
    """:func:`closed_loop_identification` on the twin under its thesis controller (Eq. 3.2 / 5.3).

    Parameters
    ----------
    system : {"single-axis", "xy"}
        The thesis twin (XY: the reference and the identified path are on its Y axis).
    seed : int, default 0
        Seed of the twin's noise streams.
    n_periods : int, default 10
        Number of averaged multisine periods.
    progress : callable, optional
        ``progress(message, fraction)`` is called as the run advances.
    **kw
        Further arguments of :func:`~nanopos.identify.experiment.closed_loop_identification`
        (``f_min``, ``f_max`` [Hz], ``bound_m`` [m], ``u_max`` [V], default the twin's, ...).

    Returns
    -------
    IdentificationResult
        The records, the three-point estimate, the fit and its report.

    Raises
    ------
    NanoposError
        If ``system`` is not a thesis twin.
    """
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
