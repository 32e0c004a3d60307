"""MkDocs hook of the nanopos site: runs the worked examples and adds their figures and output.

Every page of ``docs/examples/`` names its script in a marker comment::

    <!-- example: thesis_single_axis -->

At build time (``on_files``) each script of :data:`EXAMPLES` runs once, in a child process,
with ``--quick`` (``NANOPOS_DOCS_FULL_EXAMPLES=1``: full settings) and ``--out`` a temporary
folder; its PNG figures are added to the site as ``examples/figures/<name>/<file>.png`` and its
printed output is kept.  ``on_page_markdown`` replaces the marker by the output and the figures.
A script that fails fails the build (an example the site shows must run).  Nothing is written
into the repository: the figures live in the build's temporary folder until MkDocs copies them
into ``site_dir``.

``NANOPOS_DOCS_EXAMPLES_FROM=DIR`` takes the outputs of a run made elsewhere instead of running
the scripts: ``DIR/<name>/`` with the figures and ``stdout.txt`` (the test suite runs the
examples once and builds the site from their outputs, ``tests/examples/worked.py``).
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from mkdocs.exceptions import PluginError
from mkdocs.structure.files import File

ROOT = Path(__file__).resolve().parents[1]
# page name -> (script, arguments besides --out)
EXAMPLES = {
    "thesis_single_axis": ("examples/thesis_single_axis.py", []),
    "xy_nmp_zeros": ("examples/xy_nmp_zeros.py", []),
    "voice_coil_stage": ("examples/voice_coil_stage/run_all.py", []),
    "identify_from_log": ("examples/identify_from_log.py", []),
    "ilc_offline": ("examples/ilc_offline.py", []),
}
MARKER = re.compile(r"<!--\s*example:\s*([a-z_]+)\s*-->")
_RESULTS: dict[str, dict] = {}
_TMP: list[tempfile.TemporaryDirectory] = []


def _full() -> bool:
    return os.environ.get("NANOPOS_DOCS_FULL_EXAMPLES", "") in ("1", "true", "yes")


def _collect(name: str, out: Path, stdout: str, seconds: float = float("nan")) -> dict:
    stdout = stdout.replace(str(out.resolve()), "OUT").replace(str(out), "OUT")
    return {"stdout": stdout, "seconds": seconds, "figures": sorted(out.glob("*.png"))}


def _run(name: str, out: Path) -> dict:
    script, extra = EXAMPLES[name]
    args = [sys.executable, str(ROOT / script), "--out", str(out), *extra]
    if not _full():
        args.append("--quick")
    env = dict(os.environ, MPLBACKEND="Agg", PYTHONHASHSEED="0")
    env.setdefault("NUMBA_CACHE_DIR", str(ROOT / ".numba_cache"))
    t0 = time.perf_counter()
    p = subprocess.run(args, cwd=out, env=env, capture_output=True, text=True, timeout=600)
    if p.returncode != 0:
        raise PluginError(f"example {script} failed (rc {p.returncode}):\n{p.stdout[-2000:]}\n{p.stderr[-3000:]}")
    return _collect(name, out, p.stdout, time.perf_counter() - t0)


def on_files(files, config):
    """Run every example (in parallel) and add its figures to the site's files."""
    _RESULTS.clear()
    if os.environ.get("NANOPOS_DOCS_SKIP_EXAMPLES"):        # quick previews of the prose only
        return files
    given = os.environ.get("NANOPOS_DOCS_EXAMPLES_FROM")
    if given:
        for name in EXAMPLES:
            d = Path(given) / name
            if not (d / "stdout.txt").is_file():
                raise PluginError(f"NANOPOS_DOCS_EXAMPLES_FROM: {d}/stdout.txt missing (example {name} not run)")
            _RESULTS[name] = _collect(name, d, (d / "stdout.txt").read_text(encoding="utf-8"))
        return _add_figures(files, config)
    tmp = tempfile.TemporaryDirectory(prefix="nanopos-docs-")
    _TMP.append(tmp)
    base = Path(tmp.name)
    jobs = {name: base / name for name in EXAMPLES}
    for d in jobs.values():
        d.mkdir()
    workers = max(1, min(len(jobs), os.cpu_count() or 1))
    with ThreadPoolExecutor(workers) as pool:
        futures = {name: pool.submit(_run, name, d) for name, d in jobs.items()}
        _RESULTS.update({name: f.result() for name, f in futures.items()})
    return _add_figures(files, config)


def _add_figures(files, config):
    for name, res in _RESULTS.items():
        for png in res["figures"]:
            files.append(File.generated(config, f"examples/figures/{name}/{png.name}", abs_src_path=str(png)))
    return files


def _output_block(stdout: str) -> str:
    lines = [ln for ln in stdout.rstrip().splitlines()]
    return "```text\n" + "\n".join(lines) + "\n```\n"


def on_page_markdown(markdown, page, config, files):
    """Replace ``<!-- example: NAME -->`` by the example's printed output and its figures."""

    def block(m: re.Match) -> str:
        name = m.group(1)
        if name not in EXAMPLES:
            raise PluginError(f"{page.file.src_path}: no example named {name!r} (docs/hooks.py EXAMPLES)")
        if name not in _RESULTS:
            return "!!! note\n    The examples were not run for this build (NANOPOS_DOCS_SKIP_EXAMPLES).\n"
        res = _RESULTS[name]
        how = "full settings" if _full() else "`--quick`"
        parts = [f"## Output\n\nPrinted by the script (run with {how} when this site was built; "
                 "`OUT` is the `--out` folder):\n", _output_block(res["stdout"]), "## Figures\n"]
        for png in res["figures"]:
            title = png.stem.replace("_", " ")
            parts.append(f"![{title}](figures/{name}/{png.name})\n\n*{png.name}*\n")
        return "\n".join(parts)

    return MARKER.sub(block, markdown)


def on_post_build(config):
    """Remove the temporary folder of the examples' outputs (MkDocs has copied the figures)."""
    while _TMP:
        _TMP.pop().cleanup()
