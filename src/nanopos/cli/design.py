"""``nanopos design ...``: Chapter II design tools (MMA, trade-off, bearing, wire, thermal).

Lengths in metres, powers in watts, frequencies in hertz.  Defaults are the thesis design.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Optional

import numpy as np
import typer

from nanopos.cli.common import emit_json, with_unit_keys
from nanopos.errors import NanoposError
from nanopos.plotting import check_figure_path, save_figure

app = typer.Typer(no_args_is_help=True,
                  help="Chapter II design tools: MMA, trade-off, bearing, wire, thermal.")

_PLOT_HELP = "Write a figure to FILE (.png, .pdf or .svg)."
_FORCE_HELP = "Overwrite an existing --plot file."

#: unit suffix of every dimensional key in the ``--json`` outputs of ``nanopos design`` (SI units;
#: keys not listed are dimensionless or not numbers)
JSON_UNITS = {
    # mma (MMADesign.summary) and its cross-checks
    "wire_diameter": "m", "resistance": "ohm", "inductance": "h", "electrical_time_constant": "s",
    "force_constant": "n_per_a", "force_constant_min": "n_per_a", "actuator_constant": "n_per_sqrt_w",
    "moving_mass": "kg", "beta": "sqrt_hz", "beta_lumped": "sqrt_hz", "max_current": "a",
    "max_voltage_at_power": "v", "force_at_max_current": "n", "force_at_power_limit": "n",
    "reluctance_force_at_stroke": "n", "peak_iron_flux_density": "t", "stroke": "m", "power_limit": "w",
    "voltage_limit": "v", "electrical_corner_frequency": "hz", "ironfree_force_constant_fe": "n_per_a",
    "ironfree_force_constant_magpylib": "n_per_a", "radial_stiffness": "n_per_m",
    # proportions
    "magnet_radius": "m", "coil_thickness": "m", "coil_length": "m", "magnet_length": "m",
    "beta_fe": "sqrt_hz", "beta_fe_thesis_design": "sqrt_hz",
    # tradeoff
    "max_natural_frequency": "hz", "actuator_mass": "kg", "stage_mass": "kg", "power": "w",
    "scan_frequency": "hz", "best_actuator_mass_for_fixed_beta": "kg", "natural_frequency": "hz",
    "power_needed": "w", "range_reachable": "m",
    # wire
    "current_at_power": "a", "voltage_at_power": "v", "max_current_with_voltage_limit": "a",
    # thermal
    "duration": "s", "final_rise": "k", "peak_abs_rise": "k", "encoder_expansion": "m",
}


def _check_plot(path: Path | None, force: bool) -> None:
    """Validate a --plot target before any computation."""
    if path is not None:
        check_figure_path(path, force)


def _save_plot(fig, path: Path | None, force: bool) -> None:
    if path is None:
        return
    save_figure(fig, path, overwrite=force, dpi=120)
    typer.echo(f"wrote {path}", err=True)


MIN_LENGTH, MAX_LENGTH = 1e-6, 1.0   # m: dimensions accepted (MMA wire and stroke, bearing)
MIN_MASS, MAX_MASS = 1e-6, 1e3       # kg
MAX_FE_CELLS = 12_000     # FE elements in the device region (about a minute of solving at most)
_MESH_HELP = (f"FE mesh preset: coarse, medium or fine (the device region may need at most {MAX_FE_CELLS} "
              "elements: outer radius x length over the element size).")


def _drive_limits() -> tuple[float, float, str]:
    """Driver rating [W] and supply limit [V] of the bundled driver set, and where they come from."""
    from nanopos import params

    dr = params.load("driver")
    return dr.value("power_rating"), dr.value("supply_voltage_limit"), "parameter set 'driver'"


def _check_drive(power: float | None, voltage: float | None, power_opt: str = "--power",
                 voltage_opt: str = "--voltage-limit") -> None:
    """Refuse a power above the driver rating or a voltage above the supply (both positive, finite)."""
    rating, supply, where = _drive_limits()
    for opt, v, unit in ((power_opt, power, "W"), (voltage_opt, voltage, "V")):
        if v is not None and not (math.isfinite(v) and v > 0):
            raise NanoposError(f"{opt} must be positive and finite [{unit}], got {v:g}")
    if power is not None and power > rating:
        raise NanoposError(f"{power_opt} {power:g} W is above the driver rating of {rating:g} W (by "
                           f"{power - rating:g} W); the rating is {where}, key power_rating (§2.3)")
    if voltage is not None and voltage > supply:
        raise NanoposError(f"{voltage_opt} {voltage:g} V is above the {supply:g} V supply limit (by "
                           f"{voltage - supply:g} V); the limit is {where}, key supply_voltage_limit (§2.3.1)")


def _check_values(**checks) -> None:
    """``option=(value, lo, hi, unit)``: a given value must be finite in [lo, hi] (in unit)."""
    from nanopos import validate as V

    nouns = {"m": "a length", "kg": "a mass", "Hz": "a frequency", "W": "a power", "N/m": "a stiffness",
             "": "a fraction", "sqrt(Hz)": "a dynamic actuator constant"}
    for name, (value, lo, hi, unit) in checks.items():
        if value is not None:
            V.in_range("--" + name.replace("_", "-"), value, lo, hi, unit, what=nouns.get(unit, "a value"))


def _check_mma_numbers(power, voltage, stroke, wire_diameter, fill, plot, force) -> None:
    """--plot target, drive limits and the ranges of ``design mma``'s own numbers (MMAGeometry checks the rest)."""
    _check_plot(plot, force)
    _check_drive(power, voltage, "--power", "--voltage")
    _check_values(stroke=(stroke, MIN_LENGTH, MAX_LENGTH, "m"), wire_diameter=(wire_diameter, MIN_LENGTH, 0.1, "m"),
                  fill=(fill, 1e-3, 1.0, ""))


