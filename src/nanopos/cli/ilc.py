"""``nanopos ilc``: convergence analysis, ILC runs on the twin / linear rig, offline updates for real rigs."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import numpy as np
import typer

from nanopos.cli.common import CONTROLLER_HELP, SET_HELP, SYSTEM_HELP, emit_json, is_bundled, load_cli_system
from nanopos.errors import NanoposError, require

app = typer.Typer(no_args_is_help=True, help=__doc__,
                  context_settings={"help_option_names": ["-h", "--help"]})

LEARNING = ("phase-lead", "zpetc", "zmetc", "nmp-ignore", "shaped")


def _system(system: str | None, sets: list[str] | None, controller: Path | None = None):
    """The system of ``--system`` (bundled name or file; default single-axis) with ``--set`` what-ifs
    and ``--controller`` replacing its feedback controller."""
    return load_cli_system(system, sets, "single-axis", controller)


def _loop_line(name: str, k: float) -> str:
    """Which loop the criterion is computed on (the printed one unless --loop-gain-factor is set)."""
    what = "as printed" if k == 1.0 else f"scaled by --loop-gain-factor {k:g}"
    hint = ("; the thesis' reported 240 Hz crossover is the printed loop scaled by 0.631 "
            "(--loop-gain-factor 0.631, docs/thesis-notes.md)" if name == "single-axis" and k == 1.0 else "")
    return f"loop: system {name}, T = PC/(1 + PC) with the controller {what}{hint}"


def _loop(sysd, k: float):
    """T(z) of the system's first axis at its loop rate, controller x ``k``."""
    import math

    from nanopos.control.ilc import rig as R

    require(math.isfinite(k) and 0 < k <= 1e3, f"--loop-gain-factor must be a finite number in (0, 1000], got {k}")

    return R.system_loop(sysd, 0, k)[0]


def _filters(sysd, learning: str, gain: float, lead: int, q_order: int, q_cutoff_hz: float,
             k: float, design_k: float | None = None):
    from nanopos.control.ilc import filters as F

    require(learning in LEARNING, f"--learning must be one of {', '.join(LEARNING)}, got '{learning}'")
    fs = sysd.rate_hz
    if learning == "phase-lead":
        L = F.phase_lead(gain, lead, fs)
    elif learning == "shaped":
        L = F.shaped_gain(gain, gain / 4, 50.0, lead, fs)
    else:
        inv = {"zpetc": F.zpetc, "zmetc": F.zmetc, "nmp-ignore": F.nmp_ignore}[learning]
        L = inv(_loop(sysd, k if design_k is None else design_k), gain)
    require(q_cutoff_hz >= 0, f"--q-cutoff-hz must be >= 0 (0 for Q = 1), got {q_cutoff_hz}")
    require(q_cutoff_hz < fs / 2, f"--q-cutoff-hz must be below the Nyquist frequency {fs / 2:g} Hz, got {q_cutoff_hz}")
    Q = None if q_cutoff_hz == 0 else F.butterworth_q(q_order, q_cutoff_hz, fs)
    return L, Q


_PLOT_FORMATS = ("png", "pdf", "svg", "svgz", "eps", "ps", "jpg", "jpeg", "tif", "tiff", "webp")


def _check_plot(plot: Path | None, force: bool) -> None:
    """Refuse a --plot path that is a folder, exists without --force, or has an unknown format."""
    if plot is None:
        return
    from nanopos.fileio import check_writable

    check_writable(plot, force)
    ext = plot.suffix.lstrip(".").lower()
    require(ext in _PLOT_FORMATS, f"--plot {plot}: unknown image format '{ext or '(none)'}'; "
                                  f"use one of {', '.join(_PLOT_FORMATS)}")


def _save_plot(fig, plot: Path) -> None:
    from nanopos.fileio import save_figure_atomic

    save_figure_atomic(fig, plot, overwrite=True, dpi=100, bbox_inches="tight")


