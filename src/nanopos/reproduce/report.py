"""HTML report: one table per chapter (thesis vs computed vs status) and its figures."""

from __future__ import annotations

import datetime as _dt
import html
from pathlib import Path
from typing import TYPE_CHECKING

from nanopos import __version__

if TYPE_CHECKING:
    from nanopos.reproduce.registry import ReproductionResult

_CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Roboto,sans-serif;margin:2rem auto;max-width:1600px;padding:0 1rem;color:#222}
h1{font-size:1.6rem} h2{margin-top:2.5rem;border-bottom:2px solid #ddd;padding-bottom:.3rem}
table{border-collapse:collapse;width:100%;font-size:.85rem;margin:.5rem 0 1rem;table-layout:fixed}
td{overflow-wrap:anywhere}
th,td{border:1px solid #ddd;padding:.3rem .45rem;vertical-align:top;text-align:left}
th{background:#f4f4f4} td.num{text-align:right;font-variant-numeric:tabular-nums;white-space:nowrap}
.reproduced{background:#e6f6e6} .deviates{background:#fff1db} .withheld{background:#e8eefc}
.not-implemented{background:#eee;color:#777}
.calibration{background:#f3e8fa} .by-construction{background:#f0f0e0}
.status{font-weight:600;white-space:nowrap} .note{color:#444;font-size:.78rem}
td code{font-size:.75rem;overflow-wrap:anywhere} .fn{font-size:.8rem;color:#444}
figure{display:inline-block;margin:.5rem;max-width:560px;vertical-align:top}
figure.wide{display:block;max-width:100%} figure.wide img{height:auto}
figure img{max-width:100%;border:1px solid #eee} figcaption{font-size:.8rem;color:#555}
.summary span{margin-right:1.2rem} pre.err{background:#fee;padding:.5rem;white-space:pre-wrap;font-size:.75rem}
"""

# Marks, once the page has loaded, how many figures decoded; used by the browser test.
_SCRIPT = """
window.addEventListener('load', function () {
  var imgs = Array.prototype.slice.call(document.images);
  var ok = imgs.filter(function (i) { return i.complete && i.naturalWidth > 0; }).length;
  document.body.setAttribute('data-images-total', String(imgs.length));
  document.body.setAttribute('data-images-loaded', String(ok));
});
"""


_COLGROUP = ("<colgroup><col style='width:15%'><col style='width:12%'><col style='width:7%'>"
             "<col style='width:4.5%'><col style='width:6%'><col style='width:6.5%'><col style='width:5%'>"
             "<col style='width:7.5%'><col style='width:6.5%'><col style='width:30%'></colgroup>")


def _fmt(v) -> str:
    if v is None:
        return "&mdash;"
    if isinstance(v, float):
        if v == 0:
            return "0"
        a = abs(v)
        if a >= 1e5 or a < 1e-3:
            return f"{v:.3e}"
        return f"{v:.4g}"
    return html.escape(str(v))


def _status(c) -> str:
    """Status cell: a role claim also says whether it meets the thesis value, and why it is not a prediction."""
    if getattr(c, "role", None) is None or c.agrees is None:
        return html.escape(c.status)
    return (f"{html.escape(c.status)} ({'agrees' if c.agrees else 'off'})"
            f"<br><span class='note'>{html.escape(c.role_reason)}</span>")


#: A figure wider than this [px] (a multi-panel figure) is shown at its own width, up to the
#: page width, instead of in the 560 px box that shrank its text below legibility.
WIDE_FIGURE_PX = 800


def png_size(path) -> tuple[int, int] | None:
    """(width, height) [px] of a PNG file from its IHDR chunk, or None if it is not a readable PNG."""
    import struct

    try:
        with open(path, "rb") as fh:
            head = fh.read(24)
    except OSError:
        return None
    if len(head) < 24 or head[:8] != b"\x89PNG\r\n\x1a\n" or head[12:16] != b"IHDR":
        return None
    return struct.unpack(">II", head[16:24])


def _figure_html(f, out_dir) -> str:
    """One ``<figure>``: a wide (multi-panel) image at its natural width, others in the 560 px box."""
    size = png_size(Path(out_dir) / f.path) if out_dir is not None else None
    img = f"<img src='{html.escape(f.path)}' alt='{html.escape(f.name)}'"
    if size is not None and size[0] > WIDE_FIGURE_PX:
        return (f"<figure class='wide'>{img} width='{size[0]}' height='{size[1]}'>"
                f"<figcaption>{html.escape(f.caption)}</figcaption></figure>")
    return f"<figure>{img}><figcaption>{html.escape(f.caption)}</figcaption></figure>"


def render_html(result: "ReproductionResult") -> str:
    from nanopos.reproduce.registry import CHAPTER_ORDER, CHAPTER_TITLES

    counts = result.by_status()
    parts = [
        "<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>",
        "<title>nanopos reproduction report</title>",
        f"<style>{_CSS}</style><script>{_SCRIPT}</script></head><body>",
        "<h1>nanopos &mdash; reproduction of the thesis' claims</h1>",
        f"<p>nanopos {__version__}, generated {_dt.datetime.now().strftime('%Y-%m-%d %H:%M')}. "
        "Computed values come from the stated physics and parameters; where they differ from the "
        "thesis the note says why (see docs/thesis-notes.md). Tolerances are absolute, in the claim's unit.</p>",
        "<p class='summary'>" + "".join(f"<span class='{s}'>{s}: {n}</span>" for s, n in counts.items()) + "</p>",
        "<p class='fn'>calibration: the thesis value set a model parameter; by-construction: the value is true by "
        "construction of the model. Neither is counted as reproduced; 'agrees' / 'off' says whether it meets the "
        "thesis value under the tolerance.</p>",
    ]
    if result.errors:
        parts.append("<h2>Producer errors</h2>")
        for name, err in result.errors.items():
            parts.append(f"<p><b>{html.escape(name)}</b></p><pre class='err'>{html.escape(err)}</pre>")
    chapters = [c for c in CHAPTER_ORDER if any(cl.chapter == c for cl in result.claims)]
    for ch in chapters:
        parts.append(f"<section id='{ch}' class='chapter'><h2>{html.escape(CHAPTER_TITLES.get(ch, ch))}</h2>")
        parts.append("<table class='claims'>" + _COLGROUP + "<thead><tr><th>id</th><th>quantity</th><th>source</th>"
                     "<th>unit</th><th>thesis</th><th>computed</th><th>tol.</th><th>status</th>"
                     "<th>reconciled</th><th>note</th></tr></thead><tbody>")
        hypotheses: list[str] = []
        for c in (cl for cl in result.claims if cl.chapter == ch):
            rec = ""
            if c.reconciled:
                hyp = c.reconciled.get("hypothesis", "")
                if hyp not in hypotheses:
                    hypotheses.append(hyp)
                rec = f"{_fmt(c.reconciled['value'])} <sup>[{hypotheses.index(hyp) + 1}]</sup>"
            thesis = "withheld" if c.thesis is None and c.status != "not-implemented" else _fmt(c.thesis)
            if c.bound and c.thesis is not None:
                thesis = ("&ge; " if c.bound == "lower" else "&le; ") + thesis
            parts.append(
                f"<tr class='{c.status}'><td><code>{html.escape(c.id)}</code></td>"
                f"<td>{html.escape(c.quantity)}</td><td>{html.escape(c.source)}</td>"
                f"<td>{html.escape(c.unit)}</td><td class='num'>{thesis}</td>"
                f"<td class='num'>{_fmt(c.computed)}</td><td class='num'>{_fmt(c.tolerance)}</td>"
                f"<td class='status'>{_status(c)}</td><td class='num'>{rec}</td>"
                f"<td class='note'>{html.escape(c.note)}</td></tr>")
        parts.append("</tbody></table>")
        for i, hyp in enumerate(hypotheses, 1):
            parts.append(f"<p class='fn'>[{i}] reconciled under the hypothesis: {html.escape(hyp)}</p>")
        for f in (f for f in result.figures if f.chapter == ch):
            parts.append(_figure_html(f, getattr(result, "out_dir", None)))
        parts.append("</section>")
    parts.append("</body></html>")
    return "\n".join(parts)