def _check_fe_size(g, mesh: str, stroke: float | None):
    """``g``, or a refusal if its FE mesh would exceed :data:`MAX_FE_CELLS` elements in the device region."""
    from nanopos.actuator.magnetics import mesh_size

    h = mesh_size(g, mesh)
    length = max(g.back_iron_length, 2 * g.coil_length + g.coil_separation, g.magnet_length + 2 * (stroke or 0.0))
    n_r, n_z = g.outer_radius / h, length / h
    cells = float(math.ceil(n_r)) * math.ceil(n_z) if math.isfinite(n_r * n_z) else math.inf
    if cells > MAX_FE_CELLS:
        raise NanoposError(f"the FE mesh would need about {cells:.3g} elements in the device region (at most "
                           f"{MAX_FE_CELLS}): outer radius {g.outer_radius * 1e3:.4g} mm x length "
                           f"{length * 1e3:.4g} mm "
                           f"over {h * 1e3:.3g} mm elements (--mesh {mesh}); reduce --coil-thickness or the other "
                           "dimensions relative to --magnet-radius, or use a coarser --mesh")
    return g


def _print_table(rows: list[tuple[str, str]]) -> None:
    w = max(len(k) for k, _ in rows)
    for k, v in rows:
        typer.echo(f"{k:<{w}}  {v}")


