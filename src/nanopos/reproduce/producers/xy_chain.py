"""Chapter V on three XY twins: linear -> + mechanism -> + disturbances (issue 11, item 4).

The Chapter V experiments (hold noise and the open/closed ratio of Fig. 5.7, circles under
feedback, circles with the per-axis ZPETC ILC of §5.4, the Y-axis sine ILC of §5.3) are re-run
on three twins that add one physical ingredient at a time:

* ``linear``: ``XYTwin(fidelity="linear")`` - Eq. (5.2) per axis with the assumed 0.01 rad
  coupling, plain encoder - with the non-repeatable disturbances off (:func:`quiet_system`): the
  twin as it was before the disturbance model, white encoder jitter and white amplifier noise only;
* ``+ mechanism``: ``XYTwin(fidelity="physics")`` with the same disturbances off - the Chapter IV
  mechanism, the two voice coils and the current drive, linearised at each call's mean position,
  with the encoder + capacitance-probe sum and the driver distortion of the "full" twin;
* ``+ disturbances``: the physics twin with the system's ``[disturbances]`` (floor vibration, 1/f
  and power-dependent amplifier noise; thermal drift is off in xy.toml).

The thesis prints no number for this comparison, so nothing here is a catalogued claim: the
numbers go into the figure caption and ``ctx.extra["xy_chain"]`` and are tabulated in
docs/thesis-notes.md ("Chapter V on the physics-composed twin").  The disturbance model's
parameters, each with the source its system file states, are a report table
(:func:`disturbance_table`, placed after the calibration claim ``ch5.hold.open_to_closed_ratio``).  The catalogued Ch. V claims
stay on ``fidelity="full"`` (producers ``twin`` and ``ilc``).  The experiments and the ILC law
are those of the catalogue's producers (:mod:`nanopos.control.ilc.experiments`); nothing is
fitted or tuned, and the withheld thesis values play no part.
"""

from __future__ import annotations

import math

import numpy as np
from matplotlib.figure import Figure

from nanopos.system import System, load_system

CHAPTERS = ("ch5",)
ORDER = 65
FIGURE = "xy_chain_linear_mechanism_disturbances"
SEED = 20260101          # the hold seeds of the catalogue's XY hold (producer ``twin``)
VARIANTS = {"linear": ("linear", False), "+ mechanism": ("physics", False), "+ disturbances": ("physics", True)}
# The catalogue's circles (claims ch5.circle.*); the 0.01 Hz one is 100 s (1e6 samples) per twin.
CIRCLES_FB = ((2e-3, 1.0), (3e-3, 1.0), (2e-3, 2.0), (5e-3, 1.0), (5e-3, 0.1), (5e-3, 0.01))
CIRCLES_ILC = ((2e-3, 1.0), (3e-3, 1.0), (2e-3, 2.0))
HOLD_S, HOLD_SETTLE_S = 6.0, 1.0
ITERATIONS: int | None = None   # ILC iterations; None: the catalogue's xy_iterations (70, §5.3)
QUIET = {"disturbances.floor_vibration_rms": 0.0, "disturbances.amplifier_flicker_corner": 0.0,
         "disturbances.amplifier_noise_power_exponent": 0.0, "disturbances.thermal_drift_rate": 0.0}


def quiet_system(system=None) -> System:
    """``system`` (default the bundled ``xy``) with the non-repeatable disturbances off.

    Floor vibration, the 1/f part and the power dependence of the amplifier noise and the
    thermal drift are zeroed; the white amplifier noise (SNR) and the encoder jitter remain.
    """
    return load_system("xy" if system is None else system).with_values(QUIET)


def make_twin(variant: str, seed: int = 0, system=None, on_limit: str = "ignore"):
    """The XY twin of ``variant`` (a key of :data:`VARIANTS`) as an ILC rig (``rest()`` added).

    Parameters
    ----------
    variant : str
        ``"linear"``, ``"+ mechanism"`` or ``"+ disturbances"``.
    seed : int
        Seed of the twin's noise.
    system : str, Path or System, optional
        System to build on (default the bundled ``xy``); quietened for the first two variants.
    on_limit : str
        Passed to the twin: ``"ignore"`` (default), ``"raise"`` or ``"warn"``.

    Returns
    -------
    XYTwin
        The twin, wrapped with ``rest()``.
    """
    from nanopos.sim import XYTwin
    from nanopos.sim.ilc_experiments import with_rest

    fidelity, disturbed = VARIANTS[variant]
    s = load_system("xy" if system is None else system) if disturbed else quiet_system(system)
    extra = {} if disturbed else {"floor_vibration_rms": 0.0, "thermal_delta_t": 0.0}
    return with_rest(XYTwin(seed=seed, fidelity=fidelity, system=s, on_limit=on_limit, **extra))