@app.command("analyze")
def analyze(
    system: Annotated[str, typer.Option(
        "--system", help=SYSTEM_HELP + " single-axis: Eqs. 3.1-3.2; xy: Eqs. 5.2-5.3 (one axis).")] = "single-axis",
    sets: Annotated[list[str] | None, typer.Option("--set", metavar="KEY=VALUE", help=SET_HELP)] = None,
    controller: Annotated[Path | None, typer.Option("--controller", metavar="FILE", help=CONTROLLER_HELP)] = None,
    learning: Annotated[str, typer.Option(
        "--learning", help="Learning filter: phase-lead (λz^γ), zpetc, zmetc, nmp-ignore, shaped.")] = "phase-lead",
    gain: Annotated[float, typer.Option("--gain", help="Learning gain λ [-].")] = 0.5,
    lead: Annotated[int, typer.Option(
        "--lead", help="Phase lead γ \\[samples at the loop rate] (phase-lead, shaped).")] = 6,
    q_order: Annotated[int, typer.Option("--q-order", help="Butterworth order of the zero-phase Q filter.")] = 7,
    q_cutoff_hz: Annotated[float, typer.Option("--q-cutoff-hz", help="Q cutoff \\[Hz]; 0 for Q = 1.")] = 400.0,
    loop_gain_factor: Annotated[float, typer.Option(
        "--loop-gain-factor", help="Scale the printed controller by this factor [-].")] = 1.0,
    robustness: Annotated[bool, typer.Option(
        "--robustness", help="Also find the plant-gain range keeping the criterion.")] = False,
    trial_mode: Annotated[str, typer.Option(
        "--trial-mode", help="Trial mode the criterion is read for: reset, settle, periodic.")] = "settle",
    settle_periods: Annotated[int, typer.Option(
        "--settle-periods", min=0, help="Settle periods before each recorded one (settle mode).")] = 0,
    frequency_hz: Annotated[float, typer.Option(
        "--frequency-hz", help="Reference frequency \\[Hz]: one period is one trial.")] = 2.0,
    plot: Annotated[Path | None, typer.Option(
        "--plot", help="Write |Q(1-LT)| against frequency (the bound 1 and the maximum marked) and the "
        "Nyquist plot of Q(1-LT) to this PNG file.")] = None,
    force: Annotated[bool, typer.Option("--force", help="Overwrite an existing --plot file.")] = False,
    json_out: Annotated[bool, typer.Option("--json", help="Print the result as JSON.")] = False,
) -> None:
    """Monotonic-convergence criterion max|Q(1-LT)| (Eq. 3.10) on the sampled loop at the system's rate.

    Example: nanopos ilc analyze --gain 0.5 --lead 6 --q-order 7 --q-cutoff-hz 400
    """
    from nanopos.control.ilc import analysis as A

    _check_plot(plot, force)
    sysd = _system(system, sets, controller)
    T = _loop(sysd, loop_gain_factor)
    L, Q = _filters(sysd, learning, gain, lead, q_order, q_cutoff_hz, loop_gain_factor)
    c = A.convergence_criterion(T, L, Q)
    import math

    require(math.isfinite(frequency_hz) and frequency_hz > 0, f"--frequency-hz must be positive [Hz], got {frequency_hz}")
    cov = A.trial_coupling(trial_mode, A.settling_time(T), 1.0 / frequency_hz, settle_periods)
    out = {"system": sysd.name, "loop_rate_hz": sysd.rate_hz, "learning": L.name, "q": "1" if Q is None else Q.name,
           "loop_gain_factor": loop_gain_factor, "max_criterion": c.max_value, "f_at_max_hz": c.f_at_max_hz,
           "exceeds_one_from_hz": c.exit_hz, "monotonic": c.monotonic, "trial_mode": trial_mode,
           "settle_periods": settle_periods, "settling_time_s": cov.settling_time_s, "trial_s": cov.trial_s,
           "trial_mode_covered": cov.covered, "trial_mode_statement": cov.statement}
    if robustness:
        from nanopos.control.ilc import rig as R

        rob = A.gain_robustness(R.sampled_loop_gain(sysd, 0, loop_gain_factor), L, Q)
        out.update({"gain_factor_min": rob.lower_factor, "gain_factor_max": rob.upper_factor,
                    "symmetric_variation_pct": rob.symmetric_pct})
    if plot is not None:
        import nanopos.plot as nplot

        q = "Q = 1" if Q is None else f"Q {Q.name}"
        fig = nplot.ilc_criterion(c, title=f"{sysd.name}: L {L.name}, {q}, loop gain x {loop_gain_factor:g}")
        _save_plot(fig, plot)
        out["plot"] = str(plot)
    out["monotonic_convergence_guaranteed"] = c.monotonic and cov.covered
    out["verdict"] = _verdict(c, cov)
    if json_out:
        emit_json(out)
        return
    typer.echo(_loop_line(sysd.name, loop_gain_factor))
    typer.echo(f"max |Q(1-LT)| = {c.max_value:.4f} at {c.f_at_max_hz:.1f} Hz "
               f"({'< 1: criterion met' if c.monotonic else '>= 1: criterion not met'})")
    if c.exit_hz is not None:
        typer.echo(f"|Q(1-LT)| exceeds 1 from {c.exit_hz:.1f} Hz")
    typer.echo(f"{cov.statement} ({'covered' if cov.covered else 'NOT covered'} by the criterion)")
    typer.echo(f"verdict: {out['verdict']}")
    if robustness:
        typer.echo(f"plant gain factors {out['gain_factor_min']:.3f}..{out['gain_factor_max']:.3f} keep it "
                   f"(±{out['symmetric_variation_pct']:.1f} %)")