@app.command("mma")
def mma_cmd(
    magnet_radius: Annotated[Optional[float], typer.Option(help="Magnet radius r_m \\[m] (thesis 12.7e-3).")] = None,
    magnet_length: Annotated[Optional[float], typer.Option(help="Magnet length l_m \\[m] (thesis 25.4e-3).")] = None,
    coil_thickness: Annotated[Optional[float], typer.Option(
        help="Coil radial thickness t_c \\[m] (thesis 15e-3).")] = None,
    coil_length: Annotated[Optional[float], typer.Option(
        help="Axial length of each coil l_c \\[m] (thesis 26e-3).")] = None,
    coil_separation: Annotated[Optional[float], typer.Option(
        help="Axial gap between the coils l_g \\[m] (thesis 10e-3).")] = None,
    back_iron_thickness: Annotated[Optional[float], typer.Option(
        help="Back-iron thickness t_s \\[m] (thesis 7.6e-3).")] = None,
    back_iron_length: Annotated[Optional[float], typer.Option(help="Back-iron length l_s \\[m] (thesis 65e-3).")] = None,
    iron_mu_r: Annotated[Optional[float], typer.Option(help="Relative permeability of the (linear) back iron.")] = None,
    wire_diameter: Annotated[Optional[float], typer.Option(
        help="Bare wire diameter d \\[m] (thesis 0.455e-3, 25 AWG).")] = None,
    fill: Annotated[Optional[float], typer.Option(
        help="Copper fill factor of the winding window (assumed 0.63).")] = None,
    stroke: Annotated[Optional[float], typer.Option(help="Design stroke Delta_0 (one side) \\[m] (thesis 5e-3).")] = None,
    power: Annotated[Optional[float], typer.Option(
        help="Power limit \\[W] (thesis 20; refused above the driver rating).")] = None,
    voltage: Annotated[Optional[float], typer.Option(help="Supply voltage limit \\[V] (thesis 25).")] = None,
    mesh: Annotated[str, typer.Option(help=_MESH_HELP)] = "coarse",
    radial: Annotated[bool, typer.Option("--radial", help="Also compute the negative radial stiffness "
                                         "(see --radial-engine).")] = False,
    radial_engine: Annotated[str, typer.Option(
        help="Radial stiffness engine: fe (m = 1 Fourier-mode FE, about a "
        "second) or mmr (magpylib-material-response 3-D, minutes, cached).")] = "fe",
    json_out: Annotated[bool, typer.Option("--json", help="Print the results as JSON (SI units).")] = False,
    plot: Annotated[Optional[Path], typer.Option(
        "--plot", metavar="FILE", help=_PLOT_HELP + " K_t(x) and F0(x).")] = None,
    force: Annotated[bool, typer.Option("--force", help=_FORCE_HELP)] = False,
) -> None:
    """Evaluate a moving magnet actuator: FE force-stroke profile, K_t/sqrt(R), beta, coil, limits."""
    _check_mma_numbers(power, voltage, stroke, wire_diameter, fill, plot, force)
    from nanopos.actuator import MMAGeometry, mma_design

    over = {k: v for k, v in dict(magnet_radius=magnet_radius, magnet_length=magnet_length,
                                  coil_thickness=coil_thickness, coil_length=coil_length,
                                  coil_separation=coil_separation, back_iron_thickness=back_iron_thickness,
                                  back_iron_length=back_iron_length, iron_relative_permeability=iron_mu_r).items()
            if v is not None}
    g = _check_fe_size(MMAGeometry.from_params(**over), mesh, stroke)
    d = mma_design(g, wire_diameter=wire_diameter, copper_fill=fill, stroke=stroke, power_limit=power,
                   voltage_limit=voltage, mesh=mesh)
    out = d.summary()
    # built-in cross-check of the FE engine: iron-free FE vs magpylib's analytic magnet field at x = 0
    from nanopos.actuator.ironfree import force_constant_ironfree
    from nanopos.actuator.magnetics import coil_solve

    out["ironfree_force_constant_fe"] = float(coil_solve(g, d.turns_per_coil, x=[0.0], mesh=mesh,
                                                         iron=False).force_constant[0])
    out["ironfree_force_constant_magpylib"] = float(force_constant_ironfree(g, d.turns_per_coil, [0.0])[0])
    if radial:
        from nanopos.actuator.radial import radial_stiffness

        out["radial_stiffness"] = radial_stiffness(g, engine=radial_engine, mesh=mesh)
        out["radial_stiffness_engine"] = radial_engine
    if json_out:
        emit_json(with_unit_keys(out, JSON_UNITS))
    else:
        rows = [("turns per coil", f"{d.turns_per_coil:.0f}"), ("resistance", f"{d.resistance:.2f} ohm"),
                ("inductance (FE)", f"{d.inductance*1e3:.1f} mH"),
                ("electrical time constant", f"{d.electrical_time_constant*1e3:.2f} ms "
                 f"({1/(2*math.pi*d.electrical_time_constant):.1f} Hz)"),
                ("K_t at centre", f"{d.force_constant:.2f} N/A"),
                ("K_t iron-free: FE / magpylib", f"{out['ironfree_force_constant_fe']:.2f} / "
                 f"{out['ironfree_force_constant_magpylib']:.2f} N/A"),
                ("force non-uniformity", f"{d.nonuniformity*100:.2f} % over +/-{d.stroke*1e3:g} mm"),
                ("actuator constant K_t/sqrt(R)", f"{d.actuator_constant:.3f} N/sqrt(W)"),
                ("moving mass (magnet)", f"{d.moving_mass*1e3:.1f} g"),
                ("beta (FE)", f"{d.beta:.2f} sqrt(Hz)"), ("beta (lumped Eq. 2.6)", f"{d.beta_lumped:.2f} sqrt(Hz)"),
                ("max continuous current", f"{d.max_current:.3f} A"),
                ("voltage at power limit", f"{d.max_voltage_at_power:.1f} V"),
                ("force at max current", f"{d.force_at_max_current:.2f} N"),
                ("reluctance force at +stroke", f"{d.reluctance_force_at_stroke:.3f} N"),
                ("peak back-iron |B| (bound)", f"{d.peak_iron_flux_density:.3f} T")]
        if radial:
            rows.append((f"radial stiffness ({radial_engine})", f"{out['radial_stiffness']/1e3:.3f} N/mm"))
        _print_table(rows)
        for w in d.warnings:
            typer.echo(f"warning: {w}", err=True)
    if plot is not None:
        from nanopos.actuator.ironfree import force_constant_ironfree
        from nanopos.actuator.plots import fig_force_profile

        c = d.curves
        fig = fig_force_profile(c["x_kt"], c["kt"], c["x_f0"], c["f0"],
                                force_constant_ironfree(g, d.turns_per_coil, c["x_kt"]))
        _save_plot(fig, plot, force)


