"""``nanopos identify``: FRF estimation and transfer-function fitting (§3.2.1, §5.2).

    nanopos identify --on-twin single-axis --out p.toml --plot p.png
    nanopos identify --data rec.csv --input u --output y --fs 10000 --orders 2/5 --out p.toml
    nanopos identify excite chirp.csv --f-min 1 --f-max 1000 --bound-um 10
    nanopos identify show p.toml

Units at this edge: frequencies in Hz, displacement bound in um, delay in us; files and
the library are SI (input V, output m unless --output-scale says otherwise).
"""

from __future__ import annotations

import math
from enum import Enum
from pathlib import Path
from typing import Annotated

import numpy as np
import typer

from nanopos.cli.common import emit_json, is_tty
from nanopos.fileio import save_figure_atomic
from nanopos.errors import NanoposError

#: Smallest --u-max [V]: 1 uV, below any DAC's resolution.
MIN_U_MAX = 1e-6
#: Allowed --nmp-pair zero locations [rad/s].
NMP_PAIR_RANGE = (1e-3, 1e9)

app = typer.Typer(no_args_is_help=False, invoke_without_command=True,
                  context_settings={"help_option_names": ["-h", "--help"]},
                  help="System identification: excitation, FRF estimation, transfer-function fitting.")


class Estimator(str, Enum):
    auto = "auto"
    h1 = "h1"
    h2 = "h2"
    periodic = "periodic"
    three_point = "three-point"


class Method(str, Enum):
    sk = "sk"
    aaa = "aaa"
    best = "best"


class Sweep(str, Enum):
    logarithmic = "log"
    linear = "linear"


class Weights(str, Enum):
    auto = "auto"
    relative = "relative"
    uniform = "uniform"
    variance = "variance"
    coherence = "coherence"


def parse_orders(text: str | None) -> tuple[int, int] | None:
    """'2/5' -> (2, 5) (numerator/denominator degree)."""
    if text is None:
        return None
    parts = text.replace(",", "/").split("/")
    try:
        nb, na = (int(p) for p in parts)
    except ValueError:
        raise NanoposError(f"--orders must look like NB/NA (e.g. 2/5), got '{text}'") from None
    if nb < 0 or na < 1 or nb > na:
        raise NanoposError(f"--orders {text}: need 0 <= NB <= NA and NA >= 1")
    return nb, na


def parse_delay(text: str) -> float | str:
    """'estimate' or a delay in microseconds -> 'estimate' or seconds."""
    if text.strip().lower() == "estimate":
        return "estimate"
    try:
        v = float(text)
    except ValueError:
        raise NanoposError(f"--delay-us must be 'estimate' or a number of microseconds, got '{text}'") from None
    if not np.isfinite(v) or v < 0:
        raise NanoposError(f"--delay-us must be non-negative, got {text}")
    return v * 1e-6


def _progress():
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    return Progress(TextColumn("[bold]{task.description:<48}"), BarColumn(), TimeElapsedColumn(),
                    console=Console(stderr=True), transient=True, disable=not is_tty())


def _summary(fit, report) -> dict:
    from nanopos.identify.fit import modal_table

    def rows(roots):
        return [{"kind": m["kind"], "f_hz": m["f_hz"], "zeta": m["zeta"]} for m in modal_table(roots)]

    return {"method": fit.method, "orders": list(fit.orders), "delay_s": fit.delay_s,
            "dc_gain": fit.dc_gain(), "iterations": fit.iterations, "converged": fit.converged,
            "poles": rows(fit.poles()), "zeros": rows(fit.zeros()), "quality": report,
            "num": fit.num.tolist(), "den": fit.den.tolist()}