def _mode_name(cov) -> str:
    """``trial mode settle with 0 settle periods`` / ``trial mode reset``."""
    if cov.mode != "settle":
        return f"trial mode {cov.mode}"
    return f"trial mode settle with {cov.settle_periods} settle period{'' if cov.settle_periods == 1 else 's'}"


def _verdict(c, cov) -> str:
    """What max|Q(1-LT)| < 1 (Eq. 3.10) guarantees here, in one sentence: monotonic convergence of the trial
    error to e∞ (Eq. 3.12) in the 2-norm, and only in a trial mode that the criterion covers
    (:func:`~nanopos.control.ilc.analysis.trial_coupling`), so never "guaranteed" for a mode it does not cover."""
    import math

    mode = _mode_name(cov)
    what = "monotonic convergence of the trial error to e∞ (Eq. 3.12) in the 2-norm"
    if cov.covered:
        if c.monotonic:
            return f"Guaranteed: {what} in {mode} (max|Q(1-LT)| < 1, and the criterion covers this mode)."
        return (f"Not guaranteed: {what} in {mode}; max|Q(1-LT)| >= 1 (Eq. 3.10 is a sufficient condition, "
                "and it does not hold).")
    # settle mode on a loop that settles slower than the trial: name the modes that are covered
    n = math.ceil(cov.settling_time_s / cov.trial_s) if math.isfinite(cov.settling_time_s) else None
    covered = "--trial-mode reset or periodic" + (f", or --settle-periods {n} or more" if n is not None else "")
    if c.monotonic:
        return (f"Not guaranteed: {what} in {mode}; max|Q(1-LT)| < 1 guarantees it only in a trial mode the "
                f"criterion covers, and the criterion does not cover this one (it covers {covered}).")
    return (f"Not guaranteed: {what} in {mode}; max|Q(1-LT)| >= 1, and the criterion does not cover this trial "
            f"mode either (it covers {covered}).")


def _run_identity(sysd, ref, options: dict) -> dict:
    """What an `ilc run` log is identified by (checked on --resume): system, options, reference."""
    import hashlib

    from nanopos.control.ilc.log import array_sha256
    from nanopos.system.writer import to_toml

    desc = hashlib.sha256(to_toml(sysd, annotate=False).encode()).hexdigest()
    return {"--system": sysd.name, "the system description (--system, --set; sha256)": desc, **options,
            "the reference (sha256)": array_sha256(ref)}