class _Rigs:
    """One twin per (variant, seed), reset to rest (state and noise from the seed) for each
    experiment: the same as a new twin, without linearising the mechanism again."""

    def __init__(self, system=None):
        self.system, self._twins = system, {}

    def __call__(self, variant: str, seed: int = 0):
        key = (variant, seed)
        if key not in self._twins:
            self._twins[key] = make_twin(variant, seed, self.system)
        tw = self._twins[key]
        tw.reset()
        return tw


def hold_noise(variant: str, rigs=None, seed: int = SEED) -> dict:
    """Y-axis hold noise [m] of ``variant``: closed loop, open loop (zero command), their ratio.

    As the catalogue's ch5.hold claims: 6 s at rest, the first second dropped, measured position
    (encoder + probe) about its mean; the open loop with the next seed.  ``rigs``: a
    ``(variant, seed) -> twin`` callable (default :func:`make_twin` on the bundled ``xy``).

    Parameters
    ----------
    variant : str
        A key of :data:`VARIANTS`.
    rigs : callable, optional
        ``rigs(variant, seed)`` -> twin (default :func:`make_twin`).
    seed : int
        Seed of the closed-loop run; the open loop uses ``seed + 1`` (default :data:`SEED`).

    Returns
    -------
    dict
        ``closed_rms_m`` and ``open_rms_m`` (Y position RMS in m) and ``open_to_closed``.
    """
    rigs = make_twin if rigs is None else rigs
    fs = 10_000.0
    n, k0 = int(HOLD_S * fs), int(HOLD_SETTLE_S * fs)
    closed = rigs(variant, seed).run_closed_loop(np.zeros((n, 2))).y[k0:, 1]
    opened = rigs(variant, seed + 1).run_open_loop(np.zeros((n, 2)))[k0:, 1]
    c, o = float(np.std(closed)), float(np.std(opened))
    return {"closed_rms_m": c, "open_rms_m": o, "open_to_closed": o / c}


def circles(variant: str, iterations: int, rigs=None) -> dict:
    """RMS contour error [m] of the circles: feedback only (:data:`CIRCLES_FB`) and after
    ``iterations`` per-axis ZPETC ILC iterations (:data:`CIRCLES_ILC`), seed 0 as the catalogue;
    ``ilc_history_m``: the RMS tracking error (both axes) per iteration.  (The cross-coupled ILC of
    the catalogue's notes is left out: on the physics twin it diverges out of the stroke, see
    docs/thesis-notes.md.)

    Parameters
    ----------
    variant : str
        A key of :data:`VARIANTS`.
    iterations : int
        Number of ILC iterations.
    rigs : callable, optional
        ``rigs(variant, seed)`` -> twin (default :func:`make_twin`).

    Returns
    -------
    dict
        ``fb_rms_m`` and ``ilc_rms_m`` (RMS contour error in m, keyed ``d<mm>mm_f<Hz>hz``) and
        ``ilc_history_m`` (RMS tracking error in m per iteration, same keys).
    """
    from nanopos.control.ilc import experiments as X

    rigs = make_twin if rigs is None else rigs
    fb = {f"d{d * 1e3:g}mm_f{f:g}hz": X.circle_rms_radial_error(rigs(variant, 0), d, f)[0] for d, f in CIRCLES_FB}
    ilc, hist = {}, {}
    for d, f in CIRCLES_ILC:
        key = f"d{d * 1e3:g}mm_f{f:g}hz"
        rms, _, _, h = X.circle_rms_radial_error(rigs(variant, 0), d, f, X.xy_law(), iterations + 1)
        ilc[key], hist[key] = rms, [float(v) for v in h]
    return {"fb_rms_m": fb, "ilc_rms_m": ilc, "ilc_history_m": hist}


