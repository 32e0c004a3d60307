"""The CLI: help texts, one-line errors, the reproduce verb."""

import subprocess
import sys

import pytest

from nanopos.cli.main import main


def run(*args):
    return subprocess.run([sys.executable, "-m", "nanopos.cli.main", *args], capture_output=True, text=True,
                          timeout=600)


def test_help_lists_verbs(capsys):
    assert main(["--help"]) == 0
    out = capsys.readouterr().out
    assert "reproduce" in out


def test_version(capsys):
    assert main(["--version"]) == 0
    assert "nanopos" in capsys.readouterr().out


@pytest.mark.parametrize("args,needle", [
    (["reproduce", "--only", "ch9"], "unknown chapter"),
    (["reproduce", "--bogus"], "No such option"),
    (["frobnicate"], "No such command"),
])
def test_bad_arguments_give_one_line_errors(args, needle):
    r = run(*args)
    assert r.returncode != 0
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, r.stderr
    assert lines[0].startswith("nanopos: error:") and needle in lines[0]
    assert "Traceback" not in r.stderr


def test_reproduce_refuses_foreign_folder(tmp_path):
    (tmp_path / "thesis.docx").write_text("precious")
    r = run("reproduce", "--only", "ch5", "--out", str(tmp_path))
    assert r.returncode == 1 and "--force" in r.stderr
    assert (tmp_path / "thesis.docx").read_text() == "precious"


@pytest.mark.slow
def test_reproduce_ch3_ch5_end_to_end(tmp_path):
    """`nanopos reproduce --only ch3,ch5` computes every ch3/ch5 claim and writes the report."""
    import json

    from nanopos.reproduce.registry import load_catalog

    out = tmp_path / "rep"
    r = run("reproduce", "--only", "ch3,ch5", "--out", str(out))
    assert r.returncode == 0, r.stderr[-3000:]
    data = json.loads((out / "results.json").read_text())
    ids = {c["id"]: c for c in data["claims"]}
    expected = {cid for cid, s in load_catalog().items() if s.chapter in ("ch3", "ch5")}
    assert set(ids) == expected
    missing = [cid for cid, c in ids.items() if c["computed"] is None]
    assert not missing, missing
    html = (out / "report.html").read_text()
    for png in (out / "figures").glob("*.png"):
        assert f"figures/{png.name}" in html
