"""``nanopos simulate single-axis|xy EXPERIMENT``: run an experiment on the digital twin.

Prints the metrics (or JSON with --json), saves an HDF5 log of the run (refusing to
overwrite without --force) and optionally a plot.  Lengths in metres, times in seconds.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from nanopos.cli.common import CONTROLLER_HELP, SET_HELP, SYSTEM_HELP, emit_json, is_bundled, load_cli_system
from nanopos.errors import NanoposError

app = typer.Typer(no_args_is_help=True, context_settings={"help_option_names": ["-h", "--help"]},
                  help="Run experiments on the digital twin: `simulate single-axis|xy EXP` (thesis stages) or "
                       "`simulate --system FILE EXP` (any stage).")


@app.callback()
def _group(ctx: typer.Context,
           system: Annotated[str, typer.Option("--system", metavar="FILE|NAME", help=SYSTEM_HELP)] = None,
           sets: Annotated[list[str], typer.Option("--set", metavar="KEY=VALUE", help=SET_HELP)] = None,
           controller: Annotated[Path, typer.Option("--controller", metavar="FILE", help=CONTROLLER_HELP)] = None) -> None:
    """Run experiments on the digital twin of a thesis stage or of a system file."""
    ctx.obj = {"system": system, "sets": sets or [], "controller": controller}


def _opts(ctx: typer.Context) -> dict:
    return ctx.obj if isinstance(ctx.obj, dict) else {"system": None, "sets": [], "controller": None}

SINGLE = ("hold", "step", "sine", "triangle", "chirp")
XY = ("hold", "step", "sine", "circle", "chirp")


def _auto(periods, frequency, kind) -> int:
    """``--periods``, or the fewest that measure after the fade-in (:func:`~nanopos.sim.experiments.steady_periods`)."""
    from nanopos.sim import experiments as ex

    if periods is not None:
        return periods
    if frequency is None or not frequency > 0:
        return 4                                # the experiment refuses the frequency in one line
    d = kind()
    return ex.steady_periods(frequency, d.fade_s, d.measure_periods)


def _experiment(name: str, allowed, amplitude, frequency, periods, duration, size, steps, diameter, dwell):
    from nanopos.sim import experiments as ex

    if name not in allowed:
        raise NanoposError(f"unknown experiment '{name}'; choose from {', '.join(allowed)}")
    import math

    for opt, v in (("--amplitude", amplitude), ("--frequency", frequency), ("--duration", duration),
                   ("--size", size), ("--diameter", diameter), ("--dwell", dwell)):
        if v is not None and not math.isfinite(v):        # refused even where this experiment ignores it
            raise NanoposError(f"{opt} must be a finite number, got {v}")
    if name == "hold":
        return ex.Hold(duration=2.0 if duration is None else duration)
    if name == "step":
        return ex.Step(size=size, n_steps=steps, dwell=dwell)
    if name == "sine":
        return ex.Sine(amplitude=amplitude, frequency=frequency, periods=_auto(periods, frequency, ex.Sine))
    if name == "triangle":
        return ex.BandLimitedTriangle(amplitude=amplitude, frequency=frequency,
                                      periods=_auto(periods, frequency, ex.BandLimitedTriangle))
    if name == "circle":
        return ex.Circle(diameter=diameter, frequency=frequency, periods=_auto(periods, frequency, ex.Circle))
    # --amplitude is the chirp's command amplitude [V] here; the experiment and the twin's
    # limit check refuse what the DAC/driver cannot do (no silent substitution)
    return ex.Chirp(amplitude=amplitude, duration=4.0 if duration is None else duration)


def _run(exp, twin):
    """Run ``exp`` on ``twin``; limit warnings (--on-limit warn) become one ``nanopos: warning:`` line each."""
    import warnings

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", RuntimeWarning)
        result = exp.run(twin)
    said = [str(w.message).splitlines()[0] for w in caught]
    for m in said:
        typer.echo(f"nanopos: warning: {m}", err=True)
    result.warnings = said          # also in --json (key "warnings")
    return result


def _axis_inputs(result, axis_names: list[str]) -> None:
    """Make the stepped ``axis`` of ``result.inputs`` readable: dropped on a one-axis twin (where
    it means nothing), named next to its index on a two-axis one (0: the first axis, 1: the second)."""
    inputs = result.inputs
    if "axis" not in inputs:
        return
    if len(axis_names) < 2:
        del inputs["axis"]
    elif 0 <= int(inputs["axis"]) < len(axis_names):
        items = list(inputs.items())
        k = [key for key, _ in items].index("axis")
        items.insert(k + 1, ("axis_name", axis_names[int(inputs["axis"])]))
        result.inputs = dict(items)


def _set_hint(rerun: str, checks_off: list[str], system_file: bool) -> str:
    """The ``not checked`` line: the ratings left out and the command (``rerun``, with ``{set}``
    where the option goes) that adds one; ``system_file``: also point to the user's file."""
    key = checks_off[0] if checks_off else "KEY"
    where = "in the system file or " if system_file else ""
    return (f"  not checked (no rating in the system): {', '.join(checks_off)}; add one {where}"
            f"with `{rerun.format(set=f'--set {key}=VALUE')}` (SI units)")


