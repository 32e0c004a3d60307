"""ILC laws beyond the thesis: gradient, model-free, norm-optimal and ZPETC under model error; contours with sharp turns.

Two figures, computed (nothing fitted or tuned to a thesis number) and not catalogued claims (the
thesis prints no number for them): the numbers go into the captions and ``ctx.extra["ilc_laws"]``.

* ``ilc_laws_model_error`` (ch3): RMS error vs iteration on the single-axis loop
  (:class:`~nanopos.control.ilc.rig.LinearLoopRig` and the full :class:`~nanopos.sim.SingleAxisTwin`),
  loop gain reconciled to the 240 Hz crossover, trials reset to rest (``trial_mode="reset"``), for
  gradient ILC (β = 1), norm-optimal ILC (rate weight 0.1), ZPETC ILC (gain 0.8) - each with a learning
  model that is exact, has a ±30 % gain error (T_m = k·T) or the plant's first mode (the 29 Hz pair of
  Eq. 3.1) at 0.9x / 1.1x (DC gain kept, loop closed again) - and model-free ILC (no model; adjoint and
  line-search trials on the rig).  The reference starts and ends at rest: x = A(1 - cos 2πft)/2,
  4 mm stroke at 2 Hz (a sine started from rest would put the start-up transient in every trial).
* ``ilc_contours_sharp_turns`` (ch5): contour error (signed distance to the nearest point of the
  path, :func:`nanopos.sim.metrics.path_contour_error`) vs iteration on ``XYTwin(fidelity="full")``
  for a rounded-corner square and a figure-eight, per-axis ZPETC ILC, CCILC (§5.5) and per-axis
  constrained ILC (:func:`constrained_xy_law`), two settle periods before each recorded lap (the XY
  loop settles in about 1.1 s).
"""

from __future__ import annotations

import warnings

import control
import numpy as np

from nanopos.control.ilc import experiments as X
from nanopos.control.ilc import filters as F
from nanopos.control.ilc import gradient as GR
from nanopos.control.ilc import rig as R
from nanopos.control.ilc import update as U
from nanopos.control.ilc import waveforms as W
from nanopos.control.ilc.runner import IlcRun

CHAPTERS = ("ch3", "ch5")
ORDER = 66
FS = 10_000.0
ITERATIONS = 20
CONTOUR_ITERATIONS = 12
MODEL_ERRORS = {"exact": (1.0, 1.0), "gain x0.7": (0.7, 1.0), "gain x1.3": (1.3, 1.0),
                "mode x0.9": (1.0, 0.9), "mode x1.1": (1.0, 1.1)}
CONTOUR = {"side_m": 2e-3, "corner_radius_m": 0.2e-3, "speed_m_per_s": 20e-3}


def shifted_first_mode(P, factor: float):
    """P(s) with its lowest complex pole pair moved to ``factor`` x its natural frequency (damping and DC gain kept).

    Parameters
    ----------
    P : control.LTI
        Continuous plant [m/V].
    factor : float
        Ratio of the new to the old natural frequency of the first mode.

    Returns
    -------
    control.StateSpace
        P(s) times the factor that cancels the pair and puts it at ``factor`` x its frequency.
    """
    p = np.asarray(control.poles(P))
    pair = p[p.imag > 1e-9]
    q = pair[np.argmin(np.abs(pair))]
    w, z, f2 = abs(q), -q.real / abs(q), factor * factor
    H = control.tf([f2, 2 * z * w * f2, w * w * f2], [1.0, 2 * z * factor * w, (factor * w) ** 2])
    return control.ss(P) * control.ss(H)


def model_loops(loop_gain_factor: float) -> dict:
    """The learning models T_m(z) of the single axis for :data:`MODEL_ERRORS`."""
    from nanopos.plant import compose
    from nanopos.system import load_system

    s = load_system("single-axis")
    P, C = compose.identified_plant(s, 0), compose.controller(s, 0, form="ss")
    out = {}
    for name, (gain, mode) in MODEL_ERRORS.items():
        Pm = P if mode == 1.0 else shifted_first_mode(P, mode)
        T, _ = R.closed_loop(Pm, C, FS, "tustin", loop_gain_factor, int(s.loop["delay_samples"]))
        out[name] = T if gain == 1.0 else gain * T
    return out


def rest_to_rest(stroke: float = 4e-3, frequency_hz: float = 2.0) -> np.ndarray:
    """One trial [m]: x = stroke·(1 - cos 2πft)/2, starting and ending at rest.

    Parameters
    ----------
    stroke : float
        Peak-to-peak displacement in m (default 4 mm).
    frequency_hz : float
        Frequency f in Hz (default 2); the trial is one period at the loop rate ``FS``.

    Returns
    -------
    ndarray, shape (N,)
        The reference in m.
    """
    t = np.arange(W.samples_per_period(frequency_hz, FS)) / FS
    return 0.5 * stroke * (1 - np.cos(2 * np.pi * frequency_hz * t))


