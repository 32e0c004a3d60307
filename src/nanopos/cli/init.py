"""``nanopos init single-axis|xy --out FILE``: write an annotated system description to start from."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from nanopos.errors import require


def init(
    template: Annotated[str, typer.Argument(
        help="Starting point: single-axis (Ch. III stage) or xy (Ch. V).")] = "single-axis",
    *,  # --out is required (no default) yet comes after TEMPLATE's default: keyword-only
    out: Annotated[Path, typer.Option("--out", help="System file to write (.toml).")],
    force: Annotated[bool, typer.Option("--force", help="Overwrite an existing file.")] = False,
) -> None:
    """Write an annotated system description (every value with unit and source) to edit for your stage.

    Example: nanopos init xy --out my_stage.toml && nanopos simulate --system my_stage.toml circle --json
    """
    from nanopos.fileio import write_text_atomic
    from nanopos.system import load_system, normalise_name
    from nanopos.system.writer import to_toml

    require(out.suffix == ".toml", f"--out must name a .toml file, got '{out}'")
    sysd = load_system(normalise_name(template))
    path = write_text_atomic(out, to_toml(sysd), overwrite=force)
    typer.echo(f"wrote {path}: system '{sysd.name}' ({len(sysd.axes)} axis/axes, {sysd.rate_hz:g} Hz loop); "
               f"edit it and pass --system {path}")