@app.command("proportions")
def proportions_cmd(
    stroke: Annotated[float, typer.Option(help="Stroke Delta_0 \\[m]; sets l_m >= 2 Delta_0 + l_g (Eq. 2.10).")] = 5e-3,
    coil_separation: Annotated[float, typer.Option(help="Coil separation l_g \\[m].")] = 10e-3,
    magnet_length: Annotated[Optional[float], typer.Option(help="Fix l_m \\[m] (default: the Eq. 2.10 minimum).")] = None,
    max_outer_radius: Annotated[float, typer.Option(help="Radial size limit \\[m] (0 for none).")] = 36.8e-3,
    engine: Annotated[str, typer.Option(help="lumped: Eq. (2.6) over r_m, t_c and l_c; fe: FE beta over r_m and "
                                        "t_c at the thesis' l_m and l_c (a few seconds).")] = "lumped",
    json_out: Annotated[bool, typer.Option("--json", help="Print the optimum as JSON (SI units).")] = False,
    plot: Annotated[Optional[Path], typer.Option(
        "--plot", metavar="FILE", help=_PLOT_HELP + " beta map (Fig. 2.6).")] = None,
    force: Annotated[bool, typer.Option("--force", help=_FORCE_HELP)] = False,
) -> None:
    """Best magnet radius / coil thickness (/ coil length) for beta under Eqs. (2.10)-(2.11) and a size limit."""
    _check_plot(plot, force)
    if stroke == 0:   # negative, non-finite and too long strokes: refused by the optimiser itself
        raise NanoposError("--stroke must be a positive length [m]: a zero stroke makes Eq. (2.10) degenerate "
                           "(the magnet only needs to span the coil gap)")
    _check_values(magnet_length=(magnet_length, MIN_LENGTH, MAX_LENGTH, "m"))
    # the optimiser refuses negative and non-finite ones itself; huge ones (1e308) overflowed it
    for opt, v in (("--coil-separation", coil_separation), ("--max-outer-radius", max_outer_radius)):
        if math.isfinite(v) and v > MAX_LENGTH:
            raise NanoposError(f"{opt} must be a length of at most {MAX_LENGTH:g} m, got {v:g}")
    from nanopos.actuator import mma as lm

    if engine not in ("lumped", "fe"):
        raise NanoposError(f"unknown engine '{engine}'; choose lumped or fe")
    if engine == "fe":
        from nanopos.actuator.profile import beta_map_fe, optimise_proportions_fe

        o = optimise_proportions_fe(stroke=stroke, max_outer_radius=max_outer_radius or None)
        res = {"magnet_radius": o.magnet_radius, "coil_thickness": o.coil_thickness, "beta_fe": o.beta,
               "beta_fe_thesis_design": o.beta_design, "evaluations": o.evaluations,
               "active_constraints": list(o.active)}
        if json_out:
            emit_json(with_unit_keys(res, JSON_UNITS))
        else:
            _print_table([("magnet radius", f"{o.magnet_radius*1e3:.2f} mm"),
                          ("coil thickness", f"{o.coil_thickness*1e3:.2f} mm"),
                          ("beta (FE)", f"{o.beta:.2f} sqrt(Hz) (thesis design {o.beta_design:.2f})"),
                          ("active constraints", ", ".join(o.active) or "none")])
        if plot is not None:
            from nanopos.actuator.plots import fig_beta_map

            r = np.linspace(6e-3, 20e-3, 6)
            t = np.linspace(5e-3, 25e-3, 6)
            _save_plot(fig_beta_map(r, t, beta_map_fe(r, t), optimum=(o.magnet_radius, o.coil_thickness)),
                       plot, force)
        return

    opt = lm.optimise_proportions(stroke=stroke, coil_separation=coil_separation, magnet_length=magnet_length,
                                  max_outer_radius=max_outer_radius or None)
    res = {"magnet_radius": opt.magnet_radius, "coil_thickness": opt.coil_thickness,
           "coil_length": opt.coil_length, "magnet_length": opt.magnet_length, "beta_lumped": opt.beta,
           "active_constraints": list(opt.active)}
    if json_out:
        emit_json(with_unit_keys(res, JSON_UNITS))
    else:
        _print_table([("magnet length", f"{opt.magnet_length*1e3:.2f} mm"),
                      ("magnet radius", f"{opt.magnet_radius*1e3:.2f} mm"),
                      ("coil thickness", f"{opt.coil_thickness*1e3:.2f} mm"),
                      ("coil length", f"{opt.coil_length*1e3:.2f} mm"),
                      ("beta (lumped)", f"{opt.beta:.2f} sqrt(Hz)"),
                      ("active constraints", ", ".join(opt.active) or "none")])
    if plot is not None:
        from nanopos.actuator.plots import fig_beta_map

        r = np.linspace(4e-3, 25e-3, 60)
        t = np.linspace(3e-3, 25e-3, 60)
        B = lm.beta_map(r, t, opt.magnet_length, opt.coil_length)
        _save_plot(fig_beta_map(r, t, B, optimum=(opt.magnet_radius, opt.coil_thickness)), plot, force)


