"""``nanopos control``: loop-shaping design and loop analysis on measured FRFs or system plants.

    nanopos control shape --frf plant.csv --crossover 240 --phase-margin 43 --gain-margin 9 \\
        --out controller.toml --plot loop.png
    nanopos control shape --system single-axis --crossover 240 --phase-margin 43 --notch 337,-30,0.4
    nanopos control analyze --frf plant.csv --controller controller.toml --plot loop.png
    nanopos control analyze --system xy --json

Units at this edge: frequencies in Hz, angles in degrees, gains in dB; the FRF in m/V and
controllers in V/m (SI).  FRF CSV: ``f_hz, re, im[, coherence][, variance]`` with a
``# fs = ...`` line (see :mod:`nanopos.control.frf_loop`).
"""

from __future__ import annotations

import math
from enum import Enum
from pathlib import Path
from typing import Annotated

import numpy as np
import typer

from nanopos.cli.common import SET_HELP, SYSTEM_HELP, emit_json
from nanopos.errors import NanoposError

app = typer.Typer(no_args_is_help=True, context_settings={"help_option_names": ["-h", "--help"]},
                  help="Controller design and loop analysis on measured FRFs.")

MAX_DELAY_SAMPLES = 100
MAX_NOTCHES = 16


class Domain(str, Enum):
    s = "s"
    z = "z"


class PlantSource(str, Enum):
    auto = "auto"
    physics = "physics"
    identified = "identified"


# --------------------------------------------------------------------------- option parsing
def parse_notch(text: str) -> dict:
    """'337' / '337,-30' / '337,30,0.4' -> notch arguments (depth in dB, either sign = attenuation)."""
    parts = [p.strip() for p in text.split(",")]
    try:
        vals = [float(p) for p in parts]
    except ValueError:
        raise NanoposError(f"--notch must be HZ[,DEPTH_DB[,WIDTH]] (e.g. 337,-30,0.4), got '{text}'") from None
    if not 1 <= len(vals) <= 3 or not all(math.isfinite(v) for v in vals):
        raise NanoposError(f"--notch must be HZ[,DEPTH_DB[,WIDTH]] with finite numbers, got '{text}'")
    if not 1e-3 <= vals[0] <= 1e7:
        raise NanoposError(f"--notch frequency must be in [0.001, 1e+07] Hz, got {vals[0]:g}")
    out = {"f_hz": vals[0]}
    if len(vals) > 1:
        if not 0 < abs(vals[1]) <= 120:
            raise NanoposError(f"--notch depth must be an attenuation of 0 < |DEPTH| <= 120 dB, got {vals[1]:g}")
        out["depth_db"] = -abs(vals[1])
    if len(vals) > 2:
        if not 0 < vals[2] <= 2:
            raise NanoposError(f"--notch width must be a relative -3 dB width in (0, 2], got {vals[2]:g}")
        out["width"] = vals[2]
    return out


def parse_auto_hz(text: str, option: str):
    """'auto' -> "auto", 'none'/'0' -> None, a number -> Hz (> 0)."""
    t = text.strip().lower()
    if t == "auto":
        return "auto"
    if t in ("none", "0", "off"):
        return None
    try:
        v = float(t)
    except ValueError:
        raise NanoposError(f"{option} must be a frequency in Hz, 'auto' or 'none', got '{text}'") from None
    if not (math.isfinite(v) and 1e-3 <= v <= 1e7):
        raise NanoposError(f"{option} must be a frequency in [0.001, 1e+07] Hz, 'auto' or 'none', got '{text}'")
    return v


def parse_waterbed(text: str | None):
    """'F1,FC,K' -> (f1 [Hz], fc [Hz], k) or None."""
    if text is None:
        return None
    try:
        f1, fc, k = (float(p) for p in text.split(","))
    except ValueError:
        raise NanoposError(f"--waterbed must be F1_HZ,FC_HZ,K (e.g. 20,1000,1), got '{text}'") from None
    if not (0 < f1 < fc and math.isfinite(fc) and math.isfinite(k) and k > 0):
        raise NanoposError(f"--waterbed needs 0 < F1 < FC [Hz] and K > 0, got '{text}'")
    return f1, fc, k