def _finish(result, twin_name: str, attrs: dict, log: Path | None, force: bool, as_json: bool, plot: Path | None,
            rerun: str = "nanopos simulate {set} EXPERIMENT", axis_names: list[str] | None = None,
            system_file: bool = False):
    """Save, plot and print a run.  ``rerun`` is the command that ran it with ``{set}`` where a
    ``--set KEY=VALUE`` goes; ``axis_names`` the twin's axes (for the step's ``axis`` input);
    ``system_file``: the twin is of the user's system file (not a bundled stage)."""
    from nanopos.sim.log import save_hdf5

    _check_outputs(log, plot, force)
    _axis_inputs(result, axis_names or [""])
    saved = None
    if log is not None:
        saved = save_hdf5(log, result, attrs, force=force)
    if plot is not None:
        _plot(result, plot)
    # inputs: the experiment's own parameters (keys end in their unit); settings: the twin's
    # options; metrics over the measured window; limits over the whole run
    out = {"twin": twin_name, "experiment": result.name, "inputs": result.inputs, "settings": attrs,
           "metrics": result.metrics, "notes": result.notes, "warnings": getattr(result, "warnings", []),
           "limits": result.record.limits, "log": str(saved) if saved else None}
    if as_json:
        emit_json(out)
        return
    typer.echo(f"{twin_name} / {result.name}:")
    shown = ", ".join(f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}"
                      for k, v in result.inputs.items() if k != "experiment")
    typer.echo(f"  inputs: {shown}")
    for k, v in result.metrics.items():
        typer.echo(f"  {k:<26} {_fmt(k, v)}")
    for note in result.notes:
        typer.echo(f"  note: {note}")
    lim = result.record.limits
    typer.echo(f"  {'peak command':<26} {lim['peak_command_v']:.3f} V   peak drive {lim['peak_voltage_v']:.2f} V   "
               f"whole-run mean power {lim['run_mean_power_w']:.3f} W (most loaded axis)")
    for p in lim.get("exceeded", []):
        typer.echo(f"  LIMIT: {p}")
    if lim.get("checks_off"):
        typer.echo(_set_hint(rerun, list(lim["checks_off"]), system_file))
    if saved:
        typer.echo(f"log: {saved}")


_PLOT_FORMATS = ("png", "pdf", "svg", "svgz", "eps", "ps", "jpg", "jpeg", "tif", "tiff", "webp")


def _check_outputs(log: Path | None, plot: Path | None, force: bool) -> None:
    """Refuse unusable --log/--plot paths before the (possibly long) run, not after it."""
    from nanopos.fileio import check_writable

    if log is not None:
        check_writable(log, force)
    if plot is not None:
        check_writable(plot, force)
        ext = plot.suffix.lstrip(".").lower()
        if ext not in _PLOT_FORMATS:
            raise NanoposError(f"--plot {plot}: unknown image format '{ext or '(none)'}'; "
                               f"use one of {', '.join(_PLOT_FORMATS)}")
    if log is not None and plot is not None and log.resolve() == plot.resolve():
        raise NanoposError("--log and --plot name the same file")