def y_sine(variant: str, iterations: int, rigs=None) -> dict:
    """Y-axis 1 mm 1 Hz sine (§5.3) with the per-axis ZPETC ILC: Y RMS error [m] at iteration 0 and at
    ``iterations``; the RMS over both axes per iteration (``history_both_m``) and its lowest value.

    Parameters
    ----------
    variant : str
        A key of :data:`VARIANTS`.
    iterations : int
        Number of ILC iterations.
    rigs : callable, optional
        ``rigs(variant, seed)`` -> twin (default :func:`make_twin`).

    Returns
    -------
    dict
        ``initial_rms_m``, ``final_rms_m`` (Y RMS error in m), ``lowest_both_rms_m`` [m],
        ``lowest_at`` (iteration index) and ``history_both_m`` [m].
    """
    from nanopos import params
    from nanopos.control.ilc import experiments as X

    rigs = make_twin if rigs is None else rigs
    pp = params.bundled("ilc")
    ref = X.xy_sine_reference(pp.value("xy_sine_amplitude"), pp.value("xy_sine_frequency"), X.FS)
    ex = X.run_experiment(rigs(variant, 0), X.xy_law(), ref, iterations + 1)
    rms = lambda e: float(np.sqrt(np.mean(e[:, 1] ** 2)))     # noqa: E731
    return {"initial_rms_m": rms(ex.first_error), "final_rms_m": rms(ex.last_error),
            "lowest_both_rms_m": float(np.min(ex.rms_error)), "lowest_at": int(np.argmin(ex.rms_error)),
            "history_both_m": [float(v) for v in ex.rms_error]}


def rms_gain(sys_d) -> float:
    """sqrt of the mean of |H(e^{j w})|^2 over 0..pi of a stable discrete SISO system: by Parseval
    the root sum of squares of its impulse response, sqrt(D^2 + C W C^T) with W = A W A^T + B B^T."""
    from scipy.linalg import solve_discrete_lyapunov

    A, B, C, D = (np.asarray(m, float) for m in (sys_d.A, sys_d.B, sys_d.C, sys_d.D))
    W = solve_discrete_lyapunov(A, B @ B.T)
    return float(np.sqrt(D[0, 0] ** 2 + (C @ W @ C.T)[0, 0]))


def loop_numbers(system=None) -> dict:
    """Per plant (``identified`` = Eq. (5.2), ``physics`` = the mechanism at (0, 0)), Y axis with the
    printed C_yy, sampled as the twin: :func:`rms_gain` of S, P S and P [m/V], the hold-noise
    predictions from the white sources (closed loop: reading noise through S, DAC step/sqrt 12 and
    the white amplifier noise through P S; open loop: reading noise + amplifier noise through P), the ILC criterion max|Q(1 - L T)| of the §5.3 law (L from Eq.
    (5.2)'s T_yy), and the static cross-axis coupling |G_xy(0)/G_yy(0)|."""
    from nanopos.control.ilc import analysis as A
    from nanopos.control.ilc import experiments as X
    from nanopos.control.ilc import filters as F
    from nanopos.control.ilc import rig as R
    from nanopos.plant import compose
    from nanopos.plant import physical
    from nanopos.plant import xy_physical as XP
    from nanopos.sim import XYTwin

    s = load_system("xy" if system is None else system)
    fs = s.rate_hz
    ph = XP.XYPhysics(s)
    plants = {"identified": compose.axis_plant(s, 1, "identified"), "physics": XP.siso(ph.linearise((0.0, 0.0)), 1, 1)}
    C = compose.controller(s, 1, form="ss")
    dp = X.design_parameters()["xy"]
    Ty, _ = R.xy_axis_loop(fs, system=s)
    L, Q = F.zpetc(Ty, dp["gain"]), F.butterworth_q(dp["q_order"], dp["q_cutoff_hz"], fs)
    tw = XYTwin(seed=0, fidelity="linear", system=quiet_system(s))
    reading, dac = s.electronics["sensor_noise_rms"], tw.dac_step / math.sqrt(12.0)
    out = {}
    for name, P in plants.items():
        T, S = R.closed_loop(P, C, fs)
        rS, rPS = rms_gain(S), rms_gain(R.sampled(P, fs, "zoh") * S)
        c = A.convergence_criterion(T, L, Q)
        rP = rms_gain(R.sampled(P, fs, "zoh"))
        out[name] = {"rms_S": rS, "rms_PS_m_per_v": rPS, "rms_P_m_per_v": rP, "hold_sensor_m": reading * rS,
                     "hold_white_m": math.hypot(reading * rS, math.hypot(dac, tw.amp.input_noise_rms) * rPS),
                     "open_white_m": math.hypot(reading, tw.amp.input_noise_rms * rP),
                     "ilc_criterion": c.max_value, "ilc_criterion_hz": c.f_at_max_hz}
    diag = 2.5e-3 / math.sqrt(2.0)            # where the 5 mm circle crosses the diagonal
    out["coupling"] = {"linear_assumed": physical.xy_plant().info["coupling"],
                       "physics_origin": ph.linearise((0.0, 0.0)).plant.info["coupling"],
                       "physics_diagonal_2.5mm": ph.linearise((diag, diag)).plant.info["coupling"]}
    out["dac_step_v"], out["reading_noise_m"] = tw.dac_step, reading
    return out