@app.command("run")
def run(
    system: Annotated[str, typer.Option("--system", help=SYSTEM_HELP)] = "single-axis",
    sets: Annotated[list[str] | None, typer.Option("--set", metavar="KEY=VALUE", help=SET_HELP)] = None,
    controller: Annotated[Path | None, typer.Option("--controller", metavar="FILE", help=CONTROLLER_HELP)] = None,
    backend: Annotated[str, typer.Option(
        "--backend", help="twin (nanopos.sim, nonlinear + noise) or linear (sampled P, C, F).")] = "twin",
    waveform: Annotated[str, typer.Option(
        "--waveform", help="sine, triangle (band-limited, §3.5.2; single_axis) or circle (xy).")] = "sine",
    amplitude_mm: Annotated[float, typer.Option(
        "--amplitude-mm", help="Sine/triangle amplitude \\[mm] (xy sine: Y axis).")] = 4.0,
    frequency_hz: Annotated[float, typer.Option(
        "--frequency-hz", help="Command frequency \\[Hz]; one period is one iteration.")] = 2.0,
    diameter_mm: Annotated[float, typer.Option("--diameter-mm", help="Circle diameter \\[mm].")] = 2.0,
    iterations: Annotated[int, typer.Option("--iterations", help="Number of ILC iterations.")] = 40,
    law: Annotated[str, typer.Option(
        "--law", help="classical (Eq. 3.9), three-buffer (Eq. 3.13), norm-optimal, ccilc (xy), gradient "
        "(adjoint of the loop model, --gain = β in (0, 2)), model-free (adjoint trial on the rig; "
        "needs --trial-mode reset), constrained (norm-optimal within the system's limits x 0.9; "
        "one-axis systems; --constraint to change them).")] = "classical",
    constraint: Annotated[list[str] | None, typer.Option(
        "--constraint", metavar="KEY=VALUE",
        help="--law constrained: a limit or setting of the \\[constraints] table "
             "(SI, unit in the key: command_max_v=4.5, power_max_w=15, stroke_m=false, "
             "margin=0.8, rate_weight=1); repeat for several.")] = None,
    learning: Annotated[str, typer.Option(
        "--learning", help="Learning filter (default: phase-lead single_axis, zpetc xy).")] = "",
    gain: Annotated[float, typer.Option("--gain", help="Learning gain λ [-].")] = 0.5,
    lead: Annotated[int, typer.Option("--lead", help="Phase lead γ \\[samples].")] = 6,
    q_order: Annotated[int, typer.Option("--q-order", help="Q filter order.")] = 7,
    # 0 stands for the system's default, which the help names: typer's "[default: 0.0]" would be a second one
    q_cutoff_hz: Annotated[float, typer.Option(
        "--q-cutoff-hz", show_default=False, help="Q cutoff \\[Hz] (default: 400 single_axis, 200 xy).")] = 0.0,
    loop_gain_factor: Annotated[float, typer.Option(
        "--loop-gain-factor", help="Scale the printed controller by this factor [-].")] = 1.0,
    seed: Annotated[int, typer.Option("--seed", min=0, help="Noise seed.")] = 0,
    log: Annotated[Path | None, typer.Option("--log", help="HDF5 log (flushed every iteration).")] = None,
    resume: Annotated[bool, typer.Option("--resume", help="Continue the run stored in --log.")] = False,
    force: Annotated[bool, typer.Option("--force", help="Overwrite an existing --log / --plot.")] = False,
    input_limit_mm: Annotated[float, typer.Option(
        "--input-limit-mm", help="Stop if |u| would exceed this \\[mm]; 0 for no limit.")] = 0.0,
    diverge_after: Annotated[int, typer.Option(
        "--diverge-after", min=0, help="Stop after this many consecutive RMS increases; 0 never.")] = 3,
    plot: Annotated[Path | None, typer.Option(
        "--plot", help="Write RMS per iteration, error before/after and spectra to this PNG.")] = None,
    trial_mode: Annotated[str, typer.Option(
        "--trial-mode", help="reset (rest before each trial), settle (--settle-periods "
        "unrecorded periods first; 0: back to back) or periodic (continuous, stream update).")] = "settle",
    settle_periods: Annotated[int, typer.Option(
        "--settle-periods", min=0,
        help="Unrecorded periods with the new input before each recorded one (settle).")] = 0,
    json_out: Annotated[bool, typer.Option("--json", help="Print the result as JSON.")] = False,
) -> None:
    """Run ILC on the digital twin (or the linear rig) and report the RMS error per iteration.

    Example: nanopos ilc run --iterations 40 --loop-gain-factor 0.631 --log sine.h5
    """
    from nanopos.control.ilc import experiments as X
    from nanopos.control.ilc import rig as R
    from nanopos.control.ilc import update as U
    from nanopos.control.ilc import waveforms as W
    from nanopos.control.ilc.runner import IlcRun
    from nanopos.sim.ilc_experiments import make_rig

    import math

    for name, v in (("--amplitude-mm", amplitude_mm), ("--frequency-hz", frequency_hz), ("--diameter-mm", diameter_mm)):
        require(math.isfinite(v) and v > 0, f"{name} must be a positive finite number, got {v}")
    require(math.isfinite(input_limit_mm) and input_limit_mm >= 0,
            f"--input-limit-mm must be >= 0 [mm] (0 for no limit), got {input_limit_mm}")
    require(math.isfinite(loop_gain_factor) and 0 < loop_gain_factor <= 1e3,
            f"--loop-gain-factor must be a finite number in (0, 1000], got {loop_gain_factor}")
    require(not (resume and log is None), "--resume needs --log")
    from nanopos.sim.twin import check_samples

    sysd = _system(system, sets, controller)
    fs = sysd.rate_hz
    check_samples(fs / frequency_hz, f"one period at {frequency_hz:g} Hz", fs)
    _check_plot(plot, force)
    if log is not None and plot is not None and log.resolve() == plot.resolve():
        raise NanoposError("--log and --plot name the same file; give two different paths")
    thesis_sa = is_bundled(system) and sysd.name == "single-axis"
    two = sysd.n_axes == 2
    if not two:
        require(waveform in ("sine", "triangle"), f"waveforms for a one-axis system: sine, triangle; got '{waveform}'")
        ref = (X.sine_reference(amplitude_mm * 1e-3, frequency_hz, fs) if waveform == "sine"
               else W.band_limited_triangle(frequency_hz, amplitude_mm * 0.5e-3, None, amplitude_mm * 1e-3, fs).x)
    else:
        require(waveform in ("sine", "circle"), f"waveforms for a two-axis system: sine (Y axis), circle; got '{waveform}'")
        ref = (X.xy_sine_reference(amplitude_mm * 1e-3, frequency_hz, fs) if waveform == "sine"
               else W.circle(diameter_mm * 1e-3, frequency_hz, fs))
    learning = learning or ("phase-lead" if thesis_sa else "zpetc")
    q_cut = q_cutoff_hz or (400.0 if thesis_sa else 200.0)
    L, Q = _filters(sysd, learning, gain, lead, q_order, q_cut, loop_gain_factor)
    from nanopos.control.ilc.filters import unity_q

    Q = Q or unity_q(fs)
    if law == "classical":
        base = U.ClassicalIlc(L, Q)
    elif law == "three-buffer":
        base = U.ThreeBufferIlc(L, Q)
    elif law == "norm-optimal":
        base = U.NormOptimalIlc(_loop(sysd, loop_gain_factor), fs, 0.0, 1.0)   # model: the loop run
    elif law == "gradient":
        from nanopos.control.ilc.gradient import GradientIlc

        base = GradientIlc(_loop(sysd, loop_gain_factor), fs, gain, Q)       # step γ = gain/||T||²∞
    elif law == "model-free":
        from nanopos.control.ilc.gradient import ModelFreeIlc

        require(trial_mode == "reset", "--law model-free plays the time-reversed error as an extra trial from "
                "rest: it needs --trial-mode reset")
        base = ModelFreeIlc(fs, None, Q)                                     # exact line-search step
    elif law == "ccilc":
        require(two, "ccilc is for two-axis systems (xy)")
        base = None
    elif law == "constrained":
        require(not two, "--law constrained runs one-axis systems from the command line (per axis on an XY "
                "stage: PerAxisIlc of ConstrainedIlc in the library, docs/ilc.md)")
        base, con_table = _constrained_law(sysd, constraint, ref, loop_gain_factor, trial_mode)
    else:
        raise NanoposError(f"--law must be classical, three-buffer, norm-optimal, ccilc, gradient, model-free or "
                           f"constrained, got '{law}'")
    require(not constraint or law == "constrained", "--constraint applies to --law constrained")
    if two:
        ilc_law = base if law == "model-free" else (   # model-free: one (N, 2) law on the coupled rig
                   U.CrossCoupledIlc([U.ClassicalIlc(L, Q), U.ClassicalIlc(L, Q)], ref, 1.0) if law == "ccilc"
                   else U.PerAxisIlc([base, base]))
    else:
        ilc_law = base
    if is_bundled(system) and not sets and controller is None:
        rig = make_rig(sysd.name, backend, seed, loop_gain_factor, on_limit="raise")
    else:
        from nanopos.sim.ilc_experiments import system_rig

        rig = system_rig(sysd, backend, seed, loop_gain_factor, on_limit="raise")
    kw = dict(input_limit=input_limit_mm * 1e-3 if input_limit_mm > 0 else None,
              diverge_after=diverge_after if diverge_after > 0 else None)
    opts = {"--backend": backend, "--waveform": waveform}
    opts.update({"--diameter-mm": diameter_mm} if waveform == "circle" else {"--amplitude-mm": amplitude_mm})
    opts.update({"--frequency-hz": frequency_hz, "--law": law, "--loop-gain-factor": loop_gain_factor, "--seed": seed})
    if law == "constrained":        # every effective setting, so that resume names the one that differs
        opts.update({f"--constraint {k}": ("false" if v is None else v) for k, v in con_table.items()})
    elif law != "norm-optimal":
        opts.update({"--learning": learning, "--gain": gain, "--q-order": q_order, "--q-cutoff-hz": q_cut})
        if learning in ("phase-lead", "shaped"):
            opts["--lead"] = lead
    from nanopos.control.ilc.analysis import TRIAL_MODES, settling_time

    require(trial_mode in TRIAL_MODES, f"--trial-mode must be one of {', '.join(TRIAL_MODES)}, got '{trial_mode}'")
    kw.update(identity=_run_identity(sysd, ref, opts), trial_mode=trial_mode, settle_periods=settle_periods,
              settling_time_s=max(settling_time(R.system_loop(sysd, j, loop_gain_factor)[0]) for j in range(sysd.n_axes)),
              on_note=lambda m: typer.echo(f"nanopos: warning: {m}", err=True),
              axis_names=[a.name for a in sysd.axes] if two else None)
    import warnings

    with warnings.catch_warnings(record=True) as caught:     # the slow-settling warning: one stderr line
        warnings.simplefilter("always", RuntimeWarning)
        if resume:
            runner = IlcRun.resume(rig, ilc_law, log, iterations, **kw)
        else:
            runner = IlcRun(rig, ilc_law, ref, iterations, log=log, overwrite=force, warmup_iterations=1,
                            fade_in=True, **kw)
    # said once the run has ended (an error stays one line): after the results, or in the stop line
    slow = "; ".join(str(w.message) for w in caught)
    res = runner.run()
    rms_nm = (res.rms_error * 1e9).tolist()
    out = {"system": sysd.name, "loop_rate_hz": fs, "backend": backend, "waveform": waveform,
           "amplitude_mm": amplitude_mm, "frequency_hz": frequency_hz, "iterations": res.iterations,
           "stop_reason": res.stop_reason, "message": res.message, "rms_error_nm": rms_nm,
           "initial_rms_nm": rms_nm[0] if rms_nm else None, "final_rms_nm": rms_nm[-1] if rms_nm else None,
           "trial_mode": trial_mode, "settle_periods": settle_periods, "trial_warning": slow or None}
    active = [None] * (res.iterations - len(res.active)) + list(res.active)    # None: not run in this process
    if law == "constrained":
        if log is not None and res.iterations:           # a resumed run: the earlier iterations' flags are logged
            from nanopos.control.ilc.runner import read_log

            logged = read_log(log)
            if logged["constraint_active"] is not None:
                cols = logged["active_columns"]
                active = [[c for c, f in zip(cols, row) if f] for row in logged["constraint_active"][:res.iterations]]
        out["constraints"] = dict(con_table)
        out["active_columns"] = res.active_columns
        out["constraint_active"] = active    # per iteration: the limits active in the update that made its input
    if waveform == "circle" and res.iterations:
        rad = U.radial_error(np.zeros(2), res.last_output, diameter_mm * 0.5e-3)
        out["final_rms_radial_error_nm"] = float(np.sqrt(np.mean(rad ** 2)) * 1e9)
    if plot is not None:
        import nanopos.plot as nplot

        # RMS per iteration, error before/after, spectra; the first trial is in the log (if any)
        fig = nplot.ilc_run(log if log is not None and res.iterations else res, fs, title=f"{sysd.name}: {law} ILC")
        _save_plot(fig, plot)
        out["plot"] = str(plot)
    if json_out:
        emit_json(out)
    else:
        for j, v in enumerate(rms_nm):
            act = ""
            if law == "constrained" and j < len(active) and active[j] is not None:
                act = f"   active limits: {', '.join(active[j]) or 'none'}"
            typer.echo(f"iteration {j:3d}: RMS error {v:12.2f} nm{act}")
        if "final_rms_radial_error_nm" in out:
            typer.echo(f"RMS radial (contour) error, last iteration: {out['final_rms_radial_error_nm']:.2f} nm")
    if not res.completed and res.stop_reason != "interrupted":
        typer.echo(f"nanopos: stopped: {res.message}" + (f" ({slow})" if slow else ""), err=True)
        raise typer.Exit(3)
    if slow and not json_out:          # with --json the warning is the "trial_warning" key
        typer.echo(f"nanopos: warning: {slow}", err=True)


