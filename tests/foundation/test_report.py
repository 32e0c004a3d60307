"""The reproduction report as people read it (issue 15, item 4): a summary chart per chapter,
notes as a first sentence with the rest behind <details>, no note repeated, figures next to the
claims they support."""

import html
import re
from html.parser import HTMLParser

import pytest
from matplotlib.collections import PathCollection
from matplotlib.figure import Figure as MplFigure

from nanopos.reproduce.registry import Claim, ClaimSpec, Figure, ProducerContext, ReproductionResult, load_catalog
from nanopos.reproduce.report import (
    SHARED_NOTE_MIN_CHARS, place_figures, render_html, split_note, summary_figure, summary_points,
    thesis_refs,
)

LONG = ("The printed loop has its crossover at 240 Hz. Sampled at 10 kHz with one sample of delay the "
        "margin drops by 6 degrees, see Fig. 3.5 and Eq. (3.8); the thesis does not say which it used.")
SHARED = ("Identified on the digital twin (nanopos.sim) with a periodic chirp. The twin is built from "
          "Eq. (3.1), so the agreement is by construction of the model.")


def _claim(cid, thesis, computed, tol=1.0, note="", role=None, source="§3.3", bound=None):
    spec = ClaimSpec(cid, cid.split(".")[0], source, "q", "Hz", thesis, None if thesis is None else tol,
                     bound=bound, role=role, role_reason="set from the thesis value" if role else "")
    c = Claim.from_spec(spec)
    c.computed, c.note = computed, note
    c.evaluate()
    return c


def _claims():
    return [
        _claim("ch3.a", 10.0, 10.2, note="short note"),
        _claim("ch3.b", 10.0, 14.0, note=LONG, source="§3.3, Fig. 3.5"),
        _claim("ch3.c", 0.0, 0.1, note=SHARED),                    # thesis 0: ratio undefined
        _claim("ch3.d", 5.0, -5.0, note=SHARED),                   # opposite sign
        _claim("ch3.e", 2.0, 2.1, role="calibration", note=SHARED),
        _claim("ch3.f", 3.0, 3.0, role="by-construction"),
        _claim("ch3.g", None, 7.0, note="withheld by the thesis"),  # no numeric thesis: no mark
        _claim("ch3.h", 4.0, None),                                 # not computed: no mark
        _claim("ch5.a", 1.0, 500.0, note="Far off. The XY stage has a different loop."),
    ]


def _save(tmp_path, name, size=(6, 4)):
    (tmp_path / "figures").mkdir(exist_ok=True)
    fig = MplFigure(figsize=size)
    fig.subplots()
    fig.savefig(tmp_path / "figures" / f"{name}.png", dpi=50)
    return f"figures/{name}.png"


def _marks(fig) -> int:
    return sum(len(c.get_offsets()) for ax in fig.axes for c in ax.collections if isinstance(c, PathCollection))


def test_summary_chart_has_one_mark_per_numeric_claim():
    claims = _claims()
    pts = summary_points(claims)
    numeric = [c for c in claims if c.thesis is not None and c.computed is not None]
    assert [p.id for p in pts] == [c.id for c in numeric]
    fig = summary_figure(pts, "test")
    assert _marks(fig) == len(numeric)
    labels = [t.get_text() for ax in fig.axes for t in ax.get_yticklabels()]
    assert sorted(labels) == sorted(c.id.split(".", 1)[1] for c in numeric)
    # calibration / by-construction claims are drawn apart, in their own panel
    assert len(fig.axes) == 2
    assert {t.get_text() for t in fig.axes[1].get_yticklabels()} == {"e", "f"}


def test_summary_charts_written_and_shown_at_the_top(tmp_path):
    page = render_html(ReproductionResult(claims=_claims(), figures=[], out_dir=tmp_path))
    for ch in ("ch3", "ch5"):
        assert (tmp_path / "figures" / f"report_summary_{ch}.png").stat().st_size > 5_000
        assert f"src='figures/report_summary_{ch}.png'" in page
    top = page.index("id='summary'")
    assert top < page.index("report_summary_ch3.png") < page.index("<section id='ch3'")
    # per-chapter counts, calibration / by-construction apart (agree / all)
    counts = page[top:page.index("</table>", top)]
    assert "not predictions" in counts and "<td>1 / 1</td>" in counts


