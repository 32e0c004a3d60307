"""The one-way data flow of docs/architecture.md, checked on every import (lazy ones included)."""

import ast
from pathlib import Path

import nanopos

ROOT = Path(nanopos.__file__).parent
# parameters -> physics -> plant -> control / identify -> sim -> reproduce -> cli
RANK = {"params": 0, "errors": 0, "plotting": 0, "validate": 0, "system": 0, "progress": 0, "distributed": 0,
        "actuator": 1, "flexure": 1, "electronics": 1, "thermal": 1,
        "plant": 2, "control": 3, "identify": 3, "sim": 4, "export": 5, "plot": 5, "reproduce": 5, "cli": 6}
# nanopos.plot draws the objects of every layer up to sim and is used by the report and the CLI:
# it shares reproduce's rank but must not import it (nor cli), checked below


def _imports(path: Path):
    pkg = ["nanopos", *path.relative_to(ROOT).parts[:-1]]
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield node.lineno, alias.name
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg[:len(pkg) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            yield node.lineno, mod
            if node.module is None or (node.level == 0 and mod == "nanopos"):
                for alias in node.names:             # from nanopos import sim / from .. import sim
                    yield node.lineno, f"{mod}.{alias.name}"


def test_lower_layers_never_import_higher_ones():
    bad = []
    for path in sorted(ROOT.rglob("*.py")):
        parts = path.relative_to(ROOT).parts
        me = parts[0].removesuffix(".py") if len(parts) > 1 else None
        if me not in RANK:
            continue
        for line, mod in _imports(path):
            names = mod.split(".")
            if names[0] != "nanopos" or len(names) < 2 or names[1] not in RANK:
                continue
            target = names[1]
            if (RANK[target] > RANK[me] or (target == "cli" and me != "cli")
                    or (me == "plot" and target == "reproduce")):
                bad.append(f"{path.relative_to(ROOT)}:{line}: {me} imports {mod}")
    assert not bad, "layering violations:\n" + "\n".join(bad)
