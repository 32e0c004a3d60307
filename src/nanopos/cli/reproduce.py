"""``nanopos reproduce``: compute the registered thesis claims and write the report."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

from nanopos.errors import NanoposError


def reproduce(
    only: Annotated[str, typer.Option(
        "--only", metavar="CHAPTERS",
        help="Comma-separated chapters to reproduce: ch2, appb, ch3, ch4, ch5 (default: all).")] = None,
    out: Annotated[Path, typer.Option(
        "--out", metavar="DIR",
        help="Output folder for results.json, report.html and figures/.")] = Path("nanopos-report"),
    force: Annotated[bool, typer.Option(
        "--force",
        help="Write into DIR even if it holds files that are not a nanopos report.")] = False,
) -> None:
    """Compute the thesis' registered claims; write DIR/results.json, DIR/report.html, DIR/figures/."""
    from nanopos.reproduce.registry import parse_chapters, run_reproduction

    parse_chapters(only)
    if out.exists() and not out.is_dir():
        raise NanoposError(f"--out {out} exists and is not a folder")
    if out.is_dir() and any(out.iterdir()) and not (out / "results.json").exists() and not force:
        raise NanoposError(f"--out {out} holds other files and is not a nanopos report; "
                           "choose another folder or pass --force")
    console = Console(stderr=True)
    with Progress(TextColumn("[bold]{task.description:<60}"), BarColumn(), TextColumn("{task.completed}/{task.total}"),
                  TimeElapsedColumn(), console=console, transient=False) as progress:
        task = progress.add_task("starting", total=None)

        def on_progress(title: str, k: int, n: int) -> None:
            progress.update(task, description=title[:60], completed=k, total=n)

        result = run_reproduction(out, only, on_progress)
        progress.update(task, description="done", completed=progress.tasks[0].total)
    counts = result.by_status()
    console.print(" ".join(f"{k}: {v}" for k, v in counts.items()))
    console.print(f"wrote {out / 'results.json'} and {out / 'report.html'}")
    if result.errors:
        for name, err in result.errors.items():
            console.print(f"[red]producer {name} failed:[/red] {err.splitlines()[0]}")
        raise typer.Exit(1)