@app.command("tradeoff")
def tradeoff_cmd(
    beta: Annotated[float, typer.Option(help="Dynamic actuator constant beta \\[sqrt(Hz)] (thesis 14).")] = 14.0,
    actuator_mass: Annotated[float, typer.Option(help="Actuator moving mass m_a \\[kg] (thesis 0.106).")] = 0.106,
    stage_mass: Annotated[float, typer.Option(help="Stage mass m \\[kg] (thesis 0.042).")] = 0.042,
    power: Annotated[float, typer.Option(help="Power \\[W] (thesis 20; refused above the driver rating).")] = 20.0,
    stroke: Annotated[float, typer.Option(help="Scan amplitude Delta_0 \\[m] (thesis 5e-3).")] = 5e-3,
    scan_frequency: Annotated[float, typer.Option(help="Scan frequency \\[Hz] (thesis 10).")] = 10.0,
    natural_frequency: Annotated[Optional[float], typer.Option(help="If given \\[Hz]: also the power needed and the "
                                                               "range reachable at this natural frequency.")] = None,
    driver_rating: Annotated[Optional[float], typer.Option(help="Driver power rating \\[W] (default: driver.toml "
                                                           "power_rating, 20).")] = None,
    json_out: Annotated[bool, typer.Option("--json", help="Print the results as JSON (SI units, Hz).")] = False,
    plot: Annotated[Optional[Path], typer.Option(
        "--plot", metavar="FILE", help=_PLOT_HELP + " f_n,max vs power.")] = None,
    force: Annotated[bool, typer.Option("--force", help=_FORCE_HELP)] = False,
) -> None:
    """Eq. (2.9): the highest natural frequency an MMA stage can have, and the inverse questions."""
    _check_plot(plot, force)
    _check_values(scan_frequency=(scan_frequency, 1e-3, 1e5, "Hz"), beta=(beta, 1e-3, 1e4, "sqrt(Hz)"))
    from nanopos import params
    from nanopos.actuator import tradeoff as tr

    if driver_rating is None:
        driver_rating = params.bundled("driver").value("power_rating")
    fn = float(tr.max_natural_frequency(beta, actuator_mass, stage_mass, power, stroke, scan_frequency,
                                        driver_rating))
    res = {"max_natural_frequency": fn, "beta": beta, "actuator_mass": actuator_mass, "stage_mass": stage_mass,
           "power": power, "stroke": stroke, "scan_frequency": scan_frequency,
           "best_actuator_mass_for_fixed_beta": float(tr.best_actuator_mass(beta, stage_mass))}
    if natural_frequency is not None:
        res["natural_frequency"] = natural_frequency
        res["power_needed"] = float(tr.power_needed(beta, actuator_mass, stage_mass, natural_frequency, stroke,
                                                    scan_frequency))
        rr = float(tr.range_reachable(beta, actuator_mass, stage_mass, natural_frequency, power, scan_frequency,
                                      driver_rating))
        res["range_reachable"] = rr if math.isfinite(rr) else None
    if json_out:
        emit_json(with_unit_keys(res, JSON_UNITS))
    else:
        rows = [("max natural frequency", f"{fn:.2f} Hz")]
        if natural_frequency is not None:
            rows.append((f"power needed at {natural_frequency:g} Hz", f"{res['power_needed']:.2f} W"))
            rows.append((f"range reachable at {natural_frequency:g} Hz",
                         "unbounded (at resonance)" if res["range_reachable"] is None
                         else f"+/-{res['range_reachable']*1e3:.3f} mm"))
        _print_table(rows)
    if plot is not None:
        from nanopos.actuator.plots import fig_tradeoff

        P = np.linspace(0.5, driver_rating, 60)
        bs = [beta / 2, beta, 2 * beta]
        curves = [tr.max_natural_frequency(b, actuator_mass, stage_mass, P, stroke, scan_frequency, driver_rating)
                  for b in bs]
        _save_plot(fig_tradeoff(bs, P, curves, (power, fn)), plot, force)


