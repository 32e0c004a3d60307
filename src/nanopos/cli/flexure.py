"""``nanopos flexure ...``: Chapter IV mechanism dynamics from the command line.

Lengths in metres, masses/stiffness deviations in percent, frequencies in Hz on output.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, List, Optional

import numpy as np
import typer

from nanopos.cli.common import emit_json, parse_assignments
from nanopos.errors import NanoposError
from nanopos.plotting import check_figure_path

MAX_POINTS = 20_000  # Bode frequencies (batched solve; memory ~ 16 B x points x DoF^2)
MAX_OPERATING_POINTS = 10_000  # nmp-check: one eigen-problem per operating point
MAX_Y_OP = 1.0                  # m: --y-op / --y-max, as a mechanism file's operating point
THICKNESS_RANGE = (1e-8, 1.0)   # m: --thickness, as a mechanism file's beam thickness
# bounds of the montecarlo integer options: nanopos.flexure.montecarlo's MAX_GRID, MAX_SEED, MAX_WORKERS and
# MAX_MODELS (repeated here so that `nanopos --help` need not import it; tests/flexure/test_cli.py compares)
MC_MAX_GRID, MC_MAX_SEED, MC_MAX_WORKERS, MC_MAX_MODELS = 1000, 2**63 - 1, 64, 5_000_000

app = typer.Typer(
    help="Chapter IV flexure mechanism dynamics: modes, zeros, Bode, Monte Carlo, NMP check.\n\n"
         "MECHANISM is mech1 (Fig. 4.5), mech2 (Fig. 4.9), xy (Fig. 4.14) or a TOML file describing "
         "your own mechanism (see docs/flexure.md).",
    no_args_is_help=True,
)

MECH_HELP = "mech1, mech2, xy, or a TOML file describing a mechanism."
YOP_HELP = ("Operating point \\[m]: value of the description's operating-point output (Y of the motion stage "
            "for the bundled mechanisms). Default: the description's value (5e-3 for mech1/mech2, 0 for xy).")
MASS_HELP = "Stage mass deviation, STAGE=PERCENT (Eq. 4.18), repeatable, e.g. --mass-dev 2=10."
STIFF_HELP = "PFM or DPFM stiffness deviation, NAME=PERCENT, repeatable, e.g. --stiffness-dev A1=2."
BAND_HELP = "Frequency band LO,HI \\[Hz] in which NMP complex pairs are counted (default 100,200)."


def _band(text: str) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in text.split(","))
    except ValueError:
        raise NanoposError(f"--band must be LO,HI in Hz (e.g. 100,200), got '{text}'") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and 0 <= lo < hi):
        raise NanoposError(f"--band needs 0 <= LO < HI, got '{text}'")
    return lo, hi


MODEL_HELP = ("PFM axial relation: 'simplified' (rigid, Eq. 4.4, the thesis' choice) or 'full' "
              "(elastic + elastokinematic compliance, Eq. 4.2). Default: the description's.")


def _description(mech: str, thickness, model):
    from nanopos import validate as V
    from nanopos.flexure import library as L

    if thickness is not None:   # the range a mechanism file's beam thickness is held to (1e308 overflowed)
        V.in_range("--thickness", thickness, *THICKNESS_RANGE, "m", what="a beam thickness")
    if mech.endswith(".toml"):   # a user's file: a regular file of bounded size, parseable without recursion limits
        V.regular_file(mech, "mechanism file", V.MAX_FILE_BYTES["toml"])
        mech, thickness = _system_mechanism(mech, thickness)
    try:
        desc = L.description(mech, thickness)
    except RecursionError:
        raise NanoposError(f"{mech}: tables/arrays nested too deeply to parse; a mechanism file needs only a "
                           f"few levels (at most {V.MAX_NESTING})") from None
    if model is not None:
        if model not in ("simplified", "full"):
            raise NanoposError(f"--model must be 'simplified' or 'full', got '{model}'")
        desc["model"] = model
    return desc


def _system_mechanism(path: str, thickness):
    """A system file's mechanism (its first axis with a mechanism flexure) as (mechanism, thickness);
    any other file is returned as it is (a mechanism file)."""
    from nanopos import validate as V

    try:
        doc = V.load_toml(Path(path), "mechanism file")
    except RecursionError:
        return path, thickness                  # the mechanism reader gives the nesting message
    if not ("axis" in doc and "loop" in doc):
        return path, thickness
    from nanopos.system import load_system

    s = load_system(path)
    for a in s.axes:
        if a.flexure.kind == "mechanism":
            return a.flexure.mechanism, thickness if thickness is not None else a.flexure.thickness
    raise NanoposError(f"{path} is a system file whose flexure is lumped (mass, stiffness, damping ratio): it has "
                       "no mechanism to analyse. `nanopos flexure` takes mech1, mech2, xy, a mechanism file "
                       "(docs/flexure.md) or a system whose axis.NAME.flexure is a mechanism; for the lumped "
                       f"stage's loop use `nanopos control analyze --system {path}`")


def _check_y_op(y_op) -> None:
    """An operating point within +-MAX_Y_OP m (a mechanism file's limit), before any numerics."""
    from nanopos import validate as V

    if y_op is not None:
        V.in_range("--y-op", y_op, -MAX_Y_OP, MAX_Y_OP, "m", what="an operating point")


def _model(mech: str, y_op, mass_dev, stiffness_dev, thickness, geometric, model=None):
    from nanopos.flexure import analysis as A

    _check_y_op(y_op)

    return A.model(_description(mech, thickness, model), y_op=y_op, mass_dev=parse_assignments(mass_dev, "STAGE=PERCENT"),
                   stiffness_dev=parse_assignments(stiffness_dev, "NAME=PERCENT"), geometric=geometric)


def _common_json(fm, y_op):
    return {"mechanism": fm.mech.name, "model": fm.mech.model, "y_op_m": float(np.atleast_1d(fm.y_op)[0]),
            "dof": int(fm.lin.M.shape[1])}


@app.command()
def modes(
    mechanism: Annotated[str, typer.Argument(help=MECH_HELP)],
    y_op: Annotated[Optional[float], typer.Option("--y-op", metavar="METRES", help=YOP_HELP)] = None,
    mass_dev: Annotated[Optional[List[str]], typer.Option("--mass-dev", metavar="STAGE=PERCENT", help=MASS_HELP)] = None,
    stiffness_dev: Annotated[Optional[List[str]], typer.Option(
        "--stiffness-dev", metavar="NAME=PERCENT", help=STIFF_HELP)] = None,
    thickness: Annotated[Optional[float], typer.Option(
        "--thickness", metavar="METRES", help="Override the beam thickness T \\[m].")] = None,
    model: Annotated[Optional[str], typer.Option("--model", metavar="simplified|full", help=MODEL_HELP)] = None,
    no_geometric: Annotated[bool, typer.Option(
        "--no-geometric", help="Drop the geometric-stiffness terms of the axial loads.")] = False,
    plot: Annotated[Optional[Path], typer.Option(
        "--plot", metavar="FILE", help="Draw the mode shapes (stages moving) to FILE (png/pdf/svg).")] = None,
    force: Annotated[bool, typer.Option("--force", help="Overwrite an existing --plot file.")] = False,
    as_json: Annotated[bool, typer.Option("--json", help="Print JSON.")] = False,
) -> None:
    """Natural frequencies \\[Hz] and mode shapes of the linearised mechanism (Figs. 4.8, 4.10)."""
    from nanopos.flexure import analysis as A

    if plot is not None:
        check_figure_path(plot, force)

    fm = _model(mechanism, y_op, mass_dev, stiffness_dev, thickness, not no_geometric, model)
    f, phi = A.modes(fm.lin)
    shapes = A.mode_shapes_stage(fm.lin, phi)[0]
    names = fm.mech.coord_names()
    if plot is not None:
        import nanopos.plot as nplot
        from nanopos.flexure import plots

        plots.save(nplot.modes(fm), plot, overwrite=force)
        typer.echo(f"wrote {plot}", err=True)
    if as_json:
        out = _common_json(fm, y_op)
        out["modes_hz"] = f[0].tolist()
        out["shapes"] = [{n: float(shapes[i, k]) for i, n in enumerate(names)} for k in range(shapes.shape[1])]
        emit_json(out)
        return
    typer.echo(f"{fm.mech.name}: {fm.lin.M.shape[1]} DoF at operating point {np.atleast_1d(fm.y_op)[0] * 1e3:g} mm")
    for k, fk in enumerate(f[0]):
        j = np.argsort(-np.abs(shapes[:, k]))[:3]
        dom = ", ".join(f"{names[i]} {shapes[i, k]:+.2f}" for i in j)
        typer.echo(f"  mode {k + 1:2d}: {fk:9.3f} Hz   ({dom})")


@app.command()
def zeros(
    mechanism: Annotated[str, typer.Argument(help=MECH_HELP)],
    y_op: Annotated[Optional[float], typer.Option("--y-op", metavar="METRES", help=YOP_HELP)] = None,
    mass_dev: Annotated[Optional[List[str]], typer.Option("--mass-dev", metavar="STAGE=PERCENT", help=MASS_HELP)] = None,
    stiffness_dev: Annotated[Optional[List[str]], typer.Option(
        "--stiffness-dev", metavar="NAME=PERCENT", help=STIFF_HELP)] = None,
    band: Annotated[str, typer.Option("--band", metavar="LO,HI", help=BAND_HELP)] = "100,200",
    input: Annotated[Optional[str], typer.Option(
        "--input", help="Input name (default: the first, e.g. P or Fx).")] = None,
    output: Annotated[Optional[str], typer.Option("--output", help="Output name (default: the first, e.g. X1).")] = None,
    thickness: Annotated[Optional[float], typer.Option(
        "--thickness", metavar="METRES", help="Override the beam thickness T \\[m].")] = None,
    model: Annotated[Optional[str], typer.Option("--model", metavar="simplified|full", help=MODEL_HELP)] = None,
    no_geometric: Annotated[bool, typer.Option("--no-geometric", help="Drop the geometric-stiffness terms.")] = False,
    as_json: Annotated[bool, typer.Option(
        "--json", help="Print JSON: zeros, nmp_pairs, nmp_margin, damping_to_min_phase.")] = False,
) -> None:
    """Transmission zeros of G(s) (undamped) with NMP count, margin and the damping that removes them."""
    from nanopos.flexure import analysis as A

    lo_hi = _band(band)
    fm = _model(mechanism, y_op, mass_dev, stiffness_dev, thickness, not no_geometric, model)
    b, c = fm.siso(input, output)
    mu = A.zeros_mu(fm.lin, b, c)
    nmp = A.nmp_summary(mu, lo_hi)
    fr, r = A.residues(fm.lin, b, c)
    z = A.zeros_s(mu)[0]
    z = z[np.isfinite(z.real)]
    z = z[np.lexsort((z.real, np.abs(z)))]
    out = _common_json(fm, y_op)
    out.update({
        "input": fm.lin.input_names[fm.mech.input_index(input)],
        "output": fm.lin.output_names[fm.mech.output_index(output)],
        "zeros": [{"re": float(v.real), "im": float(v.imag), "hz": float(abs(v) / (2 * np.pi))} for v in z],
        "band_hz": list(lo_hi),
        "nmp_pairs": int(nmp.nmp_pairs[0]),
        "nmp_pairs_any_frequency": int(nmp.nmp_pairs_total[0]),
        "nmp_real_zeros": int(nmp.nmp_real[0]),
        "nmp_margin": float(nmp.nmp_margin[0]),
        "damping_to_min_phase": {"beta_s": _finite(nmp.damping_to_min_phase[0]),
                                 "zeta_at_zero": _finite(nmp.zeta_equivalent[0])},
        "residue_screen_possible": bool(A.residue_screen(r)[0]),
        "modes_hz": fr[0].tolist(),
        "residues_per_kg": r[0].tolist(),
    })
    if as_json:
        emit_json(out)
        return
    typer.echo(f"{out['mechanism']} {out['input']} -> {out['output']} at {out['y_op_m'] * 1e3:g} mm")
    for v in z:
        if v.imag >= 0:
            mark = "  NMP" if v.real > 0 and abs(v.real) / abs(v) > A.MARGIN_TOL else ""
            typer.echo(f"  zero {v.real:+12.4f} {v.imag:+12.4f}j rad/s  |z| = {abs(v) / 2 / np.pi:8.3f} Hz{mark}")
    typer.echo(f"NMP complex pairs in {lo_hi[0]:g}-{lo_hi[1]:g} Hz: {out['nmp_pairs']}   margin |Re z|/|z| = "
               f"{out['nmp_margin']:.3g}   stiffness-proportional damping to minimum phase: beta = "
               f"{nmp.damping_to_min_phase[0]:.3g} s (zeta ~ {nmp.zeta_equivalent[0]:.3g} at the zero)")


def _finite(x: float):
    return float(x) if math.isfinite(x) else None


@app.command()
def bode(
    mechanism: Annotated[str, typer.Argument(help=MECH_HELP)],
    y_op: Annotated[Optional[List[float]], typer.Option(
        "--y-op", metavar="METRES",
        help="Operating point(s) \\[m], repeatable: one curve each.")] = None,
    mass_dev: Annotated[Optional[List[str]], typer.Option("--mass-dev", metavar="STAGE=PERCENT", help=MASS_HELP)] = None,
    stiffness_dev: Annotated[Optional[List[str]], typer.Option(
        "--stiffness-dev", metavar="NAME=PERCENT", help=STIFF_HELP)] = None,
    fmin: Annotated[float, typer.Option("--fmin", help="Lowest frequency \\[Hz].")] = 5.0,
    fmax: Annotated[float, typer.Option("--fmax", help="Highest frequency \\[Hz].")] = 300.0,
    points: Annotated[int, typer.Option("--points", min=2, max=MAX_POINTS,
                                        help="Number of frequencies (log spaced).")] = 2000,
    zeta: Annotated[float, typer.Option("--zeta", help="Stiffness-proportional damping as a damping ratio at 150 Hz "
                                        "(the thesis uses an 'infinitesimal' amount).")] = 1e-3,
    input: Annotated[Optional[str], typer.Option("--input", help="Input name.")] = None,
    output: Annotated[Optional[str], typer.Option("--output", help="Output name.")] = None,
    thickness: Annotated[Optional[float], typer.Option(
        "--thickness", metavar="METRES", help="Override the beam thickness T \\[m].")] = None,
    model: Annotated[Optional[str], typer.Option("--model", metavar="simplified|full", help=MODEL_HELP)] = None,
    plot: Annotated[Optional[Path], typer.Option("--plot", metavar="FILE", help="Write the Bode plot to FILE.")] = None,
    force: Annotated[bool, typer.Option("--force", help="Overwrite an existing --plot file.")] = False,
    as_json: Annotated[bool, typer.Option(
        "--json", help="Print JSON (frequency, magnitude \\[m/N], phase \\[deg]).")] = False,
) -> None:
    """Frequency response of G(s) \\[m/N] over operating points (Figs. 4.7, 4.11, 4.15, 4.16)."""
    from nanopos.flexure import analysis as A

    if not (0 < fmin < fmax < math.inf):       # --points: min/max of the option
        raise NanoposError("need 0 < --fmin < --fmax (finite)")
    if plot is not None:
        check_figure_path(plot, force)
    if not (0 <= zeta < 1):
        raise NanoposError("--zeta must be in [0, 1)")
    ys = list(y_op) if y_op else [None]
    f = np.logspace(np.log10(fmin), np.log10(fmax), points)
    beta = 2 * zeta / (2 * np.pi * 150.0)
    curves = []
    for y in ys:
        fm = _model(mechanism, y, mass_dev, stiffness_dev, thickness, True, model)
        b, c = fm.siso(input, output)
        H = A.frequency_response(fm.lin, b, c, f, beta=beta)[0]
        ph = np.unwrap(np.angle(H)) * 180 / np.pi
        curves.append({"y_op_m": float(np.atleast_1d(fm.y_op)[0]), "magnitude_m_per_n": np.abs(H).tolist(),
                       "phase_deg": ph.tolist()})
    if plot is not None:
        from nanopos.flexure import plots
        plots.save(plots.bode_figure(f, curves, title=f"{fm.mech.name}"), plot, overwrite=force)
        typer.echo(f"wrote {plot}", err=True)
    if as_json:
        emit_json({"mechanism": fm.mech.name, "frequency_hz": f.tolist(), "curves": curves})
        return
    for cv in curves:
        mag = np.array(cv["magnitude_m_per_n"])
        typer.echo(f"{fm.mech.name} at {cv['y_op_m'] * 1e3:g} mm: |G| at {f[0]:g} Hz = {mag[0]:.3g} m/N, "
                   f"phase at {f[-1]:g} Hz = {cv['phase_deg'][-1]:.1f} deg")


@app.command("nmp-check")
def nmp_check(
    mechanism: Annotated[str, typer.Argument(help=MECH_HELP)],
    y_max: Annotated[float, typer.Option(
        "--y-max", metavar="METRES", help="Check operating points in \\[-Y_MAX, Y_MAX] \\[m].")] = 5e-3,
    points: Annotated[int, typer.Option("--points", min=2, max=MAX_OPERATING_POINTS,
                                        help="Number of operating points.")] = 41,
    mass_dev: Annotated[Optional[List[str]], typer.Option("--mass-dev", metavar="STAGE=PERCENT", help=MASS_HELP)] = None,
    stiffness_dev: Annotated[Optional[List[str]], typer.Option(
        "--stiffness-dev", metavar="NAME=PERCENT", help=STIFF_HELP)] = None,
    band: Annotated[str, typer.Option("--band", metavar="LO,HI", help=BAND_HELP)] = "100,200",
    input: Annotated[Optional[str], typer.Option("--input", help="Input name.")] = None,
    output: Annotated[Optional[str], typer.Option("--output", help="Output name.")] = None,
    thickness: Annotated[Optional[float], typer.Option(
        "--thickness", metavar="METRES", help="Override the beam thickness T \\[m].")] = None,
    model: Annotated[Optional[str], typer.Option("--model", metavar="simplified|full", help=MODEL_HELP)] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print JSON.")] = False,
) -> None:
    """Design check: is G(s) minimum phase over the whole operating range? (§4.5, Fig. 4.16)

    Exit code 0 when minimum phase everywhere, 3 when NMP zeros appear somewhere.
    """
    from nanopos.flexure import analysis as A
    from nanopos.flexure import mechanism as Mm

    if not (math.isfinite(y_max) and 0 < y_max <= MAX_Y_OP):      # --points: min/max of the option
        raise NanoposError(f"--y-max must be a length in (0, {MAX_Y_OP:g}] m, got {y_max:g}")
    lo_hi = _band(band)
    mech = Mm.build(_description(mechanism, thickness, model))
    cm = Mm.compile_mechanism(mech)
    ys = np.linspace(-y_max, y_max, points)
    mf = np.repeat(Mm.mass_factors(mech, parse_assignments(mass_dev, "STAGE=PERCENT"))[None], points, 0)
    kf = Mm.stiffness_factors(mech, parse_assignments(stiffness_dev, "NAME=PERCENT"))
    kf = np.repeat((kf / np.array([e.stiffness_factor for e in mech.pfms]))[None], points, 0)
    fm = A.linear_models(cm, ys, mf, kf)
    b, c = fm.siso(input, output)
    nmp = A.nmp_summary(A.zeros_mu(fm.lin, b, c), lo_hi)
    bad = (nmp.nmp_pairs_total + nmp.nmp_real) > 0
    out = {"mechanism": mech.name, "y_op_m": ys.tolist(), "nmp_pairs": nmp.nmp_pairs.tolist(),
           "nmp_margin": nmp.nmp_margin.tolist(), "minimum_phase_everywhere": bool(not bad.any()),
           "worst_nmp_margin": float(nmp.nmp_margin.max()),
           "damping_to_min_phase": {"beta_s": _finite(float(nmp.damping_to_min_phase.max())),
                                    "zeta_at_zero": _finite(float(nmp.zeta_equivalent.max()))}}
    if as_json:
        emit_json(out)
    else:
        if not bad.any():
            typer.echo(f"{mech.name}: minimum phase at all {points} operating points in ±{y_max * 1e3:g} mm")
        else:
            yb = ys[bad]
            typer.echo(f"{mech.name}: NMP zeros at {bad.sum()} of {points} operating points "
                       f"({yb.min() * 1e3:g} .. {yb.max() * 1e3:g} mm); worst margin |Re z|/|z| = "
                       f"{nmp.nmp_margin.max():.3g}; stiffness-proportional damping beta = "
                       f"{nmp.damping_to_min_phase.max():.3g} s (zeta ~ {nmp.zeta_equivalent.max():.3g}) removes them")
    if bad.any():
        raise typer.Exit(3)


@app.command()
def montecarlo(
    mechanism: Annotated[str, typer.Argument(help=MECH_HELP)],
    out: Annotated[Path, typer.Option(
        "--out", metavar="FILE.h5", help="HDF5 results file (reopen with nanopos.flexure.montecarlo.load).")],
    samples: Annotated[int, typer.Option("--samples", min=1, max=2**63, help="Random asymmetry draws per operating point "
                                         "(operating points x samples <= 5000000).")] = 200,
    grid: Annotated[int, typer.Option(
        "--grid", min=1, max=MC_MAX_GRID, help="Operating points per axis over the workspace (grid x grid for xy), "
        "1..1000.")] = 5,
    y_max: Annotated[float, typer.Option("--range", metavar="METRES", help="Half range of the workspace \\[m], "
                                         "in (0, 0.01].")] = 5e-3,
    mass_tol: Annotated[float, typer.Option(
        "--mass-tol", metavar="PERCENT", help="Mass tolerance: uniform +-PERCENT per stage.")] = 5.0,
    stiffness_tol: Annotated[float, typer.Option(
        "--stiffness-tol", metavar="PERCENT", help="Stiffness tolerance: uniform +-PERCENT per PFM.")] = 2.0,
    mass_dev: Annotated[Optional[List[str]], typer.Option(
        "--mass-dev", metavar="STAGE=PERCENT", help="Intentional mass offsets added to every draw.")] = None,
    band: Annotated[str, typer.Option("--band", metavar="LO,HI", help=BAND_HELP)] = "100,200",
    seed: Annotated[int, typer.Option("--seed", min=0, max=MC_MAX_SEED, help="Random seed, 0..2^63-1.")] = 0,
    workers: Annotated[int, typer.Option("--workers", min=0, max=MC_MAX_WORKERS, help="Workers of the local dask cluster, 0..64 (0: run in this "
                                         "process, no dask).")] = 2,
    model: Annotated[Optional[str], typer.Option("--model", metavar="simplified|full", help=MODEL_HELP)] = None,
    scheduler: Annotated[Optional[str], typer.Option(
        "--scheduler", metavar="ADDRESS", help="Use an existing dask scheduler (tcp://host:port).")] = None,
    chunk: Annotated[int, typer.Option("--chunk", min=1, max=MC_MAX_MODELS, help="Models per task (one batched eigen-problem each), "
                                       "1..5000000.")] = 500,
    input: Annotated[Optional[str], typer.Option("--input", help="Input of the analysed transfer function "
                                                 "(default: the mechanism's first, e.g. P or Fx).")] = None,
    output: Annotated[Optional[str], typer.Option("--output", help="Output of the analysed transfer function "
                                                  "(default: the mechanism's first, e.g. X1).")] = None,
    force: Annotated[bool, typer.Option("--force", help="Overwrite FILE if it exists.")] = False,
    as_json: Annotated[bool, typer.Option("--json", help="Print the NMP probability map as JSON.")] = False,
) -> None:
    """Random asymmetry x operating points -> probability of NMP zeros over the workspace (dask)."""
    from nanopos.flexure import montecarlo as mc

    _check_montecarlo(y_max)
    spec = mc.MonteCarloSpec(mechanism=_description(mechanism, None, model), samples=samples, grid=grid, half_range=y_max,
                             mass_tol_pct=mass_tol, stiffness_tol_pct=stiffness_tol,
                             mass_offset_pct=parse_assignments(mass_dev, "STAGE=PERCENT"),
                             band_hz=_band(band), seed=seed, chunk=chunk, input=input, output=output)
    res = mc.run(spec, out, workers=workers, scheduler=scheduler, overwrite=force, progress=not as_json)
    if as_json:
        emit_json(res.summary())
        return
    s = res.summary()
    typer.echo(f"{s['models']} models in {s['wall_s']:.2f} s ({s['models_per_s']:.0f} models/s); "
               f"P(NMP) overall = {s['p_nmp_overall']:.3f}; exact zeros skipped by the residue screen: "
               f"{s['screened_out_fraction']:.1%}; wrote {out}")
    for line in probability_map_lines(s):
        typer.echo(line)


def probability_map_lines(summary: dict) -> list[str]:
    """The P(NMP) map of a Monte Carlo summary as text lines with both axes labelled.

    Parameters
    ----------
    summary : dict
        :meth:`~nanopos.flexure.montecarlo.MonteCarloResult.summary`: ``map`` (rows over
        ``grid_y_m``, columns over ``grid_x_m``), operating points [m].

    Returns
    -------
    list of str
        A title line, a header of the X operating points [mm] (two-input mechanisms) and one
        row per Y operating point [mm].
    """
    gx, gy, pmap = summary["grid_x_m"], summary["grid_y_m"], summary["map"]
    if len(gx) == 1:
        lines = ["  P(NMP) per operating point (rows: operating point y_op [mm])",
                 f"  {'y_op [mm]':>10}  P(NMP)"]
        lines += [f"  {y * 1e3:10.3g}  {row[0]:6.2f}" for y, row in zip(gy, pmap)]
        return lines
    lines = ["  P(NMP) per operating point (rows: Y [mm], columns: X [mm])",
             "  " + "Y \\ X".rjust(8) + " " + " ".join(f"{x * 1e3:6.3g}" for x in gx)]
    lines += [f"  {y * 1e3:8.3g} " + " ".join(f"{p:6.2f}" for p in row) for y, row in zip(gy, pmap)]
    return lines


def _check_montecarlo(y_max: float) -> None:
    """Bounds of --range (a length: finite, open at 0), before any model is built; the integer options
    (--samples, --grid, --chunk, --seed, --workers) are bounded by their min/max (samples x operating
    points <= MAX_MODELS is checked in run())."""
    from nanopos import validate as V
    from nanopos.flexure import montecarlo as mc

    V.in_range("--range", y_max, 0.0, mc.MAX_HALF_RANGE, "m", what="a half range", lo_open=True)