def _run(rig, law, ref, iterations, **kw):
    run = IlcRun(rig, law, ref, iterations, diverge_after=None, keep_history=kw.pop("keep", False), **kw)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = run.run()
    return res, run.extra_trials


def model_error_study(iterations: int = ITERATIONS) -> dict:
    """RMS error [m] per iteration for every law, model error and rig (module docstring)."""
    from nanopos.sim.ilc_experiments import make_rig

    kfc = X.reconciling_loop_gain_factor()
    T, S, Fp = R.single_axis_loop(FS, kfc)
    models = model_loops(kfc)
    Q = F.butterworth_q(4, 1000.0, FS)
    ref = rest_to_rest()
    rigs = {"linear": lambda: R.LinearLoopRig(T, S, Fp, noise_rms=4e-9, fs=FS),
            "twin": lambda: make_rig("single_axis", "twin", 0, kfc)}
    out = {"loop_gain_factor": kfc, "rigs": {}, "criteria": {}}
    for name, Tm in models.items():
        g = GR.GradientIlc(Tm, FS, 1.0, Q)
        out["criteria"][name] = {"gradient_beta_on_true_loop": g.criterion(T)}
    for rig_name, make in rigs.items():
        runs = {}
        for name, Tm in models.items():
            laws = {"gradient": GR.GradientIlc(Tm, FS, 1.0, Q), "norm-optimal": U.NormOptimalIlc(Tm, FS, 0.0, 0.1),
                    "zpetc": U.ClassicalIlc(F.zpetc(Tm, 0.8), Q)}
            for law_name, law in laws.items():
                res, _ = _run(make(), law, ref, iterations, trial_mode="reset")
                runs[f"{law_name} | {name}"] = res.rms_error.tolist()
        res, extra = _run(make(), GR.ModelFreeIlc(FS, None, Q), ref, iterations, trial_mode="reset")
        runs["model-free"] = res.rms_error.tolist()
        out["rigs"][rig_name] = {"runs": runs, "model_free_extra_trials": extra}
    return out


def contour_references() -> dict:
    c = CONTOUR
    return {"rounded square": W.rounded_square(c["side_m"], c["corner_radius_m"], c["speed_m_per_s"], FS),
            "figure-eight": W.figure_eight(c["side_m"], c["corner_radius_m"], c["speed_m_per_s"], FS)}


def constrained_xy_law(ref: np.ndarray):
    """Per-axis constrained norm-optimal ILC with the xy system's limits (periodic QP per axis)."""
    from nanopos.control.ilc import constrained as CI

    paths, lim = CI.system_paths("xy"), CI.constraints_from_system("xy")
    return U.PerAxisIlc([CI.ConstrainedIlc(paths, lim, reference=ref[:, k]) for k in range(ref.shape[1])])


def contour_study(iterations: int = CONTOUR_ITERATIONS) -> dict:
    """RMS contour error [m] per iteration on the XY twin, per-axis ILC and CCILC, both contours."""
    from nanopos.sim import metrics as M
    from nanopos.sim.ilc_experiments import with_rest
    from nanopos.sim.twin import XYTwin

    out = {}
    for path_name, ref in contour_references().items():
        for law_name, law in (("per-axis ZPETC", X.xy_law()), ("CCILC", X.xy_law(contour_gain=1.0, reference=ref)),
                              ("constrained", constrained_xy_law(ref))):
            rig = with_rest(XYTwin(seed=0, fidelity="full", on_limit="ignore"))
            res, _ = _run(rig, law, ref, iterations, warmup_iterations=2, trial_mode="settle", settle_periods=2,
                          keep=True)
            ce = [float(np.sqrt(np.mean(M.path_contour_error(ref - e, ref) ** 2))) for e in res.errors]
            out[f"{path_name} | {law_name}"] = {"contour_rms": ce, "tracking_rms": res.rms_error.tolist(),
                                                "samples": int(ref.shape[0])}
    return out


def _laws_figure(st: dict):
    from matplotlib.figure import Figure

    fig = Figure(figsize=(11, 7.5))
    axes = fig.subplots(2, 2, sharey=True)
    colors = {"gradient": "C0", "norm-optimal": "C1", "zpetc": "C2"}
    styles = {"exact": "-", "gain x0.7": "--", "gain x1.3": ":", "mode x0.9": "--", "mode x1.1": ":"}
    for row, rig_name in enumerate(("linear", "twin")):
        runs = st["rigs"][rig_name]["runs"]
        for col, group in enumerate((("exact", "gain x0.7", "gain x1.3"), ("exact", "mode x0.9", "mode x1.1"))):
            ax = axes[row, col]
            for key, rms in runs.items():
                law, _, err = key.partition(" | ")
                if err in group:
                    ax.semilogy(np.arange(len(rms)), np.asarray(rms) * 1e9, color=colors[law], ls=styles[err],
                                label=f"{law}, model {err}")
            ax.semilogy(np.asarray(runs["model-free"]) * 1e9, color="k", lw=2, label="model-free (no model)")
            ax.set_title(f"{'LinearLoopRig' if rig_name == 'linear' else 'SingleAxisTwin (full)'}: "
                         f"{'gain error' if col == 0 else 'first-mode shift'}", fontsize=9)
            ax.set_xlabel("iteration")
            ax.grid(True, which="both", alpha=0.3)
            ax.legend(fontsize=6)
        axes[row, 0].set_ylabel("RMS error [nm]")
    return fig