@app.command("wire")
def wire_cmd(
    power: Annotated[float, typer.Option(help="Power to dissipate \\[W] (thesis 20).")] = 20.0,
    voltage_limit: Annotated[float, typer.Option(help="Supply voltage limit \\[V] (thesis 25).")] = 25.0,
    gauge_min: Annotated[int, typer.Option(min=0, help="Thickest AWG gauge to list.")] = 18,
    gauge_max: Annotated[int, typer.Option(max=46, help="Thinnest AWG gauge to list.")] = 32,
    fill: Annotated[Optional[float], typer.Option(help="Copper fill factor (assumed 0.63).")] = None,
    json_out: Annotated[bool, typer.Option("--json", help="Print the table as JSON (SI units).")] = False,
    plot: Annotated[Optional[Path], typer.Option(
        "--plot", metavar="FILE", help=_PLOT_HELP + " Fig. 2.9 analog.")] = None,
    force: Annotated[bool, typer.Option("--force", help=_FORCE_HELP)] = False,
) -> None:
    """Wire-gauge trade-off of current vs voltage at a fixed power (Fig. 2.9) for the thesis coil window."""
    _check_plot(plot, force)
    from nanopos import params
    from nanopos.actuator import coil
    from nanopos.actuator.geometry import MMAGeometry

    if gauge_min > gauge_max:      # 0 <= --gauge-min and --gauge-max <= 46: min/max of the options
        raise NanoposError(f"gauges must satisfy 0 <= gauge-min <= gauge-max <= 46, got {gauge_min}..{gauge_max}")
    _check_drive(power, voltage_limit)
    _check_values(fill=(fill, 1e-3, 1.0, ""))
    ps = params.load("mma")
    g = MMAGeometry.from_params(ps)
    f = ps.value("copper_fill") if fill is None else fill
    gauges = np.arange(gauge_min, gauge_max + 1)
    d = coil.awg_diameter(gauges)
    tab = coil.wire_tradeoff(d, g.coil_inner_radius, g.coil_thickness, g.coil_length, f, power,
                             int(ps.value("n_coils")), ps.value("copper_resistivity"))
    imax = coil.max_continuous_current(tab["resistance"], power, voltage_limit)
    ok = tab["voltage"] <= voltage_limit
    # the thinnest wire whose voltage at full power stays under the limit
    choice = int(gauges[ok][-1]) if np.any(ok) else None
    rows = [{"awg": int(a), "wire_diameter": float(di), "turns_per_coil": float(n), "resistance": float(r),
             "current_at_power": float(i), "voltage_at_power": float(v), "max_current_with_voltage_limit": float(m)}
            for a, di, n, r, i, v, m in zip(gauges, d, tab["turns_per_coil"], tab["resistance"], tab["current"],
                                            tab["voltage"], imax)]
    if json_out:
        emit_json(with_unit_keys({"power": power, "voltage_limit": voltage_limit, "copper_fill": f, "rows": rows,
                                  "thinnest_gauge_within_voltage_limit": choice}, JSON_UNITS))
    else:
        typer.echo(f"{'AWG':>4} {'d [mm]':>7} {'N/coil':>7} {'R [ohm]':>8} {'I@P [A]':>8} {'V@P [V]':>8} "
                   f"{'Imax [A]':>8}")
        for r in rows:
            typer.echo(f"{r['awg']:>4} {r['wire_diameter']*1e3:7.3f} {r['turns_per_coil']:7.0f} "
                       f"{r['resistance']:8.2f} {r['current_at_power']:8.3f} {r['voltage_at_power']:8.2f} "
                       f"{r['max_current_with_voltage_limit']:8.3f}")
        typer.echo(f"thinnest gauge with V <= {voltage_limit:g} V at {power:g} W: {choice}")
    if plot is not None:
        from nanopos.actuator.plots import fig_wire_tradeoff

        _save_plot(fig_wire_tradeoff(d, tab["current"], tab["voltage"], voltage_limit,
                                     ps.value("wire_diameter"), gauges), plot, force)