def _check_numbers(fs, crossover=None, phase_margin=None, gain_margin=None, max_s_peak=None,
                   max_hf_gain=None) -> None:
    from nanopos import validate as V

    if fs is not None:
        V.in_range("--fs", fs, 1.0, 1e9, "Hz", what="a loop rate")
    if crossover is not None:
        V.positive("--crossover", crossover, "Hz", 1e7, "a crossover frequency")
    if phase_margin is not None:
        V.in_range("--phase-margin", phase_margin, 0.0, 90.0, "deg", what="a phase margin", lo_open=True,
                   hi_open=True)
    if gain_margin is not None:
        V.positive("--gain-margin", gain_margin, "dB", 60.0, "a gain margin")
    if max_s_peak is not None:
        V.positive("--max-s-peak", max_s_peak, "dB", 40.0, "a |S| peak limit")
    if max_hf_gain is not None:
        V.in_range("--max-hf-gain", max_hf_gain, -40.0, 120.0, "dB", what="a high-frequency gain limit")


def _check_outputs(out: Path | None, plot: Path | None, force: bool) -> None:
    from nanopos.plotting import check_figure_path

    if out is not None:
        if out.suffix != ".toml":
            raise NanoposError(f"--out must end in .toml, got '{out.name}'")
        if out.is_dir():
            raise NanoposError(f"--out {out} is a folder; give a file name")
        if out.exists() and not force:
            raise NanoposError(f"--out {out} exists; pass --force to overwrite it")
    if plot is not None:
        check_figure_path(plot, force)


# --------------------------------------------------------------------------- plant and controller
def _plant(frf: Path | None, system: str | None, sets, axis: str | None, source: PlantSource, fs, delay):
    """(plant, loop rate [Hz] or None, delay [samples], description, System or None)."""
    if (frf is None) == (system is None):
        raise NanoposError("give the plant as either --frf FILE.csv or --system FILE|single-axis|xy")
    if frf is not None:
        if sets or axis is not None:
            raise NanoposError("--set and --axis apply to --system, not to --frf")
        from nanopos.control.frf_loop import read_frf_csv

        data = read_frf_csv(frf, fs)
        f = data.frf.f_hz
        rate = data.fs_hz
        if delay and rate is None:
            raise NanoposError("--delay-samples needs the loop rate: give --fs HZ or a '# fs = HZ' line in the "
                               "FRF file")
        return (data, rate, 0 if delay is None else delay,
                f"FRF {frf.name} ({f.size} points, {f[0]:g}-{f[-1]:g} Hz)", None)
    from nanopos.cli.common import load_cli_system
    from nanopos.plant import compose

    s = load_cli_system(system, sets, "single-axis")
    ax = s.axis(axis if axis is not None else 0)
    j = [a.name for a in s.axes].index(ax.name)
    P = compose.axis_plant(s, j, source.value)
    rate = s.rate_hz if fs is None else fs
    d = int(round(s.loop["delay_samples"])) if delay is None else delay
    return P, rate, d, f"system {s.name} axis {ax.name} plant ({source.value})", s


def _check_crossover(P, rate, crossover: float) -> None:
    from nanopos.control.frf_loop import FrfData

    if rate is not None and crossover >= 0.45 * rate:
        raise NanoposError(f"--crossover must be below 0.45 x the loop rate ({0.45 * rate:g} Hz for {rate:g} Hz), "
                           f"got {crossover:g} Hz")
    if isinstance(P, FrfData) and not P.frf.f_hz[0] < crossover < P.frf.f_hz[-1]:
        raise NanoposError(f"--crossover must lie inside the FRF's band {P.frf.f_hz[0]:g}-{P.frf.f_hz[-1]:g} Hz, "
                           f"got {crossover:g} Hz")