def test_a_result_without_output_directory_still_renders():
    page = render_html(ReproductionResult(claims=_claims(), figures=[]))
    assert "report_summary" not in page and "<section id='ch3'" in page


def test_split_note_keeps_abbreviations_inside_the_first_sentence():
    first, rest = split_note("Matches Fig. 3.5 and Eq. (3.8) within 2 %. The rest follows. And more.")
    assert first == "Matches Fig. 3.5 and Eq. (3.8) within 2 %."
    assert rest == "The rest follows. And more."
    assert split_note("one sentence, e.g. this one") == ("one sentence, e.g. this one", "")


def test_long_notes_show_their_first_sentence_and_the_rest_in_details(tmp_path):
    page = render_html(ReproductionResult(claims=_claims(), figures=[], out_dir=tmp_path))
    first, rest = split_note(LONG)
    assert f"<details><summary>{html.escape(first)}</summary><div>{html.escape(rest)}</div></details>" in page
    assert "<td class='note'>short note</td>" in page  # one sentence: no disclosure


def test_no_note_is_repeated_verbatim(tmp_path):
    claims = _claims()
    page = render_html(ReproductionResult(claims=claims, figures=[], out_dir=tmp_path))
    assert len(SHARED) >= SHARED_NOTE_MIN_CHARS
    for note in {c.note for c in claims if len(c.note) >= SHARED_NOTE_MIN_CHARS}:
        for part in split_note(note):
            assert page.count(html.escape(part)) == 1, part
    # the shared note is shown once, numbered, and the other two claims refer to it
    assert page.count("id='note-1'") == 1
    assert page.count("href='#note-1'>see note 1</a>") == 2


class _Rows(HTMLParser):
    """The order of claim rows and images in the page."""

    def __init__(self):
        super().__init__()
        self.seq = []

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "tr" and (a.get("id") or "").startswith("claim-"):
            self.seq.append(a["id"][len("claim-"):])
        elif tag == "img":
            self.seq.append(a["src"])


def test_figure_with_claims_appears_right_after_their_rows(tmp_path):
    claims = _claims()
    figs = [Figure("ch3", "named", _save(tmp_path, "named"), "supports a and c", claims=("ch3.c", "ch3.a")),
            Figure("ch3", "fig3_5_loop", _save(tmp_path, "fig3_5_loop"), "Fig. 3.5 analog: loop"),
            Figure("ch3", "other", _save(tmp_path, "other"), "no claim of its own"),
            Figure("ch3", "elsewhere", _save(tmp_path, "elsewhere"), "x", claims=("ch5.a",))]
    page = render_html(ReproductionResult(claims=claims, figures=figs, out_dir=tmp_path))
    p = _Rows()
    p.feed(page)
    seq = [s for s in p.seq if "report_summary" not in s]
    assert seq[seq.index("ch3.c") + 1] == "figures/named.png"          # after the last of its claims
    assert seq[seq.index("ch3.b") + 1] == "figures/fig3_5_loop.png"    # by the thesis figure it reproduces
    assert seq.index("figures/other.png") > seq.index("ch3.h")         # at the end of the chapter
    assert seq.index("figures/elsewhere.png") > seq.index("ch3.h")     # its claims are in another chapter
    assert seq.index("figures/elsewhere.png") < seq.index("ch5.a")
    assert page.count("<table class='claims'>") == 2                   # still one table per chapter
    # the figures that support no claim of the chapter sit under their own heading, after the table
    beyond = page.index("id='ch3-beyond'")
    assert page.index("id='claim-ch3.h'") < beyond < page.index("figures/other.png")
    assert page.count("-beyond'") == 1                                 # ch5 has none of its own