@app.command("bearing")
def bearing_cmd(
    thickness: Annotated[Optional[float], typer.Option(help="Beam thickness T \\[m] (thesis 0.75e-3).")] = None,
    width: Annotated[Optional[float], typer.Option(help="Beam width W \\[m] (thesis 25.4e-3).")] = None,
    length: Annotated[Optional[float], typer.Option(help="Beam length L \\[m] (thesis 80e-3).")] = None,
    spacing: Annotated[Optional[float], typer.Option(help="Beam spacing B \\[m] (thesis 40e-3).")] = None,
    stroke: Annotated[Optional[float], typer.Option(help="Stroke (one side) \\[m] (thesis 5e-3).")] = None,
    stage_mass: Annotated[Optional[float], typer.Option(help="Stage mass \\[kg] (thesis 0.042).")] = None,
    moving_mass: Annotated[Optional[float], typer.Option(help="Actuator moving mass \\[kg] (thesis 0.106).")] = None,
    negative_stiffness: Annotated[Optional[float], typer.Option(help="Actuator's destabilising off-axis stiffness "
                                                                "\\[N/m] (thesis 1.3e3).")] = None,
    json_out: Annotated[bool, typer.Option("--json", help="Print the results as JSON (SI units; each key ends in "
                                                                  "its unit, e.g. motion_stiffness_n_per_m).")] = False,
) -> None:
    """Double-parallelogram flexure bearing (wraps nanopos.flexure.bearing): stiffness, stroke, f_n, off-axis."""
    m, L = (MIN_LENGTH, MAX_LENGTH)
    _check_values(thickness=(thickness, m, L, "m"), width=(width, m, L, "m"), length=(length, m, L, "m"),
                  spacing=(spacing, m, L, "m"), stroke=(stroke, m, L, "m"),
                  stage_mass=(stage_mass, MIN_MASS, MAX_MASS, "kg"), moving_mass=(moving_mass, 0.0, MAX_MASS, "kg"),
                  negative_stiffness=(negative_stiffness, 0.0, 1e9, "N/m"))
    from nanopos.flexure import bearing as fb

    kw = {k: v for k, v in dict(thickness=thickness, width=width, length=length, spacing=spacing, stroke=stroke,
                                stage_mass=stage_mass, moving_mass=moving_mass,
                                negative_stiffness=negative_stiffness).items() if v is not None}
    b = fb.thesis_bearing(**kw)
    if json_out:
        # unit in every key; float64 values (the thesis stiffness 2884.010009765625 N/m is the
        # exact value of 2 x 12 E I / L^3 for the decimal inputs, not a float32 rounding)
        emit_json(b.as_unit_dict())
    else:
        _print_table([("motion stiffness", f"{b.motion_stiffness/1e3:.3f} N/mm"),
                      ("safety factor at stroke", f"{b.safety_factor:.2f}"),
                      ("natural frequency", f"{b.natural_frequency:.2f} Hz"),
                      ("off-axis X at stroke", f"{b.offaxis_x_stiffness/1e3:.1f} N/mm"),
                      ("off-axis Z at stroke", f"{b.offaxis_z_stiffness/1e3:.1f} N/mm"),
                      ("snap-in margin", (f"{b.snap_in_margin:.1f}" if math.isfinite(b.snap_in_margin) else
                                          "unbounded (no negative stiffness)")
                       + f" ({'stable' if b.snap_in_stable else 'UNSTABLE'})")])