def _controller(path: Path | None, system, rate):
    """(python-control controller, description) from --controller or the system's own."""
    from nanopos.control import shaping as sh

    if path is not None:
        from nanopos.system.loader import check_controller_rate

        spec = sh.read_controller_file(path)
        check_controller_rate(path, spec, rate)
        return sh.controller_lti(spec, rate), f"controller {path.name} ({spec.kind}, {spec.domain} domain)"
    if system is None:
        raise NanoposError("--controller FILE is required with --frf (a controller file from `nanopos control "
                           "shape` or any [controller] table in the system filter format)")
    from nanopos.plant import compose

    s, j = system
    a = s.axes[j]
    return compose.lti(a.controller, s.dt, "ss", f"axis.{a.name}.controller"), f"system controller axis {a.name}"


# --------------------------------------------------------------------------- output
def _clean(v):
    """JSON-safe copy: non-finite floats -> None, numpy -> Python."""
    if isinstance(v, dict):
        return {k: _clean(x) for k, x in v.items()}
    if isinstance(v, (list, tuple, np.ndarray)):
        return [_clean(x) for x in v]
    if isinstance(v, (float, np.floating)):
        return float(v) if math.isfinite(v) else None
    if isinstance(v, np.integer):
        return int(v)
    if isinstance(v, np.bool_):
        return bool(v)
    return v


def _hz_list(xs, n: int = 6) -> str:
    xs = list(xs)
    txt = ", ".join(f"{x:.1f}" for x in xs[:n])
    return txt + (f" ... ({len(xs)} in all)" if len(xs) > n else "")


def _at(x) -> str:
    return f" at {x:.1f} Hz" if math.isfinite(x) else ""


def gain_margin_lines(a: dict) -> list[str]:
    """The upper (gain increase) and lower (gain reduction) gain margins, each on its own labelled line.

    The one nearest to instability (python-control's ``gm``, ``gain_margin_db``) is marked.
    """
    band = " in the measured band" if "f_band_hz" in a else ""
    up, lo, near = a["upper_gain_margin_db"], a["lower_gain_margin_db"], a["gain_margin_db"]
    mark = {True: ", the nearest to instability", False: ""}
    up_txt = (f"{up:.1f} dB{_at(a['upper_phase_crossover_hz'])} (gain increase that puts L on -1"
              f"{mark[math.isfinite(lo) and near == up]})" if math.isfinite(up) else
              f"none (no phase crossover with |L| < 1{band}: no gain increase puts L on -1)")
    lo_txt = (f"{lo:.1f} dB{_at(a['lower_phase_crossover_hz'])} (gain reduction that puts L on -1: conditionally "
              f"stable{mark[math.isfinite(up) and near == lo]})" if math.isfinite(lo) else
              f"none (no phase crossover with |L| > 1{band}: no gain reduction puts L on -1)")
    return [f"gain margin (upper)   {up_txt}", f"gain margin (lower)   {lo_txt}"]


def _stability_line(a: dict) -> str:
    stable = a.get("closed_loop_stable")
    if stable is None:
        return f"closed loop stable    unknown: {a.get('stability_note') or 'undecided'}"
    return f"closed loop stable    {'yes' if stable else 'NO'} ({a.get('stability_from', '')})"


def _confidence_lines(a: dict) -> list[str]:
    conf = a.get("confidence")
    if not conf:
        return []
    pct = f"{conf['level'] * 100:.0f} %"
    mm = 10 ** (-a["s_peak_db"] / 20)
    return [f"confidence ({pct})      phase margin {conf['phase_margin_deg'][0]:.1f}..{conf['phase_margin_deg'][1]:.1f}"
            f" deg, gain margin {conf['gain_margin_db'][0]:.1f}..{conf['gain_margin_db'][1]:.1f} dB",
            f"robust distance to -1 {conf['robust_distance']:.3f}{_at(conf.get('robust_distance_hz', math.nan))} "
            f"(min over f of |1+L| less the {pct} disk radius, linear, in units of L; modulus margin "
            f"min|1+L| = 1/max|S| = {mm:.3f}; < 0: a disk covers -1)"]


