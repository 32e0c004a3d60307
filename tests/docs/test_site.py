"""Build the documentation site (mkdocs build --strict) and open every page in headless Chromium.

Every page loads, every <img> resolves to a file the browser can decode, every link inside the
site resolves, every API page shows rendered members, every example page shows its figures.
The pages are served by a local http.server and visited by one crawler page (same-origin
iframes) that POSTs its findings back to that server, so one headless Chromium process checks
the whole site; no Python package beyond MkDocs is needed.  The examples are not run again: the site is built from the outputs of
tests/examples/worked.py (NANOPOS_DOCS_EXAMPLES_FROM).
"""

import functools
import http.server
import json
import os
import shutil
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from tests.examples import worked

ROOT = worked.ROOT
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
try:
    import mkdocs  # noqa: F401
    import mkdocstrings  # noqa: F401
    HAVE_MKDOCS = True
except ImportError:
    HAVE_MKDOCS = False

pytestmark = [
    pytest.mark.browser,
    pytest.mark.skipif(not HAVE_MKDOCS, reason="mkdocs/mkdocstrings not installed: pip install -e '.[docs]'"),
    pytest.mark.skipif(CHROMIUM is None and not os.environ.get("CI"),
                       reason="chromium not installed (CI installs it: .ci/run)"),
]

# API page -> names its rendered reference must show (as headings with anchors)
API_MEMBERS = {
    "api/system.html": ["nanopos.system.load_system", "nanopos.system.System"],
    "api/plant.html": ["nanopos.plant.compose.physics_plant", "nanopos.plant.linear.single_axis_plant"],
    "api/sim.html": ["nanopos.sim.twin.StageTwin", "nanopos.sim.experiments.Step"],
    "api/control.html": ["nanopos.control.analysis.loop_margins", "nanopos.control.shaping"],
    "api/ilc.html": ["nanopos.control.ilc.runner.IlcRun", "nanopos.control.ilc.filters.zpetc"],
    "api/identify.html": ["nanopos.identify.frf.periodic_estimate", "nanopos.identify.fit.fit_tf"],
    "api/flexure.html": ["nanopos.flexure.analysis.nmp_threshold", "nanopos.flexure.bearing.dp_bearing"],
    "api/actuator.html": ["nanopos.actuator.profile.mma_force_profile"],
    "api/export.html": ["nanopos.export.api.export_c"],
    "api/plot.html": ["nanopos.plot.loop", "nanopos.plot.record", "nanopos.plot.ilc_run"],
    "api/nanopos.html": ["nanopos"],
}

CRAWLER = """<!doctype html><html><head><meta charset="utf-8"><title>crawler</title></head><body>
<script>
const pages = %s;
function visit(p) {
  return new Promise(resolve => {
    const f = document.createElement('iframe');
    f.style.width = '1280px'; f.style.height = '900px';
    const timer = setTimeout(() => resolve({page: p, loaded: false}), 20000);
    f.onload = () => {
      clearTimeout(timer);
      const d = f.contentDocument;
      const imgs = [...d.images].map(i => ({src: i.getAttribute('src'), ok: i.complete && i.naturalWidth > 0}));
      const links = [...d.querySelectorAll('a[href]')].map(a => a.href)
        .filter(h => h.startsWith(location.origin)).map(h => h.split('#')[0]);
      const ids = [...d.querySelectorAll('[id]')].map(e => e.id);
      resolve({page: p, loaded: true, title: d.title, article: !!d.querySelector('article'),
               imgs: imgs, links: [...new Set(links)], ids: ids,
               doc_objects: d.querySelectorAll('.doc.doc-object').length,
               text_len: (d.querySelector('article') || d.body).innerText.length});
      f.remove();
    };
    f.src = p;
    document.body.appendChild(f);
  });
}
(async () => {
  const out = [];
  for (const p of pages) out.push(await visit(p));
  const all = [...new Set(out.flatMap(r => r.links || []))];
  const status = {};
  for (const u of all) {
    try { status[u] = (await fetch(u, {method: 'HEAD'})).status; } catch (e) { status[u] = String(e); }
  }
  await fetch('/_result', {method: 'POST', body: JSON.stringify({pages: out, links: status})});
})();
</script></body></html>
"""


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    examples = worked.outputs(tmp_path_factory)
    bad = [n for n in worked.EXAMPLES if (examples / n / "rc.txt").read_text().split()[0] != "0"]
    assert not bad, f"examples failed (see tests/examples): {bad}"
    out = tmp_path_factory.mktemp("site") / "site"
    env = dict(os.environ, NANOPOS_DOCS_EXAMPLES_FROM=str(examples), NO_MKDOCS_2_WARNING="1")
    p = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "-q", "-d", str(out)],
                       cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-5000:]
    assert "WARNING" not in p.stderr, p.stderr[-5000:]
    return out, examples


