"""The public API of every module (the CLI's aside) has numpydoc ``Parameters``/``Returns`` sections.

The API reference (``docs/api/*.md``, mkdocstrings, ``docstring_style: numpy``) is rendered from the
docstrings, so for the modules of :data:`MODULES` every public function or method with two or more
parameters (``self``/``cls`` not counted) must list each parameter in a ``Parameters`` section and,
unless it returns ``None``, have a ``Returns`` (or, for a generator, ``Yields``) section. A class
whose ``__init__`` takes two or more parameters must list them in the class docstring or in the
``__init__`` docstring (mkdocstrings merges the two), and every public dataclass lists its fields
(inherited ones too) in an ``Attributes`` section. The sources are parsed with :mod:`ast`, so
nothing is imported.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[2] / "src" / "nanopos"

#: every module of the package except the command line (whose help text is its documentation)
MODULES = sorted(
    str(path.relative_to(SRC)) for path in SRC.rglob("*.py") if path.relative_to(SRC).parts[0] != "cli"
)

_SECTION_NAMES = {
    "parameters",
    "other parameters",
    "returns",
    "yields",
    "receives",
    "raises",
    "warns",
    "warnings",
    "see also",
    "notes",
    "references",
    "examples",
    "attributes",
    "methods",
}


def parse_sections(doc: str) -> dict[str, list[str]]:
    """Split a (cleaned) numpydoc docstring into ``{section name (lower case): body lines}``.

    A section starts at a known header line followed by a line of dashes of the same length or
    longer; the text before the first header is stored under ``"summary"``.
    """
    lines = doc.expandtabs().splitlines()
    sections: dict[str, list[str]] = {"summary": []}
    current = "summary"
    i = 0
    while i < len(lines):
        line = lines[i]
        name = line.strip().lower()
        nxt = lines[i + 1].strip() if i + 1 < len(lines) else ""
        if (
            name in _SECTION_NAMES
            and nxt
            and set(nxt) == {"-"}
            and len(nxt) >= len(line.strip())
        ):
            current = name
            sections.setdefault(current, [])
            i += 2
            continue
        sections[current].append(line)
        i += 1
    return sections


_PARAM_LINE = re.compile(r"^(?P<names>\*{0,2}[A-Za-z_][\w]*(?:\s*,\s*\*{0,2}[A-Za-z_][\w]*)*)\s*(?::|$)")


def documented_params(section: list[str]) -> set[str]:
    """Names declared at the base indentation of a ``Parameters`` section body."""
    body = [ln for ln in section if ln.strip()]
    if not body:
        return set()
    base = min(len(ln) - len(ln.lstrip()) for ln in body)
    names: set[str] = set()
    for ln in body:
        if len(ln) - len(ln.lstrip()) != base:
            continue
        m = _PARAM_LINE.match(ln.strip())
        if m:
            for name in m.group("names").split(","):
                names.add(name.strip().lstrip("*"))
    return names


def _params(fn: ast.FunctionDef | ast.AsyncFunctionDef, method: bool) -> list[tuple[str, str]]:
    """``(name, kind)`` of the parameters, ``self``/``cls`` of a method left out."""
    a = fn.args
    out = [(p.arg, "pos") for p in (*a.posonlyargs, *a.args)]
    if method and out and not _is_static(fn):
        out = out[1:]
    if a.vararg is not None:
        out.append((a.vararg.arg, "var"))
    out.extend((p.arg, "kw") for p in a.kwonlyargs)
    if a.kwarg is not None:
        out.append((a.kwarg.arg, "var"))
    return out


def _is_static(fn: ast.AST) -> bool:
    return any(isinstance(d, ast.Name) and d.id == "staticmethod" for d in fn.decorator_list)


def _own_nodes(fn: ast.AST):
    """Nodes of a function body, not descending into nested functions, classes or lambdas."""
    stack = list(ast.iter_child_nodes(fn))
    while stack:
        node = stack.pop()
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef, ast.Lambda)):
            continue
        yield node
        stack.extend(ast.iter_child_nodes(node))


def _returns_value(fn: ast.FunctionDef | ast.AsyncFunctionDef) -> bool:
    if isinstance(fn.returns, ast.Constant) and fn.returns.value is None:
        return False
    if isinstance(fn.returns, ast.Name) and fn.returns.id in {"None", "NoReturn", "Never"}:
        return False
    return any(
        isinstance(n, ast.Return)
        and n.value is not None
        and not (isinstance(n.value, ast.Constant) and n.value.value is None)
        for n in _own_nodes(fn)
    )


def _is_generator(fn: ast.AST) -> bool:
    return any(isinstance(n, (ast.Yield, ast.YieldFrom)) for n in _own_nodes(fn))


def _is_property_like(fn: ast.AST) -> bool:
    for d in fn.decorator_list:
        name = d.attr if isinstance(d, ast.Attribute) else getattr(d, "id", "")
        if name in {"property", "cached_property", "setter", "overload"}:
            return True
    return False


def _cases(modules=None):
    """``(id, docstring, parameters, needs_returns, is_generator)`` for every checked callable."""
    cases = []
    for rel in MODULES if modules is None else modules:
        tree = ast.parse((SRC / rel).read_text(encoding="utf-8"), filename=rel)
        mod = rel[:-3].replace("/", ".")
        for node in tree.body:
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                if node.name.startswith("_") or _is_property_like(node):
                    continue
                cases.append((f"{mod}.{node.name}", ast.get_docstring(node), _params(node, False),
                              _returns_value(node), _is_generator(node)))
            elif isinstance(node, ast.ClassDef) and not node.name.startswith("_"):
                cls_doc = ast.get_docstring(node)
                for item in node.body:
                    if not isinstance(item, (ast.FunctionDef, ast.AsyncFunctionDef)):
                        continue
                    if item.name == "__init__":
                        params = _params(item, True)
                        if len(params) >= 2:
                            doc = "\n\n".join(
                                d for d in (cls_doc, ast.get_docstring(item)) if d
                            ) or None
                            cases.append((f"{mod}.{node.name}.__init__", doc, params, False, False))
                        continue
                    if item.name.startswith("_") or _is_property_like(item):
                        continue
                    cases.append((f"{mod}.{node.name}.{item.name}", ast.get_docstring(item),
                                  _params(item, True), _returns_value(item), _is_generator(item)))
    return [c for c in cases if len(c[2]) >= 2]


CASES = _cases()


def test_modules_have_cases():
    assert len(CASES) > 100


@pytest.mark.parametrize(("qualname", "doc", "params", "needs_returns", "is_gen"), CASES,
                         ids=[c[0] for c in CASES])
def test_numpydoc_sections(qualname, doc, params, needs_returns, is_gen):
    assert doc, f"{qualname} has no docstring"
    sections = parse_sections(doc)
    assert "parameters" in sections, f"{qualname}: no 'Parameters' section"
    listed = documented_params(sections["parameters"] + sections.get("other parameters", []))
    has_var = any(kind == "var" for _, kind in params)
    missing = [name for name, kind in params if name not in listed and kind != "var"]
    assert not missing, f"{qualname}: parameters not documented: {missing}"
    if has_var:
        var_names = [name for name, kind in params if kind == "var"]
        assert any(v in listed for v in var_names), f"{qualname}: {var_names} not documented"
    stale = listed - {name for name, _ in params}
    assert not stale, f"{qualname}: documents parameters it does not have: {sorted(stale)}"
    if needs_returns:
        key = "yields" if is_gen else "returns"
        assert key in sections or "returns" in sections, f"{qualname}: no '{key.title()}' section"
    if is_gen and not needs_returns:
        assert "yields" in sections, f"{qualname}: generator with no 'Yields' section"


def _is_dataclass(node: ast.ClassDef) -> bool:
    for d in node.decorator_list:
        target = d.func if isinstance(d, ast.Call) else d
        name = target.attr if isinstance(target, ast.Attribute) else getattr(target, "id", "")
        if name == "dataclass":
            return True
    return False


def _fields(node: ast.ClassDef, classes: dict[str, ast.ClassDef] | None = None) -> list[str]:
    """Annotated class-body names of a dataclass and of its bases defined in the same module
    (``classes``), ``ClassVar`` and private names left out."""
    out = []
    for base in node.bases:
        if classes and isinstance(base, ast.Name) and base.id in classes:
            out.extend(f for f in _fields(classes[base.id], classes) if f not in out)
    for item in node.body:
        if isinstance(item, ast.AnnAssign) and isinstance(item.target, ast.Name):
            if "ClassVar" in ast.unparse(item.annotation) or item.target.id.startswith("_"):
                continue
            if item.target.id not in out:
                out.append(item.target.id)
    return out


def _dataclass_cases(modules=None):
    """``(id, docstring, fields)`` of every public dataclass in the checked modules."""
    cases = []
    for rel in MODULES if modules is None else modules:
        tree = ast.parse((SRC / rel).read_text(encoding="utf-8"), filename=rel)
        mod = rel[:-3].replace("/", ".")
        classes = {n.name: n for n in tree.body if isinstance(n, ast.ClassDef)}
        for node in tree.body:
            if isinstance(node, ast.ClassDef) and not node.name.startswith("_") and _is_dataclass(node):
                fields = _fields(node, classes)
                if fields:
                    cases.append((f"{mod}.{node.name}", ast.get_docstring(node), fields))
    return cases


DATACLASS_CASES = _dataclass_cases()


@pytest.mark.parametrize(("qualname", "doc", "fields"), DATACLASS_CASES,
                         ids=[c[0] for c in DATACLASS_CASES])
def test_dataclass_attributes(qualname, doc, fields):
    """Every field of a public dataclass (inherited ones included) is listed in its ``Attributes``
    (or ``Parameters``/``Other Parameters``) section."""
    assert doc, f"{qualname} has no docstring"
    sections = parse_sections(doc)
    assert "attributes" in sections or "parameters" in sections, (
        f"{qualname}: no 'Attributes' section")
    listed = documented_params(sections.get("attributes", []) + sections.get("parameters", [])
                               + sections.get("other parameters", []))
    missing = [f for f in fields if f not in listed]
    assert not missing, f"{qualname}: fields not documented: {missing}"
    stale = listed - set(fields)
    assert not stale, f"{qualname}: documents fields it does not have: {sorted(stale)}"