def summary_lines(a: dict) -> list[str]:
    """Text lines of a loop summary (:func:`nanopos.control.shaping.loop_summary` / ``analyze_frf``)."""
    at = _at
    lines = [f"phase margin          {a['phase_margin_deg']:.1f} deg{at(a['gain_crossover_hz'])}"
             f"   (gain crossovers: {_hz_list(a['gain_crossovers_hz']) or 'none'} Hz)",
             *gain_margin_lines(a),
             f"|S| peak              {a['s_peak_db']:.1f} dB{at(a['s_peak_hz'])}",
             f"|T| peak              {a['t_peak_db']:.1f} dB{at(a['t_peak_hz'])}",
             f"disk margin           alpha {a['disk_margin_alpha']:.3f}: +-{a['disk_gain_margin_db']:.1f} dB, "
             f"+-{a['disk_phase_margin_deg']:.1f} deg",
             f"closed-loop bandwidth {a['closed_loop_bandwidth_hz']:.1f} Hz (|T| -3 dB)",
             f"sensitivity bandwidth {a['sensitivity_bandwidth_hz']:.1f} Hz (|S| = -3 dB)",
             _stability_line(a)]
    if "hf_gain_db" in a:
        lines.append(f"high-frequency gain   {a['hf_gain_db']:.1f} dB above |C(f_c)|")
    lines += _confidence_lines(a)
    lines += [f"note: {n}" for n in a.get("notes", [])]
    return lines


def _loop_of(plant, C, rate, delay):
    """(loop object, summary dict) for an FRF or a model plant."""
    from nanopos.control import frf_loop as fl
    from nanopos.control import shaping as sh

    if isinstance(plant, fl.FrfData):
        loop = fl.frf_loop(plant, C, rate, delay)
        return loop, fl.analyze_frf(loop)
    loop = sh.sampled_or_continuous_loop(plant, C, rate, delay)
    return loop, sh.loop_summary(loop)


def _samples(n) -> str:
    """``"1 sample"``, ``"2 samples"``."""
    return f"{n:g} sample" + ("" if n == 1 else "s")


def _figure(loop, a: dict, title: str, pc=None):
    """Bode / Nyquist / S-T figure of an FRF loop or an LTI loop (:func:`nanopos.plot.loop`);
    ``pc = (P, C, rate, delay)`` of a model loop draws P and C beside L."""
    import nanopos.plot as nplot
    from nanopos.control.frf_loop import FrfData

    if pc is not None and not isinstance(pc[0], FrfData):
        P, C, rate, delay = pc
        return nplot.loop((P, C), rate or None, delay_samples=delay if rate else 0.0, title=title)
    return nplot.loop(loop, title=title)


def _emit(a: dict, header: list[str], extra: dict, as_json: bool) -> None:
    if as_json:
        emit_json(_clean({**extra, "loop": a}))
        return
    for line in header + summary_lines(a):
        typer.echo(line)


_FRF_HELP = "Measured plant FRF CSV (f_hz, re, im[, coherence][, variance]; '# fs = HZ' line) (m/V)."
_FS_HELP = "Loop rate (Hz) (default: the FRF file's fs or the system's loop rate)."
_PLANT_HELP = "Plant of --system: identified, physics or auto."
_DELAY_HELP = f"Implementation delay (samples), 0..{MAX_DELAY_SAMPLES} (default: the system's, 0 for --frf)."