def chain(system=None, iterations: int | None = None) -> dict:
    """Every number of the comparison: per variant the hold, circles and Y sine; plus :func:`loop_numbers`.

    ``iterations``: ILC iterations (default :data:`ITERATIONS`, else the catalogue's ``xy_iterations``, 70).

    Parameters
    ----------
    system : str, Path or System, optional
        System to build the twins on (default the bundled ``xy``).
    iterations : int, optional
        Number of ILC iterations (None: :data:`ITERATIONS`, and while that is None the
        catalogue's ``xy_iterations``).

    Returns
    -------
    dict
        ``iterations``, ``variants`` (per variant: ``hold``, the :func:`circles` entries and
        ``y_sine``; values in m) and ``loops`` (:func:`loop_numbers`).
    """
    from nanopos import params

    iterations = ITERATIONS if iterations is None else iterations
    it = int(params.bundled("ilc").value("xy_iterations")) if iterations is None else int(iterations)
    res = {"iterations": it, "variants": {}}
    for v in VARIANTS:
        rigs = _Rigs(system)
        res["variants"][v] = {"hold": hold_noise(v, rigs), **circles(v, it, rigs), "y_sine": y_sine(v, it, rigs)}
    res["loops"] = loop_numbers(system)
    return res


def table_rows(res: dict) -> list[tuple[str, list[float]]]:
    """(quantity, one value per variant) [nm, or - for the ratio]: the rows of the notes' table."""
    V = res["variants"]
    names = list(V)
    rows = [("hold RMS, closed loop [nm]", [V[v]["hold"]["closed_rms_m"] * 1e9 for v in names]),
            ("hold RMS, open loop [nm]", [V[v]["hold"]["open_rms_m"] * 1e9 for v in names]),
            ("hold open/closed [-]", [V[v]["hold"]["open_to_closed"] for v in names])]
    for k in V[names[0]]["fb_rms_m"]:
        rows.append((f"circle {k}, feedback [nm]", [V[v]["fb_rms_m"][k] * 1e9 for v in names]))
    for k in V[names[0]]["ilc_rms_m"]:
        rows.append((f"circle {k}, ILC it. {res['iterations']} [nm]", [V[v]["ilc_rms_m"][k] * 1e9 for v in names]))
    rows.append(("Y sine 1 mm 1 Hz, feedback [nm]", [V[v]["y_sine"]["initial_rms_m"] * 1e9 for v in names]))
    rows.append((f"Y sine, ILC it. {res['iterations']} [nm]", [V[v]["y_sine"]["final_rms_m"] * 1e9 for v in names]))
    return rows


def _claim_of(quantity: str) -> str:
    """The catalogued Ch. V claim a row of :func:`table_rows` re-runs ('' where none)."""
    if quantity.startswith("hold RMS, closed"):
        return "ch5.hold.noise_rms_nm"
    if quantity.startswith("hold open/closed"):
        return "ch5.hold.open_to_closed_ratio"
    if quantity.startswith("circle "):
        key = quantity.split()[1].rstrip(",")
        return f"ch5.circle.{'fb' if 'feedback' in quantity else 'ilc'}_rms_nm.{key}"
    if quantity.startswith("Y sine"):
        return "ch5.ilc.y_sine_initial_rms_nm" if "feedback" in quantity else "ch5.ilc.y_sine_final_rms_nm"
    return ""


