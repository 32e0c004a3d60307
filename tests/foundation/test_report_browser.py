"""Open the generated report in headless Chromium: every figure loads, every chapter table is there."""

import os
import re
import shutil
import subprocess

import pytest

from nanopos.reproduce import registry

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


def _dump_dom(html_path, profile_dir) -> str:
    cmd = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
           "--disable-background-networking", "--disable-component-update", "--disable-sync",
           "--disable-extensions", "--disable-default-apps", f"--user-data-dir={profile_dir}",
           "--virtual-time-budget=5000", "--dump-dom", html_path.as_uri()]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    return r.stdout


@pytest.mark.browser
@pytest.mark.skipif(CHROMIUM is None and not os.environ.get("CI"), reason="chromium not installed (CI installs it)")
def test_report_opens_with_all_figures(tmp_path):
    assert CHROMIUM is not None, "CI must install Debian's chromium package"
    out = tmp_path / "report"
    res = registry.run_reproduction(out, "ch3,ch5", producer_names=["loops"])
    n_fig = len(res.figures)
    assert n_fig >= 7
    n_fig += len(list(out.glob("figures/report_summary_*.png")))  # the summary charts, one per chapter
    assert n_fig == len(res.figures) + 2
    dom = _dump_dom(out / "report.html", tmp_path / "profile")
    total = re.search(r'data-images-total="(\d+)"', dom)
    loaded = re.search(r'data-images-loaded="(\d+)"', dom)
    assert total and loaded, "the page's load handler did not run"
    assert int(total.group(1)) == n_fig
    assert int(loaded.group(1)) == n_fig
    for ch in ("ch3", "ch5"):
        assert f"<section id=\"{ch}\"" in dom
    assert dom.count("<table class=\"claims\">") == 2
    assert "ch3.loop.phase_margin_deg" in dom


@pytest.mark.browser
@pytest.mark.skipif(CHROMIUM is None and not os.environ.get("CI"), reason="chromium not installed (CI installs it)")
def test_browser_check_detects_a_missing_figure(tmp_path):
    out = tmp_path / "report"
    res = registry.run_reproduction(out, "ch5", producer_names=["loops"])
    (out / res.figures[0].path).unlink()
    dom = _dump_dom(out / "report.html", tmp_path / "profile")
    loaded = int(re.search(r'data-images-loaded="(\d+)"', dom).group(1))
    assert loaded == len(res.figures) - 1 + 1  # and the chapter's summary chart