def test_place_figures_and_thesis_refs():
    assert thesis_refs("§3.3, Fig. 3.6") == {("fig", "3.6")}
    assert thesis_refs("Fig. 3.6/3.7 analog, Eq. (2.9), Fig. B.3") == {("fig", "3.6"), ("fig", "3.7"),
                                                                       ("eq", "2.9"), ("fig", "B.3")}
    claims = _claims()
    after, tail = place_figures(claims, [Figure("ch3", "eq3_8_x", "p", "c"), Figure("ch3", "y", "p", "c")])
    assert not after and [f.name for f in tail] == ["eq3_8_x", "y"]


def test_producer_context_attaches_figures_to_claims(tmp_path):
    cat = load_catalog()
    cid = next(k for k, s in cat.items() if s.chapter == "ch3")
    claims = {k: Claim.from_spec(s) for k, s in cat.items() if s.chapter == "ch3"}
    ctx = ProducerContext(claims, tmp_path, "t", ("ch3",), cat)
    ctx.figure("ch3", "plain", MplFigure(figsize=(2, 2)), "no claims")       # the existing call still works
    ctx.figure("ch3", "with", MplFigure(figsize=(2, 2)), "one claim", claims=[cid])
    assert [f.claims for f in ctx.figures] == [(), (cid,)]
    with pytest.raises(KeyError, match="unknown claim"):
        ctx.figure("ch3", "bad", MplFigure(figsize=(2, 2)), "x", claims=["ch3.nope"])


def test_report_has_no_external_assets(tmp_path):
    page = render_html(ReproductionResult(claims=_claims(), figures=[], out_dir=tmp_path))
    assert not re.search(r"(?:src|href)=['\"](?:https?:)?//", page)
    assert "<link" not in page and "@import" not in page


def test_producer_tables_are_checked_and_placed_after_their_claims(tmp_path):
    from nanopos.reproduce.registry import Table

    cat = load_catalog()
    cid = next(k for k, s in cat.items() if s.chapter == "ch3")
    ctx = ProducerContext({k: Claim.from_spec(s) for k, s in cat.items() if s.chapter == "ch3"},
                          tmp_path, "t", ("ch3",), cat)
    ctx.table("ch3", "params", "caption", ("a", "b"), [("x", 1.5)], claims=[cid])
    assert ctx.tables[0].rows == [("x", 1.5)] and ctx.tables[0].claims == (cid,)
    with pytest.raises(ValueError, match="row 0 has 1 cells, expected 2"):
        ctx.table("ch3", "bad", "c", ("a", "b"), [("x",)])
    with pytest.raises(KeyError, match="unknown claim"):
        ctx.table("ch3", "bad", "c", ("a",), [("x",)], claims=["ch3.nope"])
    with pytest.raises(KeyError, match="not in"):
        ctx.table("ch5", "bad", "c", ("a",), [("x",)])
    tables = [Table("ch3", "placed", "after ch3.c", ("key", "source"), [("k1", "a <b> source")], ("ch3.c",)),
              Table("ch3", "tail", "chapter end", ("key",), [("k2",)])]
    page = render_html(ReproductionResult(claims=_claims(), figures=[], out_dir=tmp_path, tables=tables))
    assert "a &lt;b&gt; source" in page                                 # cells are escaped
    c, placed, h, tail = (page.index(s) for s in ("claim-ch3.c", "table-placed", "claim-ch3.h", "table-tail"))
    assert c < placed < h < tail < page.index("claim-ch5.a")


def test_disturbance_table_gives_every_parameter_a_source():
    from nanopos.reproduce.producers.xy_chain import DISTURBANCE_COLUMNS, disturbance_table

    rows = disturbance_table()
    assert all(len(r) == len(DISTURBANCE_COLUMNS) for r in rows)
    keys = {r[0]: r for r in rows}
    assert keys["disturbances.floor_vibration_rms"][3] == pytest.approx(25e-9)
    assert keys["disturbances.floor_vibration_rms"][5].startswith("calibrated")
    assert all(r[4] and r[5] and r[4] != "user" for r in rows)          # a source for every value