@app.command("shape")
def shape(
    *,  # keyword-only: the required --crossover/--phase-margin (no default) follow options with defaults
    frf: Annotated[Path, typer.Option("--frf", metavar="FILE.csv", help=_FRF_HELP)] = None,
    system: Annotated[str, typer.Option(
        "--system", metavar="FILE|NAME", help=SYSTEM_HELP + " Its plant is designed for.")] = None,
    sets: Annotated[list[str], typer.Option("--set", metavar="KEY=VALUE", help=SET_HELP)] = None,
    axis: Annotated[str, typer.Option("--axis", metavar="NAME", help="Axis of --system (default: the first).")] = None,
    plant: Annotated[PlantSource, typer.Option("--plant", help=_PLANT_HELP)] = PlantSource.auto,
    crossover: Annotated[float, typer.Option("--crossover", metavar="HZ", help="Target gain crossover (Hz).")],
    phase_margin: Annotated[float, typer.Option(
        "--phase-margin", metavar="DEG", help="Target phase margin (deg), 0..90.")],
    gain_margin: Annotated[float, typer.Option("--gain-margin", metavar="DB",
                                               help="Least gain margin (dB) (upper and lower).")] = None,
    max_s_peak: Annotated[float, typer.Option("--max-s-peak", metavar="DB", help="Largest |S| peak (dB).")] = 6.0,
    max_hf_gain: Annotated[float, typer.Option(
        "--max-hf-gain", metavar="DB",
        help="Largest controller gain above the crossover, relative to |C(f_c)| (dB).")] = None,
    notch: Annotated[list[str], typer.Option(
        "--notch", metavar="HZ[,DEPTH_DB[,WIDTH]]",
        help="Add a notch (repeatable): centre (Hz), depth (dB) (default 20), relative "
             "width (default 0.5).")] = None,
    integrator: Annotated[str, typer.Option("--integrator", metavar="HZ|auto|none",
                                            help="Weak-integrator zero (Hz) (auto: crossover/5).")] = "auto",
    lowpass: Annotated[str, typer.Option(
        "--lowpass", metavar="HZ|auto|none",
        help="Second-order roll-off corner (Hz) (auto: tried at none, 3, 5, 8 x crossover).")] = "auto",
    fs: Annotated[float, typer.Option("--fs", metavar="HZ", help=_FS_HELP)] = None,
    delay_samples: Annotated[int, typer.Option("--delay-samples", metavar="N", min=0, max=MAX_DELAY_SAMPLES,
                                               help=_DELAY_HELP)] = None,
    domain: Annotated[Domain, typer.Option(
        "--domain", help="Write the controller in s (the twin discretises it "
                                   "by Tustin) or as its Tustin z-domain form.")] = Domain.s,
    out: Annotated[Path, typer.Option("--out", metavar="FILE.toml", help="Write the controller file.")] = None,
    plot: Annotated[Path, typer.Option("--plot", metavar="FILE.png", help="Write Bode, Nyquist and S/T plots.")] = None,
    force: Annotated[bool, typer.Option("--force", help="Overwrite existing --out/--plot files.")] = False,
    as_json: Annotated[bool, typer.Option("--json", help="Print the result as JSON.")] = False,
) -> None:
    """Design a loop-shaping controller for a target crossover and phase margin, checked on the sampled loop."""
    from nanopos.control import shaping as sh

    _check_numbers(fs, crossover, phase_margin, gain_margin, max_s_peak, max_hf_gain)
    if notch and len(notch) > MAX_NOTCHES:
        raise NanoposError(f"--notch given {len(notch)} times; at most {MAX_NOTCHES}")
    notches = [parse_notch(n) for n in notch or []]
    integ, lp = parse_auto_hz(integrator, "--integrator"), parse_auto_hz(lowpass, "--lowpass")
    _check_outputs(out, plot, force)
    P, rate, delay, what, _ = _plant(frf, system, sets, axis, plant, fs, delay_samples)
    _check_crossover(P, rate, crossover)
    if domain == Domain.z and rate is None:
        raise NanoposError("--domain z needs the loop rate: give --fs HZ")
    res = sh.shape(P, crossover, phase_margin, fs_hz=rate, delay_samples=delay, notches=notches,
                   integrator_hz=integ, lowpass_hz=lp, min_gain_margin_db=gain_margin, max_s_peak_db=max_s_peak,
                   max_hf_gain_db=max_hf_gain)
    written = _write_design(res, out, plot, domain, force, what)
    rate_txt = f"{rate:g} Hz (Tustin), delay {_samples(delay)}" if rate else "continuous (no loop rate)"
    verdict = "targets met" if res.met else "targets missed: " + "; ".join(res.violations)
    if res.unverified:
        verdict += "; closed-loop stability UNVERIFIED on these data (see 'closed loop stable')"
    header = [f"plant: {what}; loop: {rate_txt}", f"controller: {res.controller.describe()}", verdict]
    extra = {"plant": what, "loop_rate_hz": rate, "delay_samples": delay, "met": res.met,
             "violations": list(res.violations), "verified": not res.unverified,
             "unverified": list(res.unverified), "controller": res.controller.describe(),
             "blocks": [b.as_dict() for b in res.controller.blocks], "gain_v_per_m": res.controller.k,
             "written": written}
    _emit(res.achieved, header, extra, as_json)
    if not as_json:
        for w in written:
            typer.echo(f"wrote {w}")