def _print_summary(summ: dict, header: str) -> None:
    from rich.console import Console
    from rich.table import Table

    def num(v, fmt: str, scale: float = 1.0) -> str:
        """A number, or words for a non-finite one (a pole at s = 0 gives an infinite DC gain)."""
        v = float(v)
        if math.isfinite(v):
            return format(v * scale, fmt)
        return "undefined" if math.isnan(v) else ("infinite" if v > 0 else "-infinite")

    con = Console()
    con.print(f"[bold]{header}[/bold]")
    dc = num(summ["dc_gain"], ".4g", 1e6)
    dc = f"{dc} um/V" if math.isfinite(summ["dc_gain"]) else f"{dc} (a pole at s = 0)"
    con.print(f"fit: {summ['method']}, orders {summ['orders'][0]}/{summ['orders'][1]}, "
              f"delay {summ['delay_s'] * 1e6:.1f} us, DC gain {dc}")
    t = Table("", "kind", "f [Hz]", "zeta [-]")
    for what in ("poles", "zeros"):
        for r in summ[what]:
            t.add_row(what[:-1], r["kind"], num(r["f_hz"], ".2f"), num(r["zeta"], ".4f"))
    con.print(t)
    q = Table("band [Hz]", "points", "median rel. err", "max rel. err", "RMS |.| err (dB)", "RMS phase err (deg)")
    for b in summ["quality"]:
        q.add_row(f"{b['band_hz'][0]:g}-{b['band_hz'][1]:g}", str(b["points"]), f"{b['median_rel_error']:.3g}",
                  f"{b['max_rel_error']:.3g}", f"{b['rms_mag_error_db']:.3g}", f"{b['rms_phase_error_deg']:.3g}")
    con.print(q)


def _check_frf_out(frf_out: Path | None, others, force: bool) -> None:
    """Refuse an unusable --frf-out before the (possibly long) identification."""
    if frf_out is None:
        return
    from nanopos.fileio import check_writable

    if frf_out.suffix.lower() != ".csv":
        raise NanoposError(f"--frf-out must end in .csv, got '{frf_out.name}'")
    check_writable(frf_out, force)
    if any(o is not None and o.resolve() == frf_out.resolve() for o in others):
        raise NanoposError("--frf-out names the same file as --out or --plot")


def _check_outputs(out: Path | None, plot: Path | None, force: bool) -> None:
    for p, what in ((out, "--out"), (plot, "--plot")):
        if p is None:
            continue
        if p.exists() and p.is_dir():
            raise NanoposError(f"{what} {p} is a folder; give a file name")
        if p.exists() and not force:
            raise NanoposError(f"{what} {p} exists; pass --force to overwrite it")
    if out is not None and out.suffix != ".toml":
        raise NanoposError(f"--out must end in .toml, got '{out.name}'")
    if plot is not None and plot.suffix.lower() not in (".png", ".pdf", ".svg"):
        raise NanoposError(f"--plot must end in .png, .pdf or .svg, got '{plot.name}'")


def _save_plot(fig, plot: Path, force: bool) -> None:
    save_figure_atomic(fig, plot, overwrite=True, dpi=110, bbox_inches="tight")


MAX_PER_DECADE = 1000          # log bins per decade (the FRF has at most a few 1e5 lines)
MAX_SEGMENT = 20_000_000       # samples: Welch segment / period (the twin's longest run)
MAX_SKIP = 10_000              # transient periods
SCALE_RANGE = (1e-15, 1e6)     # |--output-scale|: column unit to metres


def _check_numbers(f_min, f_max, fs, output_scale, bound_um, u_max, nmp_pair) -> None:
    """Refuse non-finite, degenerate or unbounded options of ``nanopos identify`` (one line each)."""
    from nanopos import validate as V

    V.positive("--f-min", f_min, "Hz", what="a frequency")
    V.positive("--f-max", f_max, "Hz", what="a frequency")
    if not f_min < f_max:
        raise NanoposError(f"need 0 < --f-min < --f-max, got {f_min:g} and {f_max:g} Hz")
    # --per-decade, --nperseg, --period-samples, --skip-periods, --seed: min/max of the options
    if fs is not None:
        V.in_range("--fs", fs, 1e-3, 1e9, "Hz", what="a sample rate")
    k = V.finite("--output-scale", output_scale)
    if not SCALE_RANGE[0] <= abs(k) <= SCALE_RANGE[1]:
        raise NanoposError(f"--output-scale must be a non-zero factor with {SCALE_RANGE[0]:g} <= |K| <= "
                           f"{SCALE_RANGE[1]:g} (column unit to metres), got {k:g}")
    V.positive("--bound-um", bound_um, "um", 1e4, "a displacement bound")
    if u_max is not None:   # below 1 uV the excitation is below any DAC resolution (and 5e-324 overflows)
        V.in_range("--u-max", u_max, MIN_U_MAX, np.inf, "V", what="an input amplitude")
    if nmp_pair is not None:
        V.in_range("--nmp-pair", nmp_pair, *NMP_PAIR_RANGE, "rad/s", what="a zero location")