def claims_table(res: dict) -> tuple[tuple[str, ...], list[tuple]]:
    """(columns, rows): each re-run Ch. V experiment, the claim it re-runs, the thesis value and
    the value on each twin (the catalogued claim itself is computed on ``fidelity="full"``)."""
    from nanopos.reproduce.registry import load_catalog

    cat = load_catalog()
    rows = []
    for q, vals in table_rows(res):
        cid = _claim_of(q)
        spec = cat.get(cid)
        thesis = "" if spec is None else ("withheld" if spec.thesis is None else spec.thesis)
        rows.append((q, cid, thesis, *vals))
    return ("experiment", "catalogued claim", "thesis", *res["variants"]), rows


def _figure(res: dict) -> Figure:
    """Grouped bars, one group per experiment, one bar per twin (log scale, nm)."""
    rows = table_rows(res)
    ratio = [r for r in rows if "open/closed" in r[0]]
    nm = [r for r in rows if "open/closed" not in r[0]]
    fig = Figure(figsize=(11.5, 4.6), layout="constrained")
    a1, a2 = fig.subplots(1, 2, width_ratios=[len(nm), 2.2])
    names = list(res["variants"])
    w = 0.8 / len(names)
    x = np.arange(len(nm))
    for j, v in enumerate(names):
        a1.bar(x + (j - (len(names) - 1) / 2) * w, [r[1][j] for r in nm], w, label=v, color=f"C{j}")
    a1.set_yscale("log")
    a1.set_xticks(x, [r[0].replace(" [nm]", "") for r in nm], rotation=35, ha="right", fontsize=7)
    a1.set_ylabel("RMS [nm]")
    a1.legend(fontsize=8, title="XY twin", title_fontsize=8)
    a1.grid(axis="y", which="both", alpha=0.3)
    for j, v in enumerate(names):
        a2.bar([j], ratio[0][1][j], 0.6, color=f"C{j}")
    a2.axhline(1.0, color="k", lw=0.8, ls=":")
    a2.set_xticks(range(len(names)), names, rotation=35, ha="right", fontsize=7)
    a2.set_ylabel("hold noise open loop / closed loop [-]")
    fig.suptitle("Chapter V on three XY twins: linear (Eq. 5.2) -> + mechanism (Ch. IV) -> + disturbances", fontsize=10)
    return fig


def _caption(res: dict) -> str:
    V, lp, it = res["variants"], res["loops"], res["iterations"]
    names = list(V)
    rows = "; ".join(f"{q}: " + " / ".join(f"{x:.3g}" for x in vals) for q, vals in table_rows(res))
    cp = lp["coupling"]
    low = []
    for v in names:
        h = {k: np.asarray(x) for k, x in V[v]["ilc_history_m"].items()}
        h["Y sine"] = np.asarray(V[v]["y_sine"]["history_both_m"])
        low.append(f"{v}: " + ", ".join(f"{k} {x.min() * 1e9:.3g} nm at {int(x.argmin())}" for k, x in h.items()))
    return (
        f"Chapter V experiments on three XY twins ({' / '.join(names)}): linear = XYTwin(fidelity='linear') "
        "(Eq. 5.2 per axis, assumed 0.01 rad coupling, plain encoder) without the non-repeatable disturbances "
        "(white encoder jitter and white amplifier noise only); + mechanism = XYTwin(fidelity='physics') "
        "(Ch. IV mechanism + voice coils + current drive, linearised at each call's mean, encoder + probe, "
        "driver distortion), disturbances off; + disturbances = the same with xy.toml's [disturbances] "
        "(floor vibration, 1/f and power-dependent amplifier noise). Same seeds and experiments as the "
        "catalogue's ch5 producers (hold 6 s, first 1 s dropped, Y axis; circles after a warm-up, radial "
        f"RMS over one period; per-axis ZPETC ILC lambda 0.5, Q 7th 200 Hz, {it} iterations as the catalogue). "
        "Not catalogued claims (the thesis prints no such comparison); "
        f"values per twin: {rows}. Loops (Y axis, printed C_yy): sqrt(mean|S|^2) {lp['identified']['rms_S']:.4f} "
        f"(Eq. 5.2) / {lp['physics']['rms_S']:.4f} (mechanism at the centre); the {lp['reading_noise_m'] * 1e9:g} nm "
        f"reading noise through it predicts {lp['identified']['hold_sensor_m'] * 1e9:.2f} / "
        f"{lp['physics']['hold_sensor_m'] * 1e9:.2f} nm, with the 16-bit DAC step as white noise "
        f"{lp['identified']['hold_white_m'] * 1e9:.2f} / {lp['physics']['hold_white_m'] * 1e9:.2f} nm. ILC criterion "
        f"max|Q(1-LT)| of the law (L from Eq. 5.2's T_yy): {lp['identified']['ilc_criterion']:.3f} on Eq. (5.2), "
        f"{lp['physics']['ilc_criterion']:.3f} at {lp['physics']['ilc_criterion_hz']:.0f} Hz on the mechanism "
        f"(> 1: the learning grows slowly there); lowest RMS tracking error (both axes) over the iterations and "
        f"where: {'; '.join(low)}. Static cross-axis coupling |G_xy/G_yy|(0): assumed "
        f"{cp['linear_assumed']:.3g}; mechanism {cp['physics_origin']:.2g} at the centre (symmetry), "
        f"{cp['physics_diagonal_2.5mm']:.3g} at 2.5 mm on the diagonal.")