def _write_design(res, out, plot, domain, force, what) -> list[str]:
    from nanopos.control import shaping as sh
    from nanopos.fileio import save_figure_atomic

    written = []
    if out is not None:
        spec = sh.controller_spec(res.controller, domain.value, res.fs_hz, note=f"designed on {what}")
        sh.write_controller_file(out, spec, sh.design_table(res), overwrite=force)
        written.append(str(out))
    if plot is not None:
        t = res.targets
        fig = _figure(res.loop, res.achieved, f"{what}: target {t.crossover_hz:g} Hz, {t.phase_margin_deg:g} deg")
        save_figure_atomic(fig, plot, overwrite=force, dpi=110, bbox_inches="tight")
        written.append(str(plot))
    return written


@app.command("analyze")
def analyze(
    frf: Annotated[Path, typer.Option("--frf", metavar="FILE.csv", help=_FRF_HELP)] = None,
    system: Annotated[str, typer.Option("--system", metavar="FILE|NAME", help=SYSTEM_HELP)] = None,
    sets: Annotated[list[str], typer.Option("--set", metavar="KEY=VALUE", help=SET_HELP)] = None,
    axis: Annotated[str, typer.Option("--axis", metavar="NAME", help="Axis of --system (default: the first).")] = None,
    plant: Annotated[PlantSource, typer.Option("--plant", help=_PLANT_HELP)] = PlantSource.auto,
    controller: Annotated[Path, typer.Option(
        "--controller", metavar="FILE.toml",
        help="Controller file (\\[controller] table; default with --system: its own).")] = None,
    fs: Annotated[float, typer.Option("--fs", metavar="HZ", help=_FS_HELP)] = None,
    delay_samples: Annotated[int, typer.Option("--delay-samples", metavar="N", min=0, max=MAX_DELAY_SAMPLES,
                                               help=_DELAY_HELP)] = None,
    waterbed: Annotated[str, typer.Option(
        "--waterbed", metavar="F1,FC,K",
        help="Also check the waterbed bound Eq. (3.6)-(3.8) for |S| small below F1 (Hz) "
             "and |T| rolling off as (FC/f)^(1+K) above FC (Hz).")] = None,
    plot: Annotated[Path, typer.Option("--plot", metavar="FILE.png", help="Write Bode, Nyquist and S/T plots.")] = None,
    force: Annotated[bool, typer.Option("--force", help="Overwrite an existing --plot file.")] = False,
    as_json: Annotated[bool, typer.Option("--json", help="Print the result as JSON.")] = False,
) -> None:
    """Margins, peaks, bandwidths and stability of a loop: measured FRF (or system plant) x controller."""
    from nanopos.control import analysis as an
    from nanopos.control import frf_loop as fl

    _check_numbers(fs)
    wb = parse_waterbed(waterbed)
    _check_outputs(None, plot, force)
    P, rate, delay, what, s = _plant(frf, system, sets, axis, plant, fs, delay_samples)
    j = None if s is None else [a.name for a in s.axes].index(s.axis(axis if axis is not None else 0).name)
    C, cwhat = _controller(controller, None if s is None else (s, j), rate)
    loop, a = _loop_of(P, C, rate, delay)
    if wb is not None:
        w = (fl.frf_waterbed(loop, *wb) if isinstance(loop, fl.FrfLoop) else an.waterbed_check(loop, *wb))
        a["waterbed"] = {"f1_hz": w.f1_hz, "fc_hz": w.fc_hz, "k": w.k, "alpha": w.alpha, "epsilon": w.epsilon,
                         "bound_db": w.bound_db, "actual_peak_db": w.actual_peak_db}
        a.setdefault("notes", []).append(f"waterbed: sup |S| on ({wb[0]:g}, {wb[1]:g}) Hz >= {w.bound_db:.2f} dB "
                                         f"(Eq. 3.8); actual peak {w.actual_peak_db:.2f} dB")
    rate_txt = f"{rate:g} Hz (Tustin), delay {_samples(delay)}" if rate else "continuous (no loop rate)"
    written = []
    if plot is not None:
        from nanopos.fileio import save_figure_atomic

        save_figure_atomic(_figure(loop, a, f"{what} x {cwhat}", (P, C, rate, delay)), plot, overwrite=force,
                           dpi=110, bbox_inches="tight")
        written.append(str(plot))
    _emit(a, [f"plant: {what}", f"{cwhat}; loop: {rate_txt}"],
          {"plant": what, "controller": cwhat, "loop_rate_hz": rate, "delay_samples": delay, "written": written},
          as_json)
    if not as_json:
        for w in written:
            typer.echo(f"wrote {w}")