def _dac_limit(system: str | None = None) -> tuple[float, str, float, int, str]:
    """(+-DAC range [V], where it comes from, loop rate [Hz], DAC bits, system name) of the system
    (default: single-axis)."""
    from nanopos.system import load_system

    s = load_system(system or "single-axis")
    q = s.electronics.quantity("dac_range")
    return (q.value, f"+-{q.value:g} V DAC range of system '{s.name}' (electronics.dac_range: {q.source})",
            s.rate_hz, int(s.electronics["dac_bits"]), s.name)


@app.callback(invoke_without_command=True)
def identify(
    ctx: typer.Context,
    data: Annotated[Path, typer.Option("--data", metavar="FILE",
                                       help="Recorded data: .csv (header row; '# fs = ...' line or a time column), "
                                            ".h5/.hdf5 or .mat, with input and output columns.")] = None,
    on_twin: Annotated[str, typer.Option(
        "--on-twin", metavar="single-axis|xy|SYSTEM.toml",
        help="Run a chirp experiment (§3.2.1) on the digital twin instead of reading data: "
             "single-axis, xy (Y axis) or a system file (its last axis).")] = None,
    input: Annotated[str, typer.Option(
        "--input", metavar="NAME", help="Input column/dataset/variable (plant input, V).")] = "u",
    output: Annotated[str, typer.Option(
        "--output", metavar="NAME", help="Output column (plant output, m; see --output-scale).")] = "y",
    reference: Annotated[str, typer.Option(
        "--reference", metavar="NAME",
        help="Reference column of a closed-loop record: the plant is estimated by the "
             "three-point method P = H_ry/H_ru.")] = None,
    fs: Annotated[float, typer.Option("--fs", metavar="HZ", help="Sample rate [Hz] (overrides the file's).")] = None,
    output_scale: Annotated[float, typer.Option(
        "--output-scale", metavar="K",
        help="Multiply the output column by K to get metres (1e-6 if it is in um); "
             f"{SCALE_RANGE[0]:g} <= |K| <= {SCALE_RANGE[1]:g}.")] = 1.0,
    estimator: Annotated[Estimator, typer.Option(
        "--estimator",
        help="FRF estimator for --data: h1/h2 (Welch), periodic (needs "
             "--period-samples), three-point (needs --reference); auto picks.")] = Estimator.auto,
    period_samples: Annotated[int, typer.Option(
        "--period-samples", metavar="N", min=2, max=MAX_SEGMENT,
        help="Samples per period of a periodic excitation (periodic estimator).")] = None,
    skip_periods: Annotated[int, typer.Option("--skip-periods", metavar="N", min=0, max=MAX_SKIP,
                                              help="Transient periods to discard.")] = 1,
    nperseg: Annotated[int, typer.Option("--nperseg", metavar="N", min=8, max=MAX_SEGMENT,
                                         help=f"Welch segment length (H1/H2), 8..{MAX_SEGMENT} samples.")] = None,
    orders: Annotated[str, typer.Option("--orders", metavar="NB/NA",
                                        help="Numerator/denominator degree, e.g. 2/5 (twin default: 2/5 single-axis as "
                                             "Eq. 3.1, 9/11 xy as Eq. 5.2).")] = None,
    nmp_pair: Annotated[float, typer.Option(
        "--nmp-pair", metavar="RAD_S",
        help="Fix a factor (s - a)/(s + a) in the model (Eq. 5.2 has a = 7500 rad/s; "
             "default for --on-twin xy).")] = None,
    delay_us: Annotated[str, typer.Option(
        "--delay-us", metavar="US|estimate",
        help="Fixed pure delay (us) of the model, or 'estimate' to search 0..10 samples.")] = "estimate",
    method: Annotated[Method, typer.Option("--method",
                                           help="sk: Levy + Sanathanan-Koerner (invfreqs-like); aaa: scipy AAA poles; "
                                                "best: both, keep the lower error.")] = Method.sk,
    weights: Annotated[Weights, typer.Option(
        "--weights",
        help="Fit weights: relative = 1/|H|^2, variance = 1/var(H) (periodic estimator), "
             "auto = variance when known, else relative.")] = Weights.auto,
    f_min: Annotated[float, typer.Option("--f-min", metavar="HZ", help="Lowest frequency used [Hz].")] = 1.0,
    f_max: Annotated[float, typer.Option("--f-max", metavar="HZ", help="Highest frequency used [Hz].")] = 1000.0,
    per_decade: Annotated[int, typer.Option(
        "--per-decade", metavar="N", min=0, max=MAX_PER_DECADE,
        help="Average the FRF into N log-spaced bins per decade before fitting: faster, "
             f"but biases poles by a few per cent (0: off, default; at most {MAX_PER_DECADE}).")] = 0,
    bound_um: Annotated[float, typer.Option(
        "--bound-um", metavar="UM",
        help="Twin: keep the stage within this displacement (um) (§3.2.1: 10).")] = 10.0,
    u_max: Annotated[float, typer.Option(
        "--u-max", metavar="V",
        help="Twin: largest input amplitude [V] (default 4 single-axis, 2 xy: within the "
             "drive's 25 V / 20 W limits).")] = None,
    sweep: Annotated[Sweep, typer.Option("--sweep", help="Twin: chirp sweep law.")] = Sweep.logarithmic,
    period_s: Annotated[float, typer.Option(
        "--period-s", metavar="S", help="Twin: chirp period (s) (resolution 1/S Hz).")] = 2.0,
    periods: Annotated[int, typer.Option(
        "--periods", metavar="N", min=1,
        help="Twin: averaged periods, plus one transient (default 4 chirp, 10 closed loop).")] = None,
    seed: Annotated[int, typer.Option("--seed", min=0, max=2**63 - 1, help="Twin: noise seed.")] = 0,
    closed_loop: Annotated[bool, typer.Option(
        "--closed-loop",
        help="Twin: identify with the loop closed (thesis controller), a multisine "
             "reference and the three-point method, instead of the open-loop chirp.")] = False,
    name: Annotated[str, typer.Option("--name", help="Name of the transfer function in the model TOML.")] = "fit",
    out: Annotated[Path, typer.Option(
        "--out", metavar="FILE.toml", help="Write the fitted model (nanopos TOML).")] = None,
    plot: Annotated[Path, typer.Option("--plot", metavar="FILE.png", help="Write a Bode plot of data and fit.")] = None,
    frf_out: Annotated[Path, typer.Option("--frf-out", metavar="FILE.csv",
                                          help="Also write the measured FRF (f_hz, re, im[, coherence]) for "
                                               "`nanopos control shape|analyze --frf`.")] = None,
    force: Annotated[bool, typer.Option("--force", help="Overwrite existing --out/--plot files.")] = False,
    as_json: Annotated[bool, typer.Option("--json", help="Print the result as JSON.")] = False,
) -> None:
    """Identify a plant from recorded data (--data) or on the digital twin (--on-twin): estimate the
    frequency response, fit a stable continuous-time transfer function (invfreqs-equivalent), report
    poles/zeros and the fit error per band, and optionally write the model TOML and a Bode plot."""
    if ctx.invoked_subcommand is not None:
        return
    if data is None and on_twin is None:
        typer.echo(ctx.get_help())
        raise typer.Exit(0)
    if data is not None and on_twin is not None:
        raise NanoposError("give either --data FILE or --on-twin SYSTEM, not both")
    orders_t = parse_orders(orders)
    delay = parse_delay(delay_us)
    if data is not None:                      # inputs first: a missing record is the first thing to say
        from nanopos.identify.io import check_recording_path

        check_recording_path(data)
    _check_outputs(out, plot, force)
    _check_frf_out(frf_out, (out, plot), force)
    _check_numbers(f_min, f_max, fs, output_scale, bound_um, u_max, nmp_pair)

    from nanopos.identify import experiment as ex
    from nanopos.identify.fit import fit_report, fit_tf, fit_with_delay_search, nmp_pair as _nmp
    from nanopos.identify.frf import log_bin

    known = _nmp(nmp_pair) if nmp_pair is not None else None
    reference_model = None
    excite_warns: list[str] = []
    with _progress() as prog:
        task = prog.add_task("starting", total=1.0)

        def say(msg: str, frac: float) -> None:
            prog.update(task, description=msg[:48], completed=frac)

        if on_twin is not None:
            from nanopos.sim import identification as twin_ident

            from nanopos.system import load_system

            system = on_twin.replace("_", "-") if on_twin.replace("_", "-") in ex.TWIN_SYSTEMS else on_twin
            thesis = system in ex.TWIN_SYSTEMS
            if not thesis and not system.endswith(".toml"):
                raise NanoposError(f"--on-twin must be single-axis, xy or a system .toml file, got '{on_twin}'")
            setup = ex.twin_setup(system) if thesis else twin_ident.system_setup(system)
            if closed_loop and not thesis:
                raise NanoposError("--closed-loop on the twin is available for the thesis stages only; "
                                   "identify a system file open loop")
            nb, na = orders_t or (setup["nb"], setup["na"])
            if periods is None:
                periods = 10 if closed_loop else 4
            if nmp_pair is None:
                known = setup["known"]
            if not (np.isfinite(period_s) and period_s > 0):      # --periods >= 1: min of the option
                raise NanoposError(f"--period-s must be a positive, finite duration [s], got {period_s:g}")
            if delay != "estimate" and delay >= period_s:
                raise NanoposError(f"--delay-us {delay_us} is not shorter than the chirp period ({period_s:g} s)")
            from nanopos.sim.twin import check_samples

            sysd = load_system(system)
            rate = sysd.rate_hz
            dac = sysd.electronics["dac_range"]
            if u_max is not None and u_max > dac:
                raise NanoposError(f"--u-max {u_max:g} V is above the +-{dac:g} V DAC range of system "
                                   f"'{sysd.name}' (electronics.dac_range)")
            if f_max >= rate / 2:
                raise NanoposError(f"--f-max {f_max:g} Hz must be below the twin's Nyquist frequency {rate / 2:g} Hz")
            check_samples((periods + 1) * period_s * rate, f"{periods + 1} periods of {period_s:g} s", rate)
            design = ex.ChirpDesign(f_min=f_min, f_max=f_max, method="logarithmic" if sweep == Sweep.logarithmic
                                    else "linear", period_s=period_s, n_periods=periods, bound_m=bound_um * 1e-6,
                                    u_max=setup["u_max"] if u_max is None else u_max)
            prior = setup["prior"]
            if not closed_loop:
                low = ex.chirp_dac_warning(design, lambda f: np.abs(prior(2j * np.pi * np.asarray(f))),
                                           int(sysd.electronics["dac_bits"]), dac, f"system '{sysd.name}'")
                excite_warns += [low] if low else []
            if closed_loop:
                res = twin_ident.identify_on_twin_closed_loop(system, seed, n_periods=periods, progress=say, f_min=f_min,
                                                      f_max=f_max, period_s=period_s, bound_m=0.7 * bound_um * 1e-6,
                                                      u_max=design.u_max, delay_s=delay, method=method.value)
                what = "closed-loop multisine"
            else:
                rig, rate = twin_ident.open_loop_rig(system, seed)
                say("designing the chirp", 0.05)
                res = ex.chirp_identification(rig, rate, nb, na, design,
                                              lambda f: np.abs(prior(2j * np.pi * np.asarray(f))), known, delay,
                                              method.value, per_decade, weights.value, progress=say)
                what = "chirp"
            frf, fit, report = res.frf, res.fit, res.report
            header = (f"twin {system}: {what} {f_min:g}-{f_max:g} Hz, peak displacement "
                      f"{res.peak_displacement_m * 1e6:.2f} um")
            reference_model = prior
            extra = {"twin": system, "seed": seed, "peak_displacement_m": res.peak_displacement_m,
                     "notes": res.notes}
            in_name, out_name = ("servo amplifier command", "stage position") if system == "single-axis" else \
                ("Y current driver command", "Y stage position")
        else:
            if orders_t is None:
                raise NanoposError("--orders NB/NA is required with --data (e.g. 2/5 as Eq. 3.1)")
            nb, na = orders_t
            from nanopos.identify.frf import (detect_period, h1_estimate, h2_estimate, periodic_estimate,
                                              three_point_estimate)
            from nanopos.identify.io import read_recording

            say(f"reading {data.name}", 0.05)
            rec = read_recording(data, input, output, reference, fs)
            if delay != "estimate" and delay >= rec.n / rec.fs:
                raise NanoposError(f"--delay-us {delay_us} is not shorter than the record ({rec.n / rec.fs:g} s)")
            y = rec.y * output_scale
            est = estimator.value
            choice = ""
            if period_samples is None and est in ("auto", "periodic") and not reference:
                # a periodic excitation: the period recorded in the file, else found by autocorrelation
                if rec.period_samples is not None:
                    period_samples, choice = rec.period_samples, (f"periodic excitation of {rec.period_samples} "
                                                                  "samples (period_samples recorded in the file)")
                else:
                    found = detect_period(rec.u, min_periods=skip_periods + 1)
                    if found is not None:
                        period_samples, choice = found, (f"periodic excitation of {found} samples "
                                                         "(detected by autocorrelation of the input)")
            if est == "auto":
                est = "three-point" if reference else ("periodic" if period_samples else "h1")
                choice = f"auto: {est}" + (f", {choice}" if choice and est == "periodic" else
                                           ("" if est != "h1" else ", no periodic excitation found"))
            say(f"estimating the FRF ({est})", 0.3)
            if est == "three-point":
                if rec.r is None:
                    raise NanoposError("--estimator three-point needs --reference NAME")
                frf = three_point_estimate(rec.r, rec.u, y, rec.fs, period_samples, skip_periods, nperseg)
            elif est == "periodic":
                if not period_samples:
                    raise NanoposError("--estimator periodic needs --period-samples N (the file records no period "
                                      "and none was found in the input)")
                frf = periodic_estimate(rec.u, y, rec.fs, period_samples, skip_periods)
            elif est == "h2":
                frf = h2_estimate(rec.u, y, rec.fs, nperseg)
            else:
                frf = h1_estimate(rec.u, y, rec.fs, nperseg)
            frf = frf.band(f_min, min(f_max, rec.fs / 2))
            frf_fit = log_bin(frf, per_decade) if per_decade else frf
            say("fitting the transfer function", 0.6)
            if delay == "estimate":
                fit = fit_with_delay_search(frf_fit, nb, na, 10.0 / rec.fs, method=method.value, known=known,
                                            weights=weights.value)
            else:
                fit = fit_tf(frf_fit, nb, na, method=method.value, known=known, delay_s=delay, weights=weights.value)
            report = fit_report(frf, fit)
            header = f"{data}: {rec.n} samples at {rec.fs:g} Hz, FRF by {frf.method}"
            extra = {"data": str(data), "fs_hz": rec.fs, "estimator": frf.method}
            if choice:
                extra["estimator_choice"] = choice
                header += f" ({choice})"
            in_name, out_name = input, output
        say("writing results", 0.95)
    from nanopos.identify.fit import fit_warnings

    warns = excite_warns + fit_warnings(frf, fit, report)
    summ = _summary(fit, report)
    written = []
    if frf_out is not None:
        from nanopos.control.frf_loop import write_frf_csv

        fs_meas = extra.get("fs_hz") or (rate if on_twin is not None else None)
        written.append(str(write_frf_csv(frf_out, frf, fs_hz=fs_meas, overwrite=force)))
    if out is not None:
        from nanopos.identify.io import write_model_toml

        extra.update({"f_band_hz": [f_min, f_max], "quality": report, "warnings": warns})
        write_model_toml(out, fit, name, input=in_name, output=out_name, extra=extra, overwrite=force,
                         source=f"nanopos identify ({fit.method})")
        written.append(str(out))
    if plot is not None:
        import nanopos.plot as nplot

        fig = nplot.frf(frf, fit, title=header, reference=reference_model,
                        reference_label=("thesis model (prior)" if on_twin in ("single-axis", "xy")
                                         else "prior model (the system's composed plant)"))
        _save_plot(fig, plot, force)
        written.append(str(plot))
    for w in warns:
        typer.echo(f"nanopos: warning: {w}", err=True)
    if as_json:
        emit_json({"summary": header, **summ, "warnings": warns, "written": written})
        return
    _print_summary(summ, header)
    for w in written:
        typer.echo(f"wrote {w}")


