"""Frictions a new user met (issue 15) that belong to no single area: each with the check
that would have caught it."""

import re
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]


def test_readme_library_example_states_the_units_the_objects_have():
    """The README comment once read "SI: V/m · m/V" for P·C (P is m/V, C is V/m)."""
    from nanopos.plant import single_axis_controller, single_axis_plant

    text = (ROOT / "README.md").read_text(encoding="utf-8")
    line = next(ln for ln in text.splitlines() if "single_axis_plant() * single_axis_controller()" in ln)
    stated = dict(re.findall(r"\b([PC]) in ([A-Za-z]+/[A-Za-z]+)", line))
    assert set(stated) == {"P", "C"}, line
    # the thesis prints the models in volt -> micrometre (si=False): the SI plant is 1e-6 times
    # it (metres per volt) and the SI controller 1e6 times it (volts per metre)
    s = 2j * np.pi * 10.0
    ratio_p = single_axis_plant()(s) / single_axis_plant(si=False)(s)
    ratio_c = single_axis_controller()(s) / single_axis_controller(si=False)(s)
    assert np.isclose(ratio_p, 1e-6) and np.isclose(ratio_c, 1e6)
    assert stated == {"P": "m/V", "C": "V/m"}


def test_wide_report_figures_are_shown_at_a_legible_width(tmp_path):
    """Multi-panel figures (Figs. 2.6, 3.9, 3.11, 4.13, 5.12, 5.13) were squeezed into 560 px."""
    from matplotlib.figure import Figure as MplFigure

    from nanopos.reproduce.registry import Figure, ReproductionResult
    from nanopos.reproduce.report import WIDE_FIGURE_PX, png_size, render_html

    (tmp_path / "figures").mkdir()
    figs = []
    for name, size in (("wide", (12, 4)), ("narrow", (6, 4))):
        fig = MplFigure(figsize=size)
        fig.subplots(1, 3 if name == "wide" else 1)
        fig.savefig(tmp_path / "figures" / f"{name}.png", dpi=100)
        figs.append(Figure("ch2", name, f"figures/{name}.png", name))
    assert png_size(tmp_path / "figures" / "wide.png") == (1200, 400)
    from nanopos.reproduce.registry import Claim, load_catalog

    claim = Claim.from_spec(next(sp for sp in load_catalog().values() if sp.chapter == "ch2"))
    page = render_html(ReproductionResult(claims=[claim], figures=figs, out_dir=tmp_path))
    assert "<figure class='wide'><img src='figures/wide.png' alt='wide' width='1200' height='400'>" in page
    assert "<figure><img src='figures/narrow.png'" in page and 600 <= WIDE_FIGURE_PX < 1200


def test_fig5_12_panels_do_not_overlap():
    """The middle panel's symlog tick labels ran into the right panel's axis label."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    from nanopos.reproduce.producers.ilc import y_axis_figure

    fs = 10_000.0
    t = np.arange(10_000) / fs
    first = 2e-6 * np.sin(2 * np.pi * t) + 1e-8 * np.random.default_rng(0).normal(size=t.size)
    fig = y_axis_figure(np.geomspace(2e-6, 5e-9, 30), first, first * 1e-3, fs, 30)
    FigureCanvasAgg(fig).draw()
    r = fig.canvas.get_renderer()
    a1, a2, a3 = fig.axes
    for left, right in ((a1, a2), (a2, a3)):
        right_label = right.yaxis.label.get_window_extent(r)
        right_ticks = [lb.get_window_extent(r) for lb in right.get_yticklabels() if lb.get_text()]
        left_edge = min([right_label.x0] + [b.x0 for b in right_ticks])
        left_box = left.get_tightbbox(r)
        assert left_box.x1 <= left_edge + 0.5, (left_box.x1, left_edge)