@app.command("thermal")
def thermal_cmd(
    tms: Annotated[bool, typer.Option("--tms/--no-tms", help="With or without the thermal management system.")] = True,
    power: Annotated[float, typer.Option(help="Coil power \\[W] (thesis 20).")] = 20.0,
    hours: Annotated[float, typer.Option(help="Duration \\[h] (thesis 4).")] = 4.0,
    design_target: Annotated[str, typer.Option(
        help="Node held at room temperature in steady state by the "
        "heat-pipe sizing: bobbin (the thesis' rule), coil, housing, magnet, frame, "
        "stage.")] = "bobbin",
    json_out: Annotated[bool, typer.Option("--json", help="Print final and peak rises as JSON (kelvin).")] = False,
    plot: Annotated[Optional[Path], typer.Option("--plot", metavar="FILE", help=_PLOT_HELP +
                                                 " Fig. 2.18 analog (both cases).")] = None,
    force: Annotated[bool, typer.Option("--force", help=_FORCE_HELP)] = False,
) -> None:
    """Lumped thermal network of coil, bobbin, housing, heat pipes, ice packs and stage (Fig. 2.18)."""
    _check_plot(plot, force)
    from nanopos import params
    from nanopos.thermal import encoder_expansion, tms_run

    if not (math.isfinite(hours) and 1 / 3600 <= hours <= 48):   # 1 s .. 48 h (1e-300 h made LSODA spin)
        raise NanoposError(f"--hours must be a duration in [{1 / 3600:.6g}, 48] h (1 s to 48 h), got {hours:g}")
    _check_drive(power, None)
    from nanopos.thermal.network import NODES

    targets = [n for n in NODES if n != "ice"]
    if design_target not in targets:
        raise NanoposError(f"--design-target must be one of {', '.join(targets)}, got '{design_target}'")
    r = tms_run(tms, duration=hours * 3600, power=power, design_target=design_target)
    names = r["names"]
    ps = params.load("thermal")
    res = {"with_tms": tms, "power": power, "duration": hours * 3600,
           "final_rise": {n: float(r["rise"][k, -1]) for k, n in enumerate(names) if n != "ice"},
           "peak_abs_rise": {n: float(np.max(np.abs(r["rise"][k]))) for k, n in enumerate(names) if n != "ice"}}
    res["encoder_expansion"] = float(encoder_expansion(res["peak_abs_rise"]["stage"], ps.value("encoder_length"),
                                                       ps.value("encoder_cte")))
    if tms and r["melt"] is not None:
        res["ice_melt_fraction_end"] = float(r["melt"][-1])
    if json_out:
        emit_json(with_unit_keys(res, JSON_UNITS))
    else:
        rows = [(f"{n} rise at end", f"{v:.2f} degC") for n, v in res["final_rise"].items()]
        rows.append(("encoder expansion (10 mm, peak stage rise)", f"{res['encoder_expansion']*1e9:.1f} nm"))
        if "ice_melt_fraction_end" in res:
            rows.append(("ice melted at end", f"{res['ice_melt_fraction_end']*100:.0f} %"))
        _print_table(rows)
    if plot is not None:
        from nanopos.actuator.plots import fig_thermal

        a = tms_run(True, duration=hours * 3600, power=power, design_target=design_target)
        b = tms_run(False, duration=hours * 3600, power=power)
        _save_plot(fig_thermal(a["t"], a["rise"], b["rise"], names), plot, force)