@app.command("excite")
def excite(
    out: Annotated[Path, typer.Argument(metavar="FILE.csv", help="CSV file to write (columns t (s), u [V]).")],
    kind: Annotated[str, typer.Option("--kind", help="chirp or multisine.")] = "chirp",
    f_min: Annotated[float, typer.Option("--f-min", metavar="HZ", help="Lowest frequency [Hz].")] = 1.0,
    f_max: Annotated[float, typer.Option("--f-max", metavar="HZ", help="Highest frequency [Hz].")] = 1000.0,
    fs: Annotated[float, typer.Option(
        "--fs", metavar="HZ", help="Sample rate [Hz] (default: the system's loop rate).")] = None,
    system: Annotated[str, typer.Option(
        "--system", metavar="FILE|NAME",
        help="System whose DAC range and loop rate apply (default single-axis).")] = None,
    period_s: Annotated[float, typer.Option("--period-s", metavar="S", help="Length of one period (s).")] = 2.0,
    periods: Annotated[int, typer.Option(
        "--periods", metavar="N", min=1, help="Number of periods (first one is transient).")] = 5,
    sweep: Annotated[Sweep, typer.Option("--sweep", help="Chirp sweep law.")] = Sweep.logarithmic,
    bound_um: Annotated[float, typer.Option(
        "--bound-um", metavar="UM",
        help="Schedule the chirp amplitude with a prior model to keep the stage within "
             "UM micrometres (needs --prior).")] = None,
    prior: Annotated[str, typer.Option(
        "--prior", metavar="single-axis|xy|FILE.toml",
        help="Prior model for amplitude scheduling: a thesis plant or a model TOML.")] = None,
    u_max: Annotated[float, typer.Option("--u-max", metavar="V", help="Largest amplitude [V] (multisine: RMS); the "
                                         "peak must stay within the system's DAC range (thesis: +-10 V).")] = 1.0,
    force: Annotated[bool, typer.Option("--force", help="Overwrite FILE.")] = False,
) -> None:
    """Write an excitation signal for a real rig: a periodic (optionally amplitude-scheduled) chirp or a
    Schroeder-phase multisine on exact FFT lines. Record u and y with it and run `nanopos identify --data`."""
    from nanopos.identify import excitation as exc
    from nanopos.identify.io import write_signal_csv

    if out.suffix.lower() != ".csv":
        raise NanoposError(f"excite writes CSV; FILE must end in .csv, got '{out.name}'")
    from nanopos import validate as V

    dac, dac_note, rate, dac_bits, sys_name = _dac_limit(system)
    fs = rate if fs is None else fs
    V.in_range("--u-max", u_max, MIN_U_MAX, np.inf, "V", what="an amplitude")
    if u_max > dac:
        raise NanoposError(f"--u-max {u_max:g} V is above the {dac_note}")
    if bound_um is not None:
        V.positive("--bound-um", bound_um, "um", 1e4, "a displacement bound")
    if not (np.isfinite(fs) and fs > 0):
        raise NanoposError(f"--fs must be a positive sample rate [Hz], got {fs}")
    if not (np.isfinite(period_s) and period_s > 0):      # --periods >= 1: min of the option
        raise NanoposError(f"--period-s must be a positive, finite duration [s], got {period_s:g}")
    from nanopos.sim.twin import check_samples

    check_samples(periods * period_s * fs, f"{periods} periods of {period_s:g} s", fs)
    n = int(round(period_s * fs))
    if kind == "chirp":
        amp = u_max
        if bound_um is not None:
            if prior is None:
                raise NanoposError("--bound-um needs --prior single-axis|xy|FILE.toml")
            G = _load_prior(prior)
            amp = exc.amplitude_schedule(lambda f: np.abs(G(2j * np.pi * np.asarray(f))), bound_um * 1e-6, u_max)
        _, u1 = exc.chirp_signal(f_min, f_max, n / fs, fs, amp, "logarithmic" if sweep == Sweep.logarithmic
                                 else "linear", taper_s=0.02 * period_s)
        low = exc.dac_step_warning(amp, f_min, f_max, dac_bits, dac, f"system '{sys_name}'",
                                   None if bound_um is None else bound_um * 1e-6)
        if low:
            typer.echo(f"nanopos: warning: {low}", err=True)
    elif kind == "multisine":
        lines = exc.multisine_lines(f_min, f_max, fs, n)
        u1 = exc.schroeder_multisine(lines, n, rms=u_max)
    else:
        raise NanoposError(f"--kind must be chirp or multisine, got '{kind}'")
    u = exc.repeat_periods(u1, periods)
    if float(np.max(np.abs(u))) > dac:
        raise NanoposError(f"the {kind} peaks at {float(np.max(np.abs(u))):.4g} V (crest factor "
                           f"{float(np.max(np.abs(u)) / u_max):.3g} times --u-max {u_max:g} V RMS), above the "
                           f"{dac_note}; lower --u-max")
    write_signal_csv(out, {"t": np.arange(u.size) / fs, "u": u}, fs, overwrite=force, period_samples=n)
    typer.echo(f"wrote {out}: {u.size} samples, {periods} periods of {n} (use --period-samples {n}), "
               f"peak {np.max(np.abs(u)):.4g} V")