#: weights of `ilc run --law constrained` (rate_weight 1, as its norm-optimal law: smaller first steps,
#: so that the switch to the new input at the period boundary stays within the limits more often)
RUN_WEIGHTS = {"error_weight": 1.0, "input_weight": 0.0, "rate_weight": 1.0}


def _constrained_law(sysd, pairs: list[str] | None, ref, loop_gain_factor: float, trial_mode: str):
    """The ConstrainedIlc of ``ilc run --law constrained`` and its effective settings (limits x margin
    from the system, ``--constraint KEY=VALUE`` overrides, weights)."""
    from nanopos.control.ilc import io as IO
    from nanopos.control.ilc.constrained import ConstrainedIlc, constraints_from_system, system_paths
    from nanopos.control.ilc.io import quiet_paths

    table = {}
    for pair in pairs or []:
        key, sep, text = pair.partition("=")
        key, text = key.strip(), text.strip()
        require(sep and key and text, f"--constraint expects KEY=VALUE (e.g. command_max_v=4.5), got '{pair}'")
        require(key not in table, f"--constraint {key} given twice")
        if text.lower() == "false":
            table[key] = False
        else:
            try:
                table[key] = float(text)
            except ValueError:
                raise NanoposError(f"--constraint {key}: '{text}' is not a number (or false for no limit)") from None
    table = IO.check_constraints(table, "", "--constraint")
    over = {k: v for k, v in table.items() if k not in ("margin",) + tuple(IO.DEFAULT_WEIGHTS)}
    limits = constraints_from_system(sysd, table.get("margin", IO.DEFAULT_MARGIN), **over)
    weights = {k: table.get(k, v) for k, v in RUN_WEIGHTS.items()}
    law = ConstrainedIlc(quiet_paths(system_paths, sysd, loop_gain_factor), limits, np.asarray(ref, float),
                         boundary="pad" if trial_mode == "reset" else "periodic", **weights)
    effective = {**limits.as_dict(), **weights}
    return law, effective