@pytest.fixture(scope="module")
def crawl(site, tmp_path_factory):
    out, _ = site
    pages = sorted(str(p.relative_to(out)) for p in out.rglob("*.html") if p.name != "404.html")
    (out / "_crawler.html").write_text(CRAWLER % json.dumps(["/" + p for p in pages]), encoding="utf-8")
    got = {}
    done = threading.Event()

    class Handler(_QuietHandler):
        def do_POST(self):                       # the crawler posts its findings here
            n = int(self.headers.get("Content-Length", 0))
            got["data"] = json.loads(self.rfile.read(n).decode("utf-8"))
            self.send_response(204)
            self.end_headers()
            done.set()

    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), functools.partial(Handler, directory=str(out)))
    threading.Thread(target=server.serve_forever, daemon=True).start()
    profile = tmp_path_factory.mktemp("chromium-profile")
    url = f"http://127.0.0.1:{server.server_address[1]}/_crawler.html"
    cmd = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
           "--disable-background-networking", "--disable-component-update", "--disable-sync",
           "--disable-extensions", "--disable-default-apps", f"--user-data-dir={profile}", url]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        finished = done.wait(timeout=180)
    finally:
        proc.terminate()
        try:
            _, err = proc.communicate(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            _, err = proc.communicate()
        server.shutdown()
    assert finished, "the crawler page did not report back within 180 s:\n" + (err or "")[-2000:]
    data = got["data"]
    return pages, {d["page"].lstrip("/"): d for d in data["pages"]}, data["links"]


class _QuietHandler(http.server.SimpleHTTPRequestHandler):
    def log_message(self, *args):
        pass


def test_every_page_loads(crawl):
    pages, seen, _ = crawl
    assert len(pages) >= 30
    for p in ("index.html", "getting-started.html", "ilc.html", "thesis-notes.html", "reproduction-report.html",
              "examples/index.html", "api/index.html"):
        assert p in pages
    bad = [p for p in pages if not (seen[p]["loaded"] and seen[p]["article"] and seen[p]["text_len"] > 200)]
    assert not bad, f"pages that did not load or are empty: {bad}"


def test_every_image_resolves(crawl, site):
    out, _ = site
    _, seen, _ = crawl
    broken = [(p, i["src"]) for p, d in seen.items() for i in d["imgs"] if not i["ok"]]
    assert not broken, f"images that did not load: {broken}"
    for p, d in seen.items():
        for i in d["imgs"]:
            if not i["src"].startswith(("data:", "http")):
                assert (out / p).parent.joinpath(i["src"]).resolve().is_file(), (p, i["src"])


def test_every_internal_link_resolves(crawl):
    _, _, links = crawl
    assert links
    bad = {u: s for u, s in links.items() if s != 200}
    assert not bad, f"links inside the site that do not resolve: {bad}"


def test_api_pages_show_rendered_members(crawl):
    _, seen, _ = crawl
    for page, names in API_MEMBERS.items():
        d = seen[page]
        assert d["doc_objects"] > 0 or page == "api/nanopos.html", f"{page}: no rendered API objects"
        missing = [n for n in names if n not in d["ids"]]
        assert not missing, f"{page}: no rendered member {missing}"
    big = [p for p in API_MEMBERS if p != "api/nanopos.html" and seen[p]["doc_objects"] < 5]
    assert not big, f"API pages with fewer than 5 members: {big}"


def test_example_pages_show_their_figures_and_output(crawl, site):
    _, examples = site
    _, seen, _ = crawl
    for name in worked.EXAMPLES:
        d = seen[f"examples/{name}.html"]
        pngs = sorted(p.name for p in (examples / name).glob("*.png"))
        shown = sorted(Path(i["src"]).name for i in d["imgs"] if "/figures/" in i["src"] or i["src"].startswith("figures/"))
        assert pngs and shown == pngs, (name, shown, pngs)
        assert all(i["ok"] for i in d["imgs"])


def test_hook_and_test_runner_list_the_same_examples():
    sys.path.insert(0, str(ROOT / "docs"))
    try:
        import hooks
    finally:
        sys.path.pop(0)
    assert {k: v[0] for k, v in hooks.EXAMPLES.items()} == worked.EXAMPLES