class Fidelity(str, Enum):
    linear = "linear"
    physics = "physics"


def parse_point(text: str | None) -> tuple[float, float] | None:
    """'X,Y' [m] -> (X, Y), each finite and within the +-5 mm stroke."""
    if text is None:
        return None
    try:
        x, y = (float(p) for p in text.split(","))
    except ValueError:
        raise NanoposError(f"--point must be X,Y in metres (e.g. 0,3e-3), got '{text}'") from None
    if not all(math.isfinite(v) and abs(v) <= 5e-3 for v in (x, y)):
        raise NanoposError(f"--point must be finite and within the +-5e-3 m stroke on each axis, got '{text}'")
    return x + 0.0, y + 0.0


def _mimo_lines(r: dict, what: str) -> list[str]:
    def verdict(ok):
        return "stable" if ok else "UNSTABLE"

    lines = [f"plant: {what}; loop: {r['loop_rate_hz']:g} Hz (ZOH plant, Tustin controller), "
             f"delay {_samples(r['delay_samples'])}",
             "RGA of P:  " + ";  ".join(f"{x['f_hz']:g} Hz: lambda11 {x['lambda11'].real:.4f}{x['lambda11'].imag:+.4f}j"
                                        f" (RGA number {x['rga_number']:.3g})" for x in r["rga"]),
             f"           largest RGA number {r['rga_number_max']:.3g} at {r['rga_number_max_hz']:.1f} Hz; plant "
             f"Gershgorin ratio max {r['plant_dominance_max']:.3g} at {r['plant_dominance_max_hz']:.1f} Hz "
             f"({'diagonally dominant' if r['plant_dominance_max'] < 1 else 'not diagonally dominant'})",
             f"decoupler D (static, {r['decouple_hz']:g} Hz): "
             + np.array2string(np.asarray(r["decoupler"]), precision=5, separator=", ", suppress_small=True).replace("\n", "")]
    for name, label in (("per_axis", "per-axis C"), ("decoupled", "D diag(C)")):
        x = r[name]
        pole = x.get("max_pole_radius", x.get("max_pole_real_rad_per_s"))
        kind = "max |z|" if "max_pole_radius" in x else "max Re [rad/s]"
        lines += [f"{label:<11} Gershgorin: discs of I + L {'exclude' if x['gershgorin_dominant'] else 'do NOT exclude'}"
                  f" the origin at every frequency (worst ratio {x['gershgorin_worst_ratio']:.3g} at "
                  f"{x['gershgorin_worst_hz']:.1f} Hz)",
                  f"{'':<11} generalized Nyquist: {x['open_loop_unstable_poles']} open-loop unstable poles, "
                  f"{x['nyquist_encirclements']} encirclements of -1 -> {x['nyquist_closed_loop_unstable']} unstable "
                  f"closed-loop poles: {verdict(x['nyquist_stable'])}",
                  f"{'':<11} closed-loop poles (control.feedback): {verdict(x['poles_stable'])} ({kind} {pole:.6f}); "
                  + ("verdicts agree" if x["agree"] else "verdicts DISAGREE")]
    return lines