#: the rows of the disturbance-model table: (section, key) of the noise sources of both twins
DISTURBANCE_KEYS = (("electronics", "amplifier_snr"), ("electronics", "sensor_noise_rms"),
                    ("electronics", "sensor_quantization"),
                    *(("disturbances", k) for k in ("floor_vibration_rms", "floor_vibration_corner",
                                                    "floor_vibration_highpass", "floor_vibration_rolloff",
                                                    "amplifier_flicker_corner", "amplifier_noise_power_exponent",
                                                    "amplifier_noise_power_scale", "amplifier_noise_power_ref",
                                                    "thermal_drift_rate", "sensor_scale_expansion")))
DISTURBANCE_COLUMNS = ("parameter", "unit", "single axis", "XY", "source (single axis)", "source (XY)")


def disturbance_table(systems: dict[str, System] | None = None) -> list[tuple]:
    """Rows of :data:`DISTURBANCE_COLUMNS`: each disturbance parameter of the two bundled systems
    (or ``systems``, two of them) with its value in SI, unit and source as the system file states it."""
    systems = systems or {"single-axis": load_system("single-axis"), "xy": load_system("xy")}
    (_, a), (_, b) = systems.items()
    rows = []
    for sec, key in DISTURBANCE_KEYS:
        qa, qb = getattr(a, sec).values.get(key), getattr(b, sec).values.get(key)
        if qa is None and qb is None:
            continue
        unit = (qa or qb).unit
        val = [float("nan") if q is None else float(q.value) for q in (qa, qb)]
        src = ["schema default" if q is None else q.source for q in (qa, qb)]
        rows.append((f"{sec}.{key}", unit, val[0], val[1], src[0], src[1] if src[1] != src[0] else "same"))
    return rows


def produce(ctx) -> None:
    if not ctx.wants("ch5"):
        return
    ctx.table("ch5", "disturbance_model", "Disturbance model of both twins: each parameter's value (SI) and its "
              "source as the system files state it (single-axis.toml, xy.toml). The one calibrated level is the "
              "XY floor vibration (claim ch5.hold.open_to_closed_ratio, marked calibration); everything else "
              "is stated, derived or an assumption said as such.", DISTURBANCE_COLUMNS, disturbance_table(),
              claims=("ch5.hold.open_to_closed_ratio",))
    res = chain()
    ctx.extra["xy_chain"] = res
    ctx.figure("ch5", FIGURE, _figure(res), _caption(res))
    cols, rows = claims_table(res)
    ctx.table("ch5", "ch5_claims_three_twins", "Chapter V claims re-run on three XY twins (linear = Eq. 5.2 as "
              "before; + mechanism = the physics-composed twin; + disturbances = the same with the disturbance "
              "model). The catalogued values above come from fidelity='full' (Eq. 5.2 twin with probe and driver "
              "distortion); this table shows what the physics twin predicts for the same experiments, same seeds. "
              "Units as in the experiment name.", cols, rows)