def _load_prior(prior: str):
    """The prior plant [m/V] of ``excite --prior``: a thesis plant, a model file's only (or
    ``fit``) transfer function, or the composed plant of a system file's last axis."""
    from nanopos.plant import linear

    if prior == "single-axis":
        return linear.single_axis_plant()
    if prior == "xy":
        return linear.xy_plant()
    from nanopos.identify.io import read_model_toml
    from nanopos.validate import load_toml

    p = Path(prior)
    if p.suffix != ".toml":
        raise NanoposError(f"--prior must be single-axis, xy, a model file (.toml from `nanopos identify --out`) "
                           f"or a system file (.toml), got '{prior}'")
    doc = load_toml(p, "prior file")
    if "axis" in doc and "tf" not in doc:           # a system file: its composed plant (as --on-twin uses it)
        from nanopos.sim.identification import system_setup

        return system_setup(p)["prior"]
    tfs = doc.get("tf", {}) if isinstance(doc.get("tf", {}), dict) else {}
    if "fit" not in tfs and len(tfs) != 1:
        names = ", ".join(sorted(tfs)) or "none"
        raise NanoposError(f"--prior {p}: need a model file with one transfer function [tf.NAME] (or [tf.fit]) or a "
                           f"system file with [axis.*] tables; this file has transfer functions: {names}")
    tf, _, _ = read_model_toml(p, "fit" if "fit" in tfs else next(iter(tfs)))
    return tf


