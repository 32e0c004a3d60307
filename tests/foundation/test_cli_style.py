"""The CLI modules declare their options in typer's ``Annotated`` style (issue 15).

Old style: ``x: float = typer.Option(1.0, "--x", help=...)`` (the default inside the call);
new style: ``x: Annotated[float, typer.Option("--x", help=...)] = 1.0``.  Typer's docs advise the
second; mixing the two in one module is what this test prevents from coming back.
"""

from __future__ import annotations

import ast
import importlib
import inspect
from pathlib import Path

import pytest

CLI = Path(__file__).resolve().parents[2] / "src" / "nanopos" / "cli"

#: Modules in the Annotated style: every command module of the CLI.
CONVERTED = ["control", "design", "export", "flexure", "identify", "ilc", "init", "main", "reproduce", "simulate",
             "sweep"]


def _is_typer_param_call(node: ast.expr) -> bool:
    """``typer.Option(...)`` / ``typer.Argument(...)`` (or a bare ``Option(...)`` / ``Argument(...)``)."""
    if not isinstance(node, ast.Call):
        return False
    f = node.func
    if isinstance(f, ast.Attribute):
        return f.attr in ("Option", "Argument") and isinstance(f.value, ast.Name) and f.value.id == "typer"
    return isinstance(f, ast.Name) and f.id in ("Option", "Argument")


def old_style_defaults(source: str) -> list[str]:
    """``function:parameter (line)`` for every parameter whose default is a typer Option/Argument call."""
    found = []
    for fn in ast.walk(ast.parse(source)):
        if not isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
            continue
        a = fn.args
        pos = a.posonlyargs + a.args
        pairs = list(zip(pos[len(pos) - len(a.defaults):], a.defaults)) + list(zip(a.kwonlyargs, a.kw_defaults))
        found += [f"{fn.name}:{arg.arg} (line {arg.lineno})" for arg, d in pairs
                  if d is not None and _is_typer_param_call(d)]
    return found


def test_the_check_finds_the_old_style():
    old = ("import typer\n"
           "def f(x: float = typer.Option(1.0, '--x'), *, y: str = typer.Argument(...), z: int = 3):\n"
           "    pass\n")
    new = ("from typing import Annotated\nimport typer\n"
           "def f(x: Annotated[float, typer.Option('--x')] = 1.0, *, y: Annotated[str, typer.Argument()]):\n"
           "    pass\n")
    assert old_style_defaults(old) == ["f:x (line 2)", "f:y (line 2)"]
    assert old_style_defaults(new) == []


@pytest.mark.parametrize("name", CONVERTED)
def test_no_option_default_in_the_old_style(name):
    bad = old_style_defaults((CLI / f"{name}.py").read_text(encoding="utf-8"))
    assert not bad, (f"src/nanopos/cli/{name}.py: typer options in the default-value style (write "
                     f"`x: Annotated[T, typer.Option(...)] = default`): {', '.join(bad)}")


@pytest.mark.parametrize("name", CONVERTED)
def test_no_shared_option_object_as_a_default(name):
    """Also catches an OptionInfo reached through a name (``x: float = SHARED["x"]``), which ast cannot see."""
    from typer.models import ParameterInfo

    mod = importlib.import_module(f"nanopos.cli.{name}")
    fns = [fn for _, fn in inspect.getmembers(mod, inspect.isfunction) if fn.__module__ == mod.__name__]
    app = getattr(mod, "app", None)          # the commands registered on the module's app (nested ones too)
    if app is not None:
        fns += [c.callback for c in app.registered_commands if c.callback is not None]
        if app.registered_callback is not None and app.registered_callback.callback is not None:
            fns.append(app.registered_callback.callback)
    bad = sorted({f"{fn.__name__}:{p}" for fn in fns for p, v in inspect.signature(fn).parameters.items()
                  if isinstance(v.default, ParameterInfo)})
    assert not bad, f"src/nanopos/cli/{name}.py: typer.Option/Argument objects used as defaults: {', '.join(bad)}"
