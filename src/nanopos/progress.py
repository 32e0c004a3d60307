"""One progress bar for long runs (Monte Carlo, sweeps): a context manager yielding ``advance()``."""

from __future__ import annotations

from contextlib import contextmanager
from typing import Callable, Iterator


@contextmanager
def progress_bar(description: str, total: int, enabled: bool = True) -> Iterator[Callable[[], None]]:
    """A transient rich progress bar of ``total`` steps; yields ``advance()`` (a no-op when disabled).

    Parameters
    ----------
    description : str
        Text shown left of the bar.
    total : int
        Number of steps of the bar.
    enabled : bool, default True
        False shows no bar (``rich`` is then not imported) and yields a no-op.

    Yields
    ------
    callable
        ``advance()``, taking no argument: advances the bar by one step.
    """
    if not enabled:
        yield lambda: None
        return
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeElapsedColumn

    prog = Progress("[progress.description]{task.description}", BarColumn(), MofNCompleteColumn(),
                    TimeElapsedColumn(), transient=True)
    prog.start()
    task = prog.add_task(description, total=total)
    try:
        yield lambda: prog.advance(task)
    finally:
        prog.stop()
