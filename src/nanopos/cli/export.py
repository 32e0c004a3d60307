"""``nanopos export c``: a controller (and a learned ILC input) as real-time C99 code.

    nanopos export c --controller single-axis --out rig/
    nanopos export c --controller xy --out rig/ --precision single --saturation 10
    nanopos export c --controller ctrl.toml --fs 10000 --out rig/ --ilc-table u_next.csv

Units at this edge: --in-scale in metres per input unit (e.g. 5e-9 for a 5 nm encoder count),
--dac-scale in output units per volt, --saturation in volts.  See docs/export.md.
"""

from __future__ import annotations

import re
from enum import Enum
from pathlib import Path
from typing import Annotated, Optional

import typer

from nanopos.cli.common import emit_json
from nanopos.errors import NanoposError, require

app = typer.Typer(no_args_is_help=True, context_settings={"help_option_names": ["-h", "--help"]},
                  help="Export controllers and ILC inputs as real-time code.")


class Precision(str, Enum):
    double = "double"
    single = "single"


class Form(str, Enum):
    sos = "sos"
    ss = "ss"


class AntiWindup(str, Enum):
    clamp = "clamp"
    none = "none"


def _stem(controller: str, label: str, several: bool) -> str:
    base = re.sub(r"[^A-Za-z0-9_]", "_", Path(controller).stem if controller.endswith(".toml") else controller)
    base = f"nanopos_{base}" if not base[:1].isalpha() or not base.startswith("nanopos") else base
    return f"{base}_{label}" if several else base


@app.command("c")
def c_code(
    controller: Annotated[str, typer.Option("--controller", help="single-axis, xy, a system/controller/model .toml.")],
    out: Annotated[Path, typer.Option("--out", help="Folder for NAME.h and NAME.c (created if missing).")],
    precision: Annotated[Precision, typer.Option("--precision", help="Arithmetic of the code.")] = Precision.double,
    form: Annotated[Form, typer.Option("--form", help="Second-order sections or the twin's state space.")] = Form.sos,
    axis: Annotated[Optional[str], typer.Option("--axis", help="One axis of a system (index or name); default every "
                                                "axis.")] = None,
    name: Annotated[Optional[str], typer.Option("--name", help="C prefix / file stem (default from --controller).")] = None,
    fs: Annotated[Optional[float], typer.Option("--fs", help="Loop rate \\[Hz] for controller/model files (default "
                                                "10000).")] = None,
    in_scale: Annotated[float, typer.Option("--in-scale", help="Metres per input unit (e.g. encoder count).")] = 1.0,
    dac_scale: Annotated[float, typer.Option("--dac-scale", help="Output units per volt (e.g. DAC codes/V).")] = 1.0,
    saturation: Annotated[Optional[float], typer.Option("--saturation", help="Command limit \\[V], symmetric.")] = None,
    anti_windup: Annotated[AntiWindup, typer.Option("--anti-windup", help="With --saturation.")] = AntiWindup.clamp,
    ilc_table: Annotated[Optional[Path], typer.Option("--ilc-table", help="Learned ILC input CSV (t_s,u_m) to "
                                                      "embed.")] = None,
    feedforward: Annotated[bool, typer.Option("--feedforward/--no-feedforward",
                                              help="Also export the system's command pre-filter (e.g. F(s)).")] = True,
    force: Annotated[bool, typer.Option("--force", help="Overwrite existing files.")] = False,
    as_json: Annotated[bool, typer.Option("--json", help="Print the numerics report as JSON.")] = False,
) -> None:
    """Write C99 code of the controller(s), checked for rounding; refuses an unstable realisation.

    Example: nanopos export c --controller single-axis --out rig/ && cc -std=c99 -c rig/*.c
    """
    from nanopos.export import export_c, load_sources, read_ilc_csv, realise

    require(saturation is None or saturation > 0, f"--saturation must be a positive limit [V], got {saturation}")
    ax = None if axis is None else (int(axis) if axis.lstrip("-").isdigit() else axis)
    srcs = load_sources(controller, ax, fs, feedforward=feedforward and axis is None)
    require(name is None or len(srcs) == 1, f"--name names one controller; {controller} gives {len(srcs)} "
                                            "(pick one with --axis)")
    table = read_ilc_csv(ilc_table, srcs[0].fs_hz) if ilc_table is not None else None
    reals = [realise(s, form.value) for s in srcs]
    done = []
    for s, r in zip(srcs, reals):
        stem = name or _stem(controller, s.label, len(srcs) > 1)
        is_ff = s.label == "ff"
        ex = export_c(r, out, stem, precision=precision.value, form=form.value, in_scale=1.0 if is_ff else in_scale,
                      out_scale=1.0 if is_ff else dac_scale, saturation=None if is_ff else saturation,
                      anti_windup=anti_windup.value, ilc_table=None if is_ff else table, overwrite=force)
        done.append(ex)
    if as_json:
        emit_json({"files": [[str(e.header), str(e.source)] for e in done],
                   "numerics": [{"name": e.name, **e.numerics} for e in done]})
        return
    for e in done:
        n = e.numerics
        typer.echo(f"wrote {e.header} and {e.source}: {e.realisation.description}, {form.value}, {precision.value}; "
                   f"{pole_move_text(n['max_rel_pole_move'])}, max |p| = {n['max_pole_radius']:.12g}")


def pole_move_text(rel_move: float) -> str:
    """How far rounding moved the poles, for the summary line.

    Parameters
    ----------
    rel_move : float
        The largest relative pole move max |dp|/|p| [-] (``max_rel_pole_move``).

    Returns
    -------
    str
        ``"poles unchanged by rounding (exact)"`` for 0, else ``"poles after rounding move by at most
        1.3e-16 (relative)"``.
    """
    if rel_move == 0:
        return "poles unchanged by rounding (exact)"
    return f"poles after rounding move by at most {rel_move:.2g} (relative)"


if __name__ == "__main__":  # pragma: no cover
    raise NanoposError("run through the nanopos command")
