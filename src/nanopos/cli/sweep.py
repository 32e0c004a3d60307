"""``nanopos sweep``: what-ifs of a system on the twin, one or a grid of them on dask.distributed."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from nanopos.cli.common import SYSTEM_HELP, emit_json
from nanopos.errors import NanoposError, require


def _grid(items: list[str] | None) -> dict[str, list[float]]:
    """``["axis.x.flexure.stiffness=2e3,3e3", ...]`` -> {key: [values]} (SI)."""
    import math

    out: dict[str, list[float]] = {}
    for item in items or []:
        require("=" in item, f"--grid expects KEY=V1,V2,..., got '{item}'")
        key, vals = item.split("=", 1)
        try:
            values = [float(v) for v in vals.split(",") if v.strip()]
        except ValueError:
            raise NanoposError(f"--grid {key}: values must be numbers separated by commas, got '{vals}'") from None
        require(values and all(math.isfinite(v) for v in values), f"--grid {key}: give finite values, got '{vals}'")
        require(key.strip() not in out, f"--grid {key} is given twice")
        out[key.strip()] = values
    require(bool(out), "give at least one --grid KEY=V1,V2,...")
    return out


def sweep(
    system: Annotated[str, typer.Option("--system", metavar="FILE|NAME", help=SYSTEM_HELP)],
    grid: Annotated[list[str], typer.Option(
        "--grid", metavar="KEY=V1,V2,...",
        help="Values of one design key (SI), repeatable: the sweep is their product.")] = None,
    workers: Annotated[int, typer.Option(
        "--workers", min=0, max=256, help="Local dask workers (0: in this process).")] = 2,
    scheduler: Annotated[str, typer.Option(
        "--scheduler", metavar="ADDRESS",
        help="An existing dask scheduler (tcp://host:8786) instead of a local cluster.")] = None,
    iterations: Annotated[int, typer.Option("--iterations", min=1, max=1000, help="ILC iterations per what-if.")] = 15,
    frequency_hz: Annotated[float, typer.Option(
        "--frequency-hz", help="Reference frequency [Hz] (one period per iteration).")] = 10.0,
    waveform: Annotated[str, typer.Option("--waveform", help="sine or triangle.")] = "sine",
    out: Annotated[Path, typer.Option("--out", help="Results (HDF5).")] = Path("sweep.h5"),
    plot: Annotated[Path, typer.Option("--plot", help="Figure of the results (png, pdf, svg).")] = None,
    force: Annotated[bool, typer.Option("--force", help="Overwrite --out / --plot.")] = False,
    json_out: Annotated[bool, typer.Option("--json", help="Print the results as JSON.")] = False,
) -> None:
    """Predicted converged ILC error on the twin for a grid of design changes (dask.distributed).

    Example: nanopos sweep --system examples/voice_coil_stage/stage.toml
             --grid axis.x.flexure.thickness=0.4e-3,0.5e-3,0.6e-3 --grid axis.x.actuator.force_constant=5,7.5
    """
    from nanopos.fileio import check_writable, save_figure_atomic
    from nanopos.sim.sweep import plot_sweep
    from nanopos.sim.sweep import sweep as run_sweep

    g = _grid(grid)
    check_writable(out, force)
    if plot is not None:
        check_writable(plot, force)
        require(plot.resolve() != out.resolve(), "--out and --plot name the same file")
    res = run_sweep(system, g, scheduler=scheduler, workers=workers, out_h5=out, overwrite=force,
                    progress=not json_out, iterations=iterations, frequency_hz=frequency_hz, waveform=waveform)
    if plot is not None:
        save_figure_atomic(plot_sweep(res), plot, overwrite=True, dpi=110)
    import math

    def clean(r: dict) -> dict:   # JSON has no NaN: a value not computed is null
        return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in r.items()
                if isinstance(v, (int, float, str, bool, type(None)))}
    if json_out:
        emit_json({"out": str(out), "plot": str(plot) if plot else None, "keys": list(g),
                   "wall_s": res.wall_s, "workers": res.workers, "results": [clean(r) for r in res.results]})
        return
    rms = res.array("final_rms_m")
    for vals, st, e in zip(res.values, res.status, rms):
        what = ", ".join(f"{k}={v:g}" for k, v in zip(res.keys, vals))
        typer.echo(f"  {what}: {st}" + (f", converged RMS error {e * 1e9:.2f} nm" if math.isfinite(e) else ""))
    typer.echo(f"wrote {out} ({len(res.status)} what-ifs in {res.wall_s:.1f} s on {res.workers} worker(s))"
               + (f" and {plot}" if plot else ""))