def _fmt(k: str, v: float) -> str:
    import math

    if not math.isfinite(v):
        return "not reached" if k == "settling_time_s" else ("not resolved" if k == "overshoot_m" else f"{v}")
    if k.endswith("_m"):
        a = abs(v)
        if a < 1e-6:
            return f"{v * 1e9:.3f} nm"
        if a < 1e-3:
            return f"{v * 1e6:.3f} um"
        return f"{v * 1e3:.4f} mm"
    if k.endswith("_s"):
        return f"{v * 1e3:.2f} ms"
    if k.endswith("_w"):
        return f"{v:.4g} W"
    if k.endswith("_v"):
        return f"{v:.4g} V"
    if k.endswith("_db"):
        return f"{v:.2f} dB"
    return f"{v:.6g}"


def _plot(result, path: Path) -> None:
    from nanopos.fileio import save_figure_atomic

    save_figure_atomic(_figure(result), path, overwrite=True, dpi=100, bbox_inches="tight")


def _figure(result):
    """Figure of a run (:func:`nanopos.plot.record`): reference, position, error, actuator signals, limits."""
    import nanopos.plot as nplot

    return nplot.record(result, limits=True)


# Options shared by the experiment commands (Annotated types; each command gives the default after `=`)
_Amplitude = Annotated[float, typer.Option("--amplitude",
                                           help="Amplitude \\[m] (sine/triangle) or chirp amplitude \\[V].")]
_Frequency = Annotated[float, typer.Option("--frequency", help="Frequency \\[Hz] of sine/triangle/circle.")]
_Periods = Annotated[Optional[int], typer.Option(
    "--periods", min=1, help="Periods to run (the last one is measured); default: the fewest (at least 4) "
    "that end after the 0.5 s fade-in, so the measured period is steady state.")]
_Duration = Annotated[float, typer.Option("--duration", help="Duration \\[s] of hold/chirp (default 2 s / 4 s).")]
_Size = Annotated[float, typer.Option("--size", help="Step size \\[m] (thesis: 2e-3 and 20e-9; XY 1.5e-3).")]
_Steps = Annotated[int, typer.Option("--steps", min=1, help="Number of steps.")]
_Dwell = Annotated[float, typer.Option("--dwell", help="Time at each step level \\[s].")]
_Seed = Annotated[int, typer.Option("--seed", help="Random seed (noise streams).")]
_Fidelity = Annotated[str, typer.Option("--fidelity", help="'full' (physical/nonlinear) or 'linear' (identified TF).")]
_NoNoise = Annotated[bool, typer.Option("--no-noise", help="Switch off amplifier noise and encoder jitter.")]
_Delay = Annotated[bool, typer.Option("--delay", help="Add one sample of computation delay.")]
_OnLimit = Annotated[str, typer.Option("--on-limit",
                                       help="What to do when a limit is exceeded: raise, warn, ignore.")]
_Log = Annotated[Path, typer.Option("--log", help="HDF5 log file (default: sim-<twin>-<experiment>.h5).")]
_NoLog = Annotated[bool, typer.Option("--no-log", help="Do not write an HDF5 log.")]
_Force = Annotated[bool, typer.Option("--force", help="Overwrite existing log/plot files.")]
_Json = Annotated[bool, typer.Option("--json", help="Print the result as JSON.")]
_Plot = Annotated[Path, typer.Option("--plot", help="Save a plot of reference, position, error and the actuator "
                                     "signals with their limits to FILE (png, pdf, svg).")]