@app.command("show")
def show(
    model: Annotated[Path, typer.Argument(metavar="FILE.toml", help="Model written by `nanopos identify --out`.")],
    name: Annotated[str, typer.Option("--name", help="Transfer function name in the file.")] = "fit",
    as_json: Annotated[bool, typer.Option("--json", help="Print as JSON.")] = False,
) -> None:
    """Read back a fitted model TOML and print its poles, zeros and DC gain."""
    from nanopos.identify.fit import FitResult
    from nanopos.identify.io import read_model_toml

    tf, delay, info = read_model_toml(model, name)
    fit = FitResult(tf, delay, info.get("method", ""), tuple(info.get("orders", (0, 0))),
                    int(info.get("iterations", 0)), bool(info.get("converged", True)))
    summ = _summary(fit, info.get("quality", []))
    # read_model_toml checks the quality fields present (finite numbers); show needs all of them, in
    # both modes (--json accepts what the text mode accepts); a non-finite DC gain (a pole at s = 0) is JSON null
    from nanopos.identify.io import QUALITY_KEYS

    for band in summ["quality"]:
        missing = [k for k in QUALITY_KEYS if k not in band]
        if missing:
            raise NanoposError(f"{model}: [identify] quality band lacks {', '.join(missing)}")
    warns = [str(w) for w in info.get("warnings", [])] if isinstance(info.get("warnings", []), list) else []
    for w in warns:
        typer.echo(f"nanopos: warning: {w}", err=True)
    if as_json:
        emit_json({**summ, "warnings": warns})
        return
    _print_summary(summ, f"{model} [{name}]")