@app.command("update")
def update(
    log: Annotated[Path, typer.Option(
        "--log", help="Recorded iteration: nanopos HDF5 log (last iteration), .mat or .csv.")],
    config: Annotated[Path, typer.Option("--config", help="ILC configuration TOML (see docs/ilc.md).")],
    out: Annotated[Path, typer.Option("--out", help="Where to write the next ILC input (CSV: t_s, u_m).")],
    force: Annotated[bool, typer.Option("--force", help="Overwrite --out if it exists.")] = False,
    max_input_mm: Annotated[float, typer.Option(
        "--max-input-mm", help="Refuse to write an ILC input larger than this \\[mm] (0 < value <= 1000).")] = 10.0,
    json_out: Annotated[bool, typer.Option("--json", help="Print a JSON summary.")] = False,
) -> None:
    """Offline ILC step for rigs with their own real-time loop: read one iteration, write u_next.

    Refuses recordings of the wrong length, with NaNs, or at a sample rate other than the config's.
    With law = "constrained" the step keeps the config's \\[constraints] limits (default: the
    system's x 0.9) and says which were active (also as comment lines in --out).
    Example: nanopos ilc update --log trial.mat --config ilc.toml --out u_next.csv
    """
    from nanopos.control.ilc import io as IO

    require(out.suffix.lower() == ".csv", f"--out writes CSV (t_s, u_m); give a name ending in .csv, got '{out.name}'")
    cfg = IO.load_config(config)
    rec = IO.read_recorded_iteration(log, cfg)
    if not rec.input_recorded:
        typer.echo(f"nanopos: note: {rec.source} has no ILC input column; assuming u = 0 "
                   "(right for the first iteration only)", err=True)
    import math

    require(math.isfinite(max_input_mm) and 0 < max_input_mm <= 1000,
            f"--max-input-mm must be in (0, 1000] mm, got {max_input_mm}")
    # the inputs are checked first, then --out, before the (possibly long) step
    require(not out.is_dir(), f"{out} is a folder; give --out a file name")
    require(not out.exists() or force, f"{out}: exists; pass --force to overwrite")
    u_next, step = IO.update_step(rec, cfg)
    peak = float(np.max(np.abs(u_next))) if np.all(np.isfinite(u_next)) else math.inf
    require(peak <= max_input_mm * 1e-3,
            f"the next ILC input would reach {peak * 1e3:.4g} mm, beyond --max-input-mm {max_input_mm:g} mm; "
            "nothing written (check the learning gain in the config)")
    notes, con = [], None          # other laws: the file as before (two comment lines)
    if step is not None:
        con = _step_summary(cfg.build_constraints(), step, cfg.weights())
        active = ", ".join(con["active_limits"]) or "none"
        used = ", ".join(f"{k} = {v:.6g}" for k, v in con["limits"].items() if v is not None and k != "margin")
        notes = [f"law = {cfg.law}", f"constrained step: {con['status']}; active limits: {active}",
                 f"limits (x margin {con['limits']['margin']:g}): {used}"]
    path = IO.write_input_csv(out, u_next, cfg.fs_hz, force, notes)
    summary = {"source": rec.source, "samples": int(u_next.size), "fs_hz": cfg.fs_hz, "law": cfg.law,
               "sample_rate_recorded": rec.fs_hz is not None, "input_recorded": rec.input_recorded,
               "error_rms_m": float(np.sqrt(np.mean(rec.error ** 2))),
               "u_next_rms_m": float(np.sqrt(np.mean(u_next ** 2))), "out": str(path)}
    if con is not None:
        summary["constrained"] = con
    if json_out:
        emit_json(summary)
    else:
        note = "" if rec.fs_hz is not None else " (no sample rate in the file: config's assumed)"
        typer.echo(f"read {u_next.size} samples from {rec.source}{note}; error RMS {summary['error_rms_m'] * 1e9:.2f} nm")
        if con is not None:
            typer.echo(f"constrained step ({con['status']}, {con['solve_s']:.3g} s): active limits: "
                       f"{', '.join(con['active_limits']) or 'none'}; predicted error RMS "
                       f"{con['predicted_error_rms_m'] * 1e9:.2f} nm")
        typer.echo(f"wrote {path} (u_next RMS {summary['u_next_rms_m'] * 1e9:.2f} nm)")