def _mimo_json(r: dict, what: str, written: list[str]) -> dict:
    out = {k: v for k, v in r.items() if not k.startswith("_") and k not in ("rga", "per_axis", "decoupled")}
    out["plant"] = what
    out["rga"] = [{"f_hz": x["f_hz"], "lambda11_re": x["lambda11"].real, "lambda11_im": x["lambda11"].imag,
                   "lambda11_abs": abs(x["lambda11"]), "rga_number": x["rga_number"]} for x in r["rga"]]
    for name in ("per_axis", "decoupled"):
        out[name] = {k: v for k, v in r[name].items() if not k.startswith("_")}
    out["decoupler"] = np.asarray(r["decoupler"]).tolist()
    out["dc_gain_m_per_v"] = np.asarray(r["dc_gain_m_per_v"]).tolist()
    out["written"] = written
    return _clean(out)


@app.command("mimo")
def mimo(
    fidelity: Annotated[Fidelity, typer.Option(
        "--fidelity",
        help="XY plant: linear (Eq. 5.2 per axis + the twin's coupling) or physics "
             "(Chapter IV mechanism at --point).")] = Fidelity.linear,
    point: Annotated[str, typer.Option(
        "--point", metavar="X,Y",
        help="Operating point of the physics plant (m), e.g. 0,3e-3 (default 0,0).")] = None,
    decouple_hz: Annotated[float, typer.Option(
        "--decouple-hz", metavar="HZ",
        help="Design frequency of the static decoupler (Hz) (0: DC gain inverse).")] = 0.0,
    system: Annotated[str, typer.Option("--system", metavar="FILE|NAME", help=SYSTEM_HELP + " (default: xy).")] = None,
    plot: Annotated[Path, typer.Option("--plot", metavar="FILE.png",
                                       help="Write RGA, Gershgorin and characteristic-loci plots.")] = None,
    force: Annotated[bool, typer.Option("--force", help="Overwrite an existing --plot file.")] = False,
    as_json: Annotated[bool, typer.Option("--json", help="Print the result as JSON.")] = False,
) -> None:
    """MIMO analysis of the 2x2 XY loop: RGA, Gershgorin bands, generalized Nyquist vs closed-loop poles."""
    from nanopos import validate as V
    from nanopos.control import mimo as mm

    pt = parse_point(point)
    if pt is not None and fidelity != Fidelity.physics:
        raise NanoposError("--point applies to --fidelity physics (the linear plant does not depend on it)")
    V.in_range("--decouple-hz", decouple_hz, 0.0, 1e4, "Hz", what="a decoupler design frequency")
    _check_outputs(None, plot, force)
    pt = (0.0, 0.0) if pt is None else pt
    from nanopos.system import load_system

    s = load_system("xy" if system is None else system)
    if decouple_hz >= 0.5 * s.rate_hz:
        raise NanoposError(f"--decouple-hz must be below the Nyquist frequency {0.5 * s.rate_hz:g} Hz")
    r = mm.xy_analysis(fidelity.value, pt, s, decouple_hz=decouple_hz)
    what = (f"system {s.name} XY, {fidelity.value}" + (f" at ({pt[0] * 1e3:g}, {pt[1] * 1e3:g}) mm"
                                                       if fidelity == Fidelity.physics else ""))
    written = []
    if plot is not None:
        from nanopos.fileio import save_figure_atomic

        import nanopos.plot as nplot

        save_figure_atomic(nplot.mimo(r, what), plot, overwrite=force, dpi=110, bbox_inches="tight")
        written.append(str(plot))
    if as_json:
        emit_json(_mimo_json(r, what, written))
        return
    for line in _mimo_lines(r, what):
        typer.echo(line)
    for w in written:
        typer.echo(f"wrote {w}")