@app.command("single-axis")
def single_axis(
    ctx: typer.Context,
    experiment: Annotated[str, typer.Argument(help=f"One of: {', '.join(SINGLE)}.")],
    amplitude: _Amplitude = 4e-3, frequency: _Frequency = 2.0, periods: _Periods = None,
    duration: _Duration = None, size: _Size = 2e-3, steps: _Steps = 2,
    dwell: _Dwell = 0.5, seed: _Seed = 0, fidelity: _Fidelity = "full",
    feedforward: Annotated[bool, typer.Option(
        "--feedforward", help="Apply F(s) of Eq. (3.4) to the reference.")] = False,
    eddy: Annotated[bool, typer.Option(
        "--eddy", help="Add the explicit aluminium-bobbin eddy-current shell (Fig. 2.20).")] = False,
    mma: Annotated[str, typer.Option(
        "--mma",
        help="K_t(x)/reluctance-force shape: parametric (twin.toml), thesis or fe (nanopos.actuator).")] = "parametric",
    thd: Annotated[str, typer.Option(
        "--thd", help="Driver THD calibration: appendix_b (-87 dB) or ch3 (-90 dB).")] = "appendix_b",
    no_noise: _NoNoise = False, delay: _Delay = False, on_limit: _OnLimit = "raise",
    log: _Log = None, no_log: _NoLog = False, force: _Force = False,
    as_json: _Json = False, plot: _Plot = None,
) -> None:
    """Single-axis rig of Chapter III: P(s)/physical plant, C(s), optional F(s), voltage-mode driver.

    Example: nanopos simulate single-axis sine --amplitude 4e-3 --frequency 2 --feedforward --json
    """
    from nanopos.sim import SingleAxisTwin

    exp = _experiment(experiment, SINGLE, amplitude, frequency, periods, duration, size, steps, None, dwell)
    log = None if no_log else (log or Path(f"sim-single-axis-{experiment}.h5"))
    _check_outputs(log, plot, force)
    o = _opts(ctx)
    if not is_bundled(o["system"]):
        raise NanoposError("`simulate single-axis` runs the thesis stage; for a system file use "
                           "`nanopos simulate --system FILE EXPERIMENT`")
    twin = SingleAxisTwin(seed=seed, fidelity=fidelity, eddy=eddy, mma=mma, noise=not no_noise, feedforward=feedforward,
                          delay=delay, thd=thd, on_limit=on_limit,
                          system=load_cli_system(None, o["sets"], "single-axis", o["controller"]))
    result = _run(exp, twin)
    attrs = {"twin": "single-axis", "fidelity": fidelity, "seed": seed, "feedforward": feedforward,
             "eddy": eddy, "mma": mma, "noise": not no_noise, "delay": delay}
    _finish(result, "single-axis", attrs, log, force, as_json, plot,
            rerun=f"nanopos simulate {{set}} single-axis {experiment}", axis_names=["x"])


@app.command("xy")
def xy(
    ctx: typer.Context,
    experiment: Annotated[str, typer.Argument(help=f"One of: {', '.join(XY)}.")],
    amplitude: Annotated[float, typer.Option(
        "--amplitude", help="Amplitude \\[m] of a Y sine or chirp amplitude \\[V].")] = 1e-3,
    frequency: Annotated[float, typer.Option("--frequency", help="Frequency \\[Hz] of sine/circle.")] = 1.0,
    periods: _Periods = None, duration: _Duration = None,
    size: Annotated[float, typer.Option("--size", help="Y step size \\[m] (Fig. 5.8: 1.5e-3 and 20e-9).")] = 1.5e-3,
    steps: _Steps = 2, dwell: _Dwell = 0.5,
    diameter: Annotated[float, typer.Option("--diameter", help="Circle diameter \\[m] (§5.2: 5e-3).")] = 5e-3,
    coupling: Annotated[float, typer.Option(
        "--coupling", help="Cross-axis coupling \\[rad] of the linear/full "
                                 "twins (default 0.01; needs --fidelity linear or full: the "
                                 "physics twin takes it from the mechanism).")] = None,
    seed: _Seed = 0,
    fidelity: Annotated[str, typer.Option(
        "--fidelity",
        help="'physics' (default: the Ch. IV mechanism + voice coils + current drive, "
             "linearised at the run's mean X-Y position, with the probe, distortion and "
             "disturbances of the system file), 'linear' (Eq. 5.2 per axis + assumed "
             "coupling, the twin before issue 11) or 'full' (Eq. 5.2 + probe + distortion: "
             "the twin of `nanopos reproduce`); see docs/twin.md.")] = "physics",
    no_noise: _NoNoise = False,
    delay: _Delay = False, on_limit: _OnLimit = "raise", log: _Log = None,
    no_log: _NoLog = False, force: _Force = False, as_json: _Json = False,
    plot: _Plot = None,
) -> None:
    """XY rig of Chapter V: the Ch. IV mechanism + voice coils (or Eq. 5.2 per axis, --fidelity linear|full), C_yy per axis.

    Physics twin: linearised at the run's mean; warns where the path reaches an unstable loop (~2.8 mm out on an axis).

    Example: nanopos simulate xy circle --diameter 2e-3 --frequency 1 --json
    """
    from nanopos.sim import XYTwin

    exp = _experiment(experiment, XY, amplitude, frequency, periods, duration, size, steps, diameter, dwell)
    log = None if no_log else (log or Path(f"sim-xy-{experiment}.h5"))
    _check_outputs(log, plot, force)
    o = _opts(ctx)
    if not is_bundled(o["system"]):
        raise NanoposError("`simulate xy` runs the thesis stage; for a system file use "
                           "`nanopos simulate --system FILE EXPERIMENT`")
    twin = XYTwin(seed=seed, fidelity=fidelity, noise=not no_noise, delay=delay, coupling=coupling, on_limit=on_limit,
                  system=load_cli_system(None, o["sets"], "xy", o["controller"]))
    result = _run(exp, twin)
    attrs = {"twin": "xy", "fidelity": fidelity, "seed": seed, "noise": not no_noise, "delay": delay,
             "coupling": twin.plant.info["coupling"]}
    _finish(result, "xy", attrs, log, force, as_json, plot, rerun=f"nanopos simulate {{set}} xy {experiment}",
            axis_names=["x", "y"])