def _contour_figure(ct: dict):
    from matplotlib.figure import Figure

    fig = Figure(figsize=(11, 4.2))
    ax_p, ax_e = fig.subplots(1, 2, gridspec_kw={"width_ratios": [1, 1.6]})
    for (name, ref), col in zip(contour_references().items(), ("C0", "C3")):
        ax_p.plot(ref[:, 0] * 1e3, ref[:, 1] * 1e3, color=col, label=name)
    ax_p.set_aspect("equal")
    ax_p.set_xlabel("X [mm]")
    ax_p.set_ylabel("Y [mm]")
    ax_p.legend(fontsize=7)
    for key, v in ct.items():
        path, _, law = key.partition(" | ")
        ax_e.semilogy(np.asarray(v["contour_rms"]) * 1e9, color="C0" if path == "rounded square" else "C3",
                      ls={"CCILC": "-", "constrained": ":"}.get(law, "--"), label=key)
    ax_e.set_xlabel("iteration")
    ax_e.set_ylabel("RMS contour error [nm]")
    ax_e.grid(True, which="both", alpha=0.3)
    ax_e.legend(fontsize=7)
    return fig


def _laws_caption(st: dict) -> str:
    parts = []
    for rig_name, label in (("linear", "LinearLoopRig"), ("twin", "twin")):
        runs = st["rigs"][rig_name]["runs"]
        txt = ", ".join(f"{k} {v[0] * 1e9:.0f}->{v[5] * 1e9:.1f}->{v[-1] * 1e9:.1f}" for k, v in runs.items())
        parts.append(f"{label} (RMS nm at iterations 0 -> 5 -> {len(runs['model-free']) - 1}): {txt}; model-free used "
                     f"{st['rigs'][rig_name]['model_free_extra_trials']} extra trials")
    crit = ", ".join(f"{k} {v['gradient_beta_on_true_loop']:.3f}" for k, v in st["criteria"].items())
    return ("ILC laws under learning-model error on the single axis (loop gain x "
            f"{st['loop_gain_factor']:.3f}, trials reset to rest, rest-to-rest 4 mm 2 Hz reference, Q = 4th-order "
            "1 kHz zero-phase Butterworth for gradient/ZPETC/model-free). Computed; not a thesis claim. "
            + "; ".join(parts) + f". Gradient criterion max||Q(1 - γ T T_mᴴ)|| on the true loop: {crit}.")


def _contour_caption(ct: dict) -> str:
    c = CONTOUR
    txt = "; ".join(f"{k}: {v['contour_rms'][0] * 1e9:.0f} -> {v['contour_rms'][1] * 1e9:.0f} -> "
                    f"{v['contour_rms'][-1] * 1e9:.1f} nm" for k, v in ct.items())
    return (f"Contours with sharp turns on XYTwin(fidelity='full'): rounded square {c['side_m'] * 1e3:g} mm, corner "
            f"radius {c['corner_radius_m'] * 1e3:g} mm, {c['speed_m_per_s'] * 1e3:g} mm/s; figure-eight "
            f"{c['side_m'] * 1e3:g} mm wide, tip radius {c['corner_radius_m'] * 1e3:g} mm, peak speed "
            f"{c['speed_m_per_s'] * 1e3:g} mm/s. RMS contour error (distance to the nearest path point), iterations "
            f"0 -> 1 -> last: {txt}. Per-axis ZPETC (gain 0.5, Q 7th order 200 Hz), CCILC (contour gain 1) and per-axis "
            "constrained norm-optimal ILC with the xy system's limits (constraints_from_system('xy'), weights 1/0/0.1). "
            "Computed; not a thesis claim.")


def produce(ctx) -> None:
    if ctx.wants("ch3"):
        st = model_error_study()
        ctx.extra["ilc_laws"] = {"model_error": st}
        ctx.figure("ch3", "ilc_laws_model_error", _laws_figure(st), _laws_caption(st))
    if ctx.wants("ch5"):
        ct = contour_study()
        ctx.extra.setdefault("ilc_laws", {})["contours"] = ct
        ctx.figure("ch5", "ilc_contours_sharp_turns", _contour_figure(ct), _contour_caption(ct))