def _step_summary(limits, step, weights: dict) -> dict:
    """What a constrained step used and found, JSON-able: limits [SI], weights, active flags, margins."""
    lim = limits.as_dict()
    return {"status": step.status, "solve_s": float(step.solve_s), "limits": lim, "weights": dict(weights),
            "active": {k: bool(v) for k, v in step.active.items()},
            "active_limits": sorted(k for k, v in step.active.items() if v),
            # peak of each family over its limit as configured (the update keeps it <= margin)
            "peak_fraction_of_limit": {k: float((1.0 + v) * lim["margin"]) for k, v in step.violation.items()},
            "predicted_error_rms_m": float(np.sqrt(np.mean(np.square(step.predicted_error))))}


@app.command("config")
def config(
    template: Annotated[bool, typer.Option(
        "--template", help="Write an annotated configuration to start from.")] = False,
    out: Annotated[Path, typer.Option("--out", help="Where to write it (.toml).")] = Path("ilc.toml"),
    system: Annotated[str, typer.Option(
        "--system", help=SYSTEM_HELP + " Sets fs_hz and learning.loop.")] = "single-axis",
    frequency_hz: Annotated[float, typer.Option(
        "--frequency-hz", help="Reference frequency \\[Hz]: one period is one iteration.")] = 2.0,
    law: Annotated[str, typer.Option(
        "--law", help="The law line: classical, excess-zero, norm-optimal, gradient or "
        "constrained (writes the \\[constraints] table with the system's limits).")] = "classical",
    force: Annotated[bool, typer.Option("--force", help="Overwrite an existing --out.")] = False,
) -> None:
    """Write an ILC configuration template for `nanopos ilc update` (edit it for your rig).

    Example: nanopos ilc config --template --out ilc.toml --system my_stage.toml
    """
    import math

    from nanopos.control.ilc.io import LAWS, config_template
    from nanopos.fileio import write_text_atomic

    require(template, "nothing to do: pass --template to write a configuration template")
    require(law in LAWS, f"--law must be one of {', '.join(LAWS)}, got '{law}'")
    require(out.suffix == ".toml", f"--out must name a .toml file, got '{out}'")
    require(math.isfinite(frequency_hz) and frequency_hz > 0, f"--frequency-hz must be positive [Hz], got {frequency_hz}")
    sysd = _system(system, None)
    n_float = sysd.rate_hz / frequency_hz
    require(8 <= n_float <= 20_000_000, f"--frequency-hz {frequency_hz:g} gives {n_float:.3g} samples per period at "
                                        f"{sysd.rate_hz:g} Hz; allowed 8..2e7 (frequency {sysd.rate_hz / 2e7:g}.."
                                        f"{sysd.rate_hz / 8:g} Hz)")
    n = int(round(n_float))
    loop = sysd.name if is_bundled(system) else str(Path(system).resolve())
    limits = None
    if law == "constrained":
        from nanopos.control.ilc.constrained import constraints_from_system

        limits = constraints_from_system(sysd).as_dict()
    path = write_text_atomic(out, config_template(loop, sysd.rate_hz, n, law, limits), overwrite=force)
    typer.echo(f"wrote {path} ({sysd.name}: fs_hz = {sysd.rate_hz:g}, n_samples = {n})")