_GENERIC = ("hold", "step", "sine", "triangle", "circle", "chirp")


def _system_experiment(ctx: typer.Context, name: str, amplitude: float, frequency: float, periods: int,
                       duration: float | None, size: float, steps: int, dwell: float, diameter: float, seed: int,
                       plant: str, no_noise: bool, on_limit: str, log: Path | None, no_log: bool, force: bool,
                       as_json: bool, plot: Path | None) -> None:
    """Run experiment ``name`` on the twin of the ``--system`` file (any stage)."""
    from nanopos.sim.twin import StageTwin

    o = _opts(ctx)
    if o["system"] is None:
        raise NanoposError(f"`simulate {name}` needs --system FILE before it (or use `simulate single-axis|xy {name}`)")
    sysd = load_cli_system(o["system"], o["sets"], "single-axis", o["controller"])
    allowed = XY if sysd.n_axes == 2 else SINGLE
    exp = _experiment(name, allowed, amplitude, frequency, periods, duration, size, steps, diameter, dwell)
    log = None if no_log else (log or Path(f"sim-{sysd.name}-{name}.h5"))
    _check_outputs(log, plot, force)
    twin = StageTwin(sysd, seed=seed, plant=plant, noise=not no_noise, on_limit=on_limit)
    result = _run(exp, twin)
    attrs = {"twin": "system", "system": sysd.name, "system_file": sysd.path, "plant": plant, "seed": seed,
             "noise": not no_noise, "overrides": ";".join(o["sets"]),
             "controller_file": str(o["controller"] or "")}
    own = not is_bundled(o["system"])
    _finish(result, sysd.name, attrs, log, force, as_json, plot,
            rerun=f"nanopos simulate --system {_shell_word(str(o['system']))} {{set}} {name}",
            axis_names=[a.name for a in sysd.axes], system_file=own)


def _shell_word(text: str) -> str:
    """``text`` quoted for a shell where it needs it (a path with spaces)."""
    import shlex

    return shlex.quote(text)


def _make_generic(name: str):
    def command(
        ctx: typer.Context,
        amplitude: Annotated[float, typer.Option(
            "--amplitude", help="Amplitude \\[m] (sine/triangle) or chirp amplitude \\[V].")] = 1e-3,
        frequency: Annotated[float, typer.Option("--frequency", help="Frequency \\[Hz] of sine/triangle/circle.")] = 1.0,
        periods: _Periods = None, duration: _Duration = None,
        size: Annotated[float, typer.Option("--size", help="Step size \\[m].")] = 1e-4,
        steps: _Steps = 2, dwell: _Dwell = 0.5,
        diameter: Annotated[float, typer.Option("--diameter", help="Circle diameter \\[m] (two-axis systems).")] = 1e-3,
        seed: _Seed = 0,
        plant: Annotated[str, typer.Option("--plant", help="auto (identified model where the system gives one, "
                                                                   "else physics), physics or identified.")] = "auto",
        no_noise: _NoNoise = False, on_limit: _OnLimit = "raise", log: _Log = None,
        no_log: _NoLog = False, force: _Force = False, as_json: _Json = False,
        plot: _Plot = None,
    ) -> None:
        _system_experiment(ctx, name, amplitude, frequency, periods, duration, size, steps, dwell, diameter, seed,
                           plant, no_noise, on_limit, log, no_log, force, as_json, plot)

    command.__doc__ = (f"'{name}' on the twin of the --system file.\n\n"
                       f"Example: nanopos simulate --system my_stage.toml {name} --json")
    return command


for _name in _GENERIC:
    app.command(_name)(_make_generic(_name))
