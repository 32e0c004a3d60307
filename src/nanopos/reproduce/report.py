"""HTML report: a summary (status counts and a computed/thesis chart per chapter), then one
table per chapter (thesis vs computed vs status) with the figures placed after the claims they
support.

Kept apart: :func:`summary_points` / :func:`chapter_counts` compute, :func:`summary_figure`
draws, :func:`note_html` and :class:`NoteBook` format the notes, :func:`place_figures` decides
where a figure goes, :func:`render_html` assembles the page (one self-contained HTML file and
the ``figures/`` folder, no external assets).
"""

from __future__ import annotations

import datetime as _dt
import html
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Iterable

from nanopos import __version__

if TYPE_CHECKING:
    from nanopos.reproduce.registry import Claim, Figure, ReproductionResult, Table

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
table.counts{width:auto;table-layout:auto} table.counts td{text-align:right} table.counts th.role{background:#eee8f3}
.charts{display:flex;flex-wrap:wrap;gap:.5rem} .charts figure{max-width:800px}
tr.figrow>td{background:#fff;padding:.4rem 0 .8rem;border-left:none;border-right:none}
details>summary{cursor:pointer} details>summary::marker{color:#888} td details div{margin-top:.25rem}
table.params{table-layout:auto;font-size:.8rem} table.params caption{text-align:left;font-size:.85rem;color:#333;padding:.2rem 0}
a.noteref{font-size:.75rem;white-space:nowrap} .noteno{font-size:.7rem;color:#888;margin-right:.3rem}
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


def _status(c, notes: "NoteBook | None" = None) -> str:
    """Status cell: a role claim also says whether it meets the thesis value, and (behind a
    disclosure) why it is not a prediction."""
    if getattr(c, "role", None) is None or c.agrees is None:
        return html.escape(c.status)
    why = (notes or NoteBook([])).cell(c.role_reason, summary="why not a prediction")
    return f"{html.escape(c.status)} ({'agrees' if c.agrees else 'off'})<span class='note'>{why}</span>"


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


# ============================================================================ notes
#: A note that recurs (identical text) at least this long is shown once and referenced
#: ("see note N"); a shorter one ("printed loop, continuous time") is cheaper to repeat.
SHARED_NOTE_MIN_CHARS = 40

# Words that end in a full stop without ending a sentence ("Fig. 3.1", "e.g. the").
_ABBREVIATIONS = {"fig", "figs", "eq", "eqs", "ref", "refs", "sec", "tab", "no", "approx", "e.g", "i.e",
                  "cf", "vs", "al", "resp", "ch", "app", "min", "max", "ca"}


def split_note(note: str) -> tuple[str, str]:
    """(first sentence, the rest) of a note; the rest is ``""`` for a one-sentence note."""
    text = note.strip()
    for m in re.finditer(r"[.!?](?=\s+[A-Z0-9(\"'])", text):
        word = re.search(r"(\S*)$", text[:m.start()]).group(1).lstrip("(").lower()
        if word in _ABBREVIATIONS or (len(word) == 1 and word.isalpha()):  # "Fig.", initials
            continue
        return text[:m.end()], text[m.end():].strip()
    return text, ""


def note_html(note: str, label: str = "") -> str:
    """A note as its first sentence, the rest behind a ``<details>`` disclosure; ``label`` is
    raw HTML shown before it (e.g. the note's number).

    Parameters
    ----------
    note : str
        The note text (HTML-escaped here).
    label : str
        Raw HTML put before the first sentence (default none).

    Returns
    -------
    str
        The HTML fragment.
    """
    first, rest = split_note(note)
    if not rest:
        return f"{label}{html.escape(first)}"
    return (f"<details><summary>{label}{html.escape(first)}</summary>"
            f"<div>{html.escape(rest)}</div></details>")


class NoteBook:
    """Shows each recurring note once: the first claim that carries it shows it in full,
    labelled "note N"; the later ones link to it ("see note N").

    Numbers are given in the order the cells are written, so notes read top to bottom.
    """

    def __init__(self, texts: Iterable[str]):
        counts: dict[str, int] = {}
        for t in texts:
            t = (t or "").strip()
            counts[t] = counts.get(t, 0) + 1
        self._shared = {t for t, n in counts.items() if n > 1 and len(t) >= SHARED_NOTE_MIN_CHARS}
        self.numbers: dict[str, int] = {}

    def cell(self, note: str, summary: str | None = None) -> str:
        """HTML for ``note``; with ``summary``, the whole note sits behind that disclosure label.

        Parameters
        ----------
        note : str
            The note text; empty or None gives ``""``.
        summary : str, optional
            Disclosure label to put the whole note behind (None: first sentence shown, see
            :func:`note_html`).

        Returns
        -------
        str
            The HTML fragment, or a "see note N" link for a shared note already shown.
        """
        text = (note or "").strip()
        if not text:
            return ""
        if text in self.numbers:
            n = self.numbers[text]
            return f"<a class='noteref' href='#note-{n}'>see note {n}</a>"
        label = ""
        if text in self._shared:
            n = self.numbers[text] = len(self.numbers) + 1
            label = f"<span class='noteno' id='note-{n}'>note {n}</span>"
        if summary is not None:
            return f"<details><summary>{label}{html.escape(summary)}</summary><div>{html.escape(text)}</div></details>"
        return note_html(text, label)


# ============================================================================ summary
STATUS_COLOURS = {"reproduced": "#2e9d48", "deviates": "#e0861b", "withheld": "#4a6fd0",
                  "not-implemented": "#999999", "calibration": "#8e5bb5", "by-construction": "#17a2b8"}
#: computed/thesis ratios outside these are drawn at the edge of the summary chart (as a triangle)
RATIO_LIMITS = (1e-2, 1e2)


@dataclass(frozen=True)
class SummaryPoint:
    """One claim's mark on the summary chart.

    Attributes
    ----------
    id : str
        Claim id.
    status : str
        The claim's status (colours the mark).
    role : str or None
        The claim's role (None: a prediction, drawn in the upper panel).
    ratio : float or None
        computed / thesis; None where a log axis cannot show it (<= 0).
    rel_tol : float or None
        tolerance / |thesis| (None for a bound or a zero thesis).
    agrees : bool
        Whether it meets the thesis value under the tolerance rule.
    """

    id: str
    status: str
    role: str | None
    ratio: float | None      # computed / thesis; None where a log axis cannot show it (<= 0)
    rel_tol: float | None    # tolerance / |thesis| (None for a bound or a zero thesis)
    agrees: bool             # meets the thesis value under the tolerance rule


def summary_points(claims: Iterable["Claim"]) -> list[SummaryPoint]:
    """A point for every claim with a numeric thesis value and a computed value."""
    pts = []
    for c in claims:
        if c.thesis is None or c.computed is None:
            continue
        ratio = c.computed / c.thesis if c.thesis != 0 else None
        if ratio is not None and not (ratio > 0 and math.isfinite(ratio)):
            ratio = None  # zero computed value or opposite signs
        rel = None
        if c.thesis != 0 and c.tolerance is not None and not c.bound:
            rel = c.tolerance / abs(c.thesis)
        agrees = c.agrees if c.agrees is not None else c.status == "reproduced"
        pts.append(SummaryPoint(c.id, c.status, c.role, ratio, rel, bool(agrees)))
    return pts


def chapter_counts(claims: Iterable["Claim"]) -> dict[str, dict[str, int]]:
    """Per chapter, the number of claims of each status and how many role claims agree
    (keys ``"<role> agrees"``)."""
    from nanopos.reproduce.registry import ROLES, STATUSES

    out: dict[str, dict[str, int]] = {}
    for c in claims:
        row = out.setdefault(c.chapter, {**{s: 0 for s in STATUSES}, **{f"{r} agrees": 0 for r in ROLES}})
        row[c.status] += 1
        if c.role is not None and c.agrees:
            row[f"{c.role} agrees"] += 1
    return out


def _ratio_span(points: list[SummaryPoint]) -> tuple[float, float]:
    """x-axis limits: the ratios' span (at least 0.5..2), clipped to RATIO_LIMITS, padded."""
    rs = [p.ratio for p in points if p.ratio is not None]
    lo = max(min(rs + [0.5]), RATIO_LIMITS[0])
    hi = min(max(rs + [2.0]), RATIO_LIMITS[1])
    return lo / 1.3, hi * 1.3


def _mark(p: SummaryPoint, lo: float, hi: float) -> tuple[float, str]:
    """(x, marker) of a point: a circle, a triangle at the edge when off the axis, a diamond
    (at 1 when it agrees, else at the right edge) when the ratio is undefined."""
    if p.ratio is None:
        return (1.0 if p.agrees else hi / 1.15), "D"
    if p.ratio > hi / 1.15:
        return hi / 1.15, ">"
    if p.ratio < lo * 1.15:
        return lo * 1.15, "<"
    return p.ratio, "o"


def _draw_ratio_panel(ax, points: list[SummaryPoint], lo: float, hi: float) -> None:
    """One panel of the summary chart: a row per claim, its ratio coloured by status."""
    y = list(range(len(points)))[::-1]
    marks = [_mark(p, lo, hi) for p in points]
    for p, yy in zip(points, y):
        if p.rel_tol:
            ax.hlines(yy, max(1 - p.rel_tol, lo), min(1 + p.rel_tol, hi), color="#c8c8c8", lw=5, zorder=1)
    for marker in dict.fromkeys(m for _, m in marks):
        idx = [i for i, (_, m) in enumerate(marks) if m == marker]
        ax.scatter([marks[i][0] for i in idx], [y[i] for i in idx], marker=marker, s=30, zorder=3,
                   c=[STATUS_COLOURS[points[i].status] for i in idx], edgecolors="#222", linewidths=0.4)
    ax.axvline(1.0, color="#333", lw=0.7, zorder=2)
    ax.set_xscale("log")
    ax.set_xlim(lo, hi)
    ticks = [m * 10.0 ** e for e in range(-2, 3) for m in (1, 2, 5) if lo <= m * 10.0 ** e <= hi]
    ax.set_xticks(ticks, [f"{t:g}" for t in ticks])
    ax.set_xticks([], minor=True)
    ax.set_yticks(y, [p.id.split(".", 1)[-1] for p in points], fontsize=8)
    ax.set_ylim(-0.7, len(points) - 0.3)
    ax.grid(axis="x", which="both", alpha=0.3)
    ax.tick_params(axis="x", labelsize=8)


def summary_figure(points: list[SummaryPoint], title: str):
    """The chart of computed/thesis for ``points`` (log axis, one mark per claim, coloured by
    status): predictions in the upper panel, calibration and by-construction claims apart below.

    Parameters
    ----------
    points : list of SummaryPoint
        The claims to draw (at least one).
    title : str
        Figure title.

    Returns
    -------
    matplotlib.figure.Figure
        The chart.
    """
    from matplotlib.figure import Figure as MplFigure
    from matplotlib.lines import Line2D

    groups = [(lbl, pts) for lbl, pts in (
        ("predictions", [p for p in points if p.role is None]),
        ("calibration / by-construction (not predictions)", [p for p in points if p.role is not None]))
        if pts]
    lo, hi = _ratio_span(points)
    fig = MplFigure(figsize=(7.6, 1.3 + 0.19 * len(points) + 0.35 * len(groups)), layout="constrained")
    axes = fig.subplots(len(groups), 1, sharex=True, squeeze=False,
                        height_ratios=[len(pts) + 1.5 for _, pts in groups])[:, 0]
    for ax, (label, pts) in zip(axes, groups):
        _draw_ratio_panel(ax, pts, lo, hi)
        ax.set_title(f"{label} ({len(pts)})", loc="left", fontsize=8)
    axes[-1].set_xlabel("computed / thesis (log scale); grey bar: tolerance; triangle: off the axis; "
                        "diamond: ratio undefined (a zero or opposite signs)", fontsize=7)
    shown = [s for s in STATUS_COLOURS if any(p.status == s for p in points)]
    fig.legend([Line2D([], [], ls="", marker="o", color=STATUS_COLOURS[s], markeredgecolor="#222") for s in shown],
               shown, loc="outside lower center", ncols=len(shown), fontsize=7, frameon=False)
    fig.suptitle(title, fontsize=9)
    return fig


def write_summary_figures(result: "ReproductionResult", chapters: Iterable[str]) -> dict[str, "Figure"]:
    """Draw the summary chart of each chapter into ``out_dir/figures/report_summary_<ch>.png``
    (none without an output directory, or for a chapter with no numeric claim computed).

    Parameters
    ----------
    result : ReproductionResult
        The run; its ``out_dir`` receives the PNGs.
    chapters : iterable of str
        Chapter keys to draw.

    Returns
    -------
    dict of str to Figure
        The written charts as report :class:`~nanopos.reproduce.registry.Figure` entries, by
        chapter.
    """
    from nanopos.fileio import save_figure_atomic
    from nanopos.reproduce.registry import CHAPTER_TITLES, Figure

    charts: dict[str, Figure] = {}
    if result.out_dir is None:
        return charts
    for ch in chapters:
        pts = summary_points(c for c in result.claims if c.chapter == ch)
        if not pts:
            continue
        rel = f"figures/report_summary_{ch}.png"
        (Path(result.out_dir) / "figures").mkdir(parents=True, exist_ok=True)
        title = CHAPTER_TITLES.get(ch, ch).split(" - ")[0]
        save_figure_atomic(summary_figure(pts, f"{title}: computed / thesis"), Path(result.out_dir) / rel,
                           dpi=100, bbox_inches="tight")
        charts[ch] = Figure(ch, f"report_summary_{ch}", rel,
                            f"{title}: computed/thesis for the {len(pts)} claims with a thesis value "
                            "and a computed value, coloured by status.")
    return charts


def _counts_html(counts: dict[str, dict[str, int]], chapters: list[str]) -> str:
    """Status counts per chapter; calibration and by-construction claims counted apart."""
    from nanopos.reproduce.registry import CHAPTER_TITLES, ROLES

    preds = ("reproduced", "deviates", "withheld", "not-implemented")
    head = ("<table class='counts'><thead><tr><th rowspan='2'>chapter</th>"
            f"<th colspan='{len(preds) + 1}'>predictions</th>"
            f"<th colspan='{len(ROLES)}' class='role'>not predictions (agree with the thesis / all)</th></tr><tr>"
            + "".join(f"<th class='{s}'>{s}</th>" for s in preds) + "<th>total</th>"
            + "".join(f"<th class='{r}'>{r}</th>" for r in ROLES) + "</tr></thead><tbody>")
    rows = []
    for ch in chapters + ["all"]:
        if ch == "all":
            row = {k: sum(counts[c][k] for c in chapters) for k in counts[chapters[0]]} if chapters else {}
            name = "<b>all chapters</b>"
        else:
            row, name = counts[ch], f"<a href='#{ch}'>{html.escape(CHAPTER_TITLES.get(ch, ch).split(' - ')[0])}</a>"
        if not row:
            continue
        rows.append(f"<tr><th>{name}</th>" + "".join(f"<td>{row[s]}</td>" for s in preds)
                    + f"<td>{sum(row[s] for s in preds)}</td>"
                    + "".join(f"<td>{row[f'{r} agrees']} / {row[r]}</td>" for r in ROLES) + "</tr>")
    return head + "".join(rows) + "</tbody></table>"


def _summary_html(result: "ReproductionResult", chapters: list[str], charts: dict[str, "Figure"]) -> str:
    """The summary at the top: the counts table, then each chapter's chart (linked to its table)."""
    out = ["<section id='summary'><h2>Summary</h2>", _counts_html(chapter_counts(result.claims), chapters),
           "<p class='fn'>calibration: the thesis value set a model parameter; by-construction: the value "
           "is true by construction of the model. Neither is counted as reproduced; 'agrees' / 'off' says "
           "whether it meets the thesis value under the tolerance.</p>"]
    if charts:
        out.append("<div class='charts'>" + "".join(
            f"<a href='#{ch}'>{_figure_html(f, result.out_dir)}</a>" for ch, f in charts.items()) + "</div>")
    out.append("</section>")
    return "\n".join(out)


# ============================================================================ figure placement
_REF = re.compile(r"\b(Fig|Eq)s?\.\s*\(?((?:[A-Z]|\d+)\.\d+)((?:\s*/\s*(?:[A-Z]|\d+)\.\d+)*)")
_NAME_REF = re.compile(r"(?:^|_)(fig|eq)(\d+|[a-z])_(\d+)")


def thesis_refs(text: str) -> set[tuple[str, str]]:
    """The thesis figures and equations a text cites: ``"Fig. 3.6/3.7, Eq. (2.9)"`` gives
    ``{("fig", "3.6"), ("fig", "3.7"), ("eq", "2.9")}`` (sub-panel letters dropped)."""
    refs = set()
    for kind, first, more in _REF.findall(text):
        for num in [first] + re.findall(r"(?:[A-Z]|\d+)\.\d+", more):
            refs.add((kind.lower(), num.upper()))
    return refs


def figure_refs(f: "Figure") -> set[tuple[str, str]]:
    """What a figure reproduces: from its name (``fig3_11_...``, ``eq2_9_...``), else from the
    opening of its caption (``"Fig. 3.6/3.7 analog: ..."``)."""
    refs = {(k, f"{a.upper()}.{b}") for k, a, b in _NAME_REF.findall(f.name)}
    return refs or thesis_refs(f.caption.split(":")[0])


def place_figures(claims: list["Claim"], figures: list["Figure"]) -> tuple[dict[str, list["Figure"]], list["Figure"]]:
    """Where each figure of a chapter goes: ``({claim id: figures shown after its row}, the rest)``.

    A figure goes after the last row of the claims it names (``Figure.claims``); one that names
    none goes after the last claim citing the thesis figure or equation it reproduces; the rest
    go to the end of the chapter.

    Parameters
    ----------
    claims : list of Claim
        The chapter's claims, in table order.
    figures : list of Figure
        The chapter's figures.

    Returns
    -------
    after : dict of str to list of Figure
        Figures to show after the row of each claim id.
    rest : list of Figure
        Figures for the end of the chapter.
    """
    pos = {c.id: i for i, c in enumerate(claims)}
    cites = {c.id: thesis_refs(c.source) for c in claims}
    after: dict[str, list[Figure]] = {}
    tail: list[Figure] = []
    for f in figures:
        if f.claims:
            targets = [cid for cid in f.claims if cid in pos]
        else:
            refs = figure_refs(f)
            targets = [cid for cid, cited in cites.items() if refs & cited]
        if targets:
            after.setdefault(max(targets, key=pos.__getitem__), []).append(f)
        else:
            tail.append(f)
    return after, tail


# ============================================================================ page
_HEADER = ("<th>id</th><th>quantity</th><th>source</th><th>unit</th><th>thesis</th><th>computed</th>"
           "<th>tol.</th><th>status</th><th>reconciled</th><th>note</th>")


def _claim_row(c: "Claim", notes: NoteBook, hypotheses: list[str]) -> str:
    """One claim's table row (``hypotheses`` collects the chapter's reconciliation footnotes)."""
    rec = ""
    if c.reconciled:
        hyp = c.reconciled.get("hypothesis", "")
        if hyp not in hypotheses:
            hypotheses.append(hyp)
        rec = f"{_fmt(c.reconciled['value'])} <sup>[{hypotheses.index(hyp) + 1}]</sup>"
    thesis = "withheld" if c.thesis is None and c.status != "not-implemented" else _fmt(c.thesis)
    if c.bound and c.thesis is not None:
        thesis = ("&ge; " if c.bound == "lower" else "&le; ") + thesis
    return (f"<tr class='{c.status}' id='claim-{html.escape(c.id)}'><td><code>{html.escape(c.id)}</code></td>"
            f"<td>{html.escape(c.quantity)}</td><td>{html.escape(c.source)}</td>"
            f"<td>{html.escape(c.unit)}</td><td class='num'>{thesis}</td>"
            f"<td class='num'>{_fmt(c.computed)}</td><td class='num'>{_fmt(c.tolerance)}</td>"
            f"<td class='status'>{_status(c, notes)}</td><td class='num'>{rec}</td>"
            f"<td class='note'>{notes.cell(c.note)}</td></tr>")


def table_html(t: "Table") -> str:
    """A producer's table (:class:`nanopos.reproduce.registry.Table`): caption, header, rows."""
    head = "".join(f"<th>{html.escape(c)}</th>" for c in t.columns)
    body = "".join("<tr>" + "".join(f"<td>{html.escape(_fmt(v) if isinstance(v, float) else str(v))}</td>"
                                    for v in row) + "</tr>" for row in t.rows)
    return (f"<table class='params' id='table-{html.escape(t.name)}'><caption>{html.escape(t.caption)}</caption>"
            f"<thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>")


#: heading and lead text of a chapter's figures and tables that support no catalogued claim
BEYOND_HEADING = "Beyond the catalogued claims"
BEYOND_TEXT = ("Figures and tables of this chapter that support no claim of the table above: analyses "
               "beyond the thesis (new methods, other stages, sensitivity studies) or views of the whole "
               "chapter. Their captions say what was computed and how.")


def _chapter_html(result: "ReproductionResult", ch: str, notes: NoteBook) -> str:
    """A chapter's section: its claims table, each figure after the rows it supports, the rest below."""
    from nanopos.reproduce.registry import CHAPTER_TITLES

    claims = [c for c in result.claims if c.chapter == ch]
    after, tail = place_figures(claims, [f for f in result.figures if f.chapter == ch])
    out_dir = getattr(result, "out_dir", None)
    parts = [f"<section id='{ch}' class='chapter'><h2>{html.escape(CHAPTER_TITLES.get(ch, ch))}</h2>",
             f"<table class='claims'>{_COLGROUP}<thead><tr>{_HEADER}</tr></thead><tbody>"]
    hypotheses: list[str] = []
    tables = [t for t in getattr(result, "tables", []) if t.chapter == ch]
    ids = {c.id for c in claims}
    placed = {}
    for t in tables:
        anchor = next((cid for cid in t.claims if cid in ids), None)
        placed.setdefault(anchor, []).append(t)
    for c in claims:
        parts.append(_claim_row(c, notes, hypotheses))
        if c.id in after or c.id in placed:
            parts.append("<tr class='figrow'><td colspan='10'>"
                         + "".join(_figure_html(f, out_dir) for f in after.get(c.id, []))
                         + "".join(table_html(t) for t in placed.get(c.id, [])) + "</td></tr>")
    parts.append("</tbody></table>")
    for i, hyp in enumerate(hypotheses, 1):
        parts.append(f"<p class='fn'>[{i}] reconciled under the hypothesis: {html.escape(hyp)}</p>")
    loose = [_figure_html(f, out_dir) for f in tail] + [table_html(t) for t in placed.get(None, [])]
    if loose:
        parts.append(f"<h3 id='{ch}-beyond'>{html.escape(BEYOND_HEADING)}</h3>"
                     f"<p class='fn'>{html.escape(BEYOND_TEXT)}</p>")
        parts += loose
    parts.append("</section>")
    return "\n".join(parts)


def render_html(result: "ReproductionResult") -> str:
    """The report page; with ``result.out_dir`` set, also draws the summary charts into its
    ``figures/`` folder."""
    from nanopos.reproduce.registry import CHAPTER_ORDER

    chapters = [c for c in CHAPTER_ORDER if any(cl.chapter == c for cl in result.claims)]
    charts = write_summary_figures(result, chapters)
    notes = NoteBook([c.note for c in result.claims] + [c.role_reason for c in result.claims if c.role])
    parts = [
        "<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>",
        "<title>nanopos reproduction report</title>",
        f"<style>{_CSS}</style><script>{_SCRIPT}</script></head><body>",
        "<h1>nanopos &mdash; reproduction of the thesis' claims</h1>",
        f"<p>nanopos {__version__}, generated {_dt.datetime.now().strftime('%Y-%m-%d %H:%M')}. "
        "Computed values come from the stated physics and parameters; where they differ from the "
        "thesis the note says why (see docs/thesis-notes.md). Tolerances are absolute, in the claim's unit. "
        "A note's first sentence is shown; click it for the rest.</p>",
        _summary_html(result, chapters, charts),
    ]
    if result.errors:
        parts.append("<h2>Producer errors</h2>")
        for name, err in result.errors.items():
            parts.append(f"<p><b>{html.escape(name)}</b></p><pre class='err'>{html.escape(err)}</pre>")
    parts += [_chapter_html(result, ch, notes) for ch in chapters]
    parts.append("</body></html>")
    return "\n".join(parts)
