"""The harness itself: its classification of outcomes and its time bound."""

from __future__ import annotations

import pytest

from .harness import CLEAN_ERROR, DEFECT, OK, Case, Runner, check_output_file, classify


def _raw(rc=0, out="", err="", **kw):
    return {"rc": rc, "out": out, "err": err, "exception": None, "warnings": [], "seconds": 0.1, **kw}


def _kind(raw, argv=("design", "wire"), before=None, after=None, tmp_path=None, **case_kw):
    return classify(Case(tuple(argv), **case_kw), raw, before or {}, after or {}, tmp_path)


@pytest.mark.parametrize("raw, kind, reason", [
    (_raw(0, "ok\n"), OK, None),
    (_raw(1, err="nanopos: error: --width must be a length in (0, 1] m, got 1e+308\n"), CLEAN_ERROR, None),
    (_raw(2, err="nanopos: error: Invalid value for '--points'\n"), CLEAN_ERROR, None),
    (_raw(1, err="nanopos: note: no input column\nnanopos: error: bad\n"), CLEAN_ERROR, None),
    (_raw(1, err="nanopos: internal error: ZeroDivisionError: x (set NANOPOS_DEBUG=1 ...)\n"), DEFECT,
     "internal-error"),
    (_raw(1, err="Traceback (most recent call last):\n  File x\nValueError: y\n"), DEFECT, "exception"),
    (_raw(1, err="nanopos: error: one\nnanopos: error: two\n"), DEFECT, "stderr"),
    (_raw(1, err="some noise\nnanopos: error: bad\n"), DEFECT, "stderr"),
    (_raw(1, err=""), DEFECT, "exit-code"),
    (_raw(0, err="nanopos: error: but exit 0\n"), DEFECT, "exit-code"),
    (_raw(130, err="nanopos: aborted\n"), DEFECT, "exit-code"),
    (_raw(0, warnings=[("RuntimeWarning", "divide by zero", "x.py:3")]), DEFECT, "warning"),
    (_raw(1, err="/x/y.py:10: RuntimeWarning: overflow\n  a = b*c\nnanopos: error: z\n"), DEFECT, "warning"),
    (_raw(0, out="DC gain inf um/V\n"), DEFECT, "nonfinite-output"),
    (_raw(0, out="information: nanometre\n"), OK, None),
    ({"hang": "no answer within 60 s", "seconds": 60}, DEFECT, "hang"),
    ({"crash": "the worker died (exit status -11)", "seconds": 1}, DEFECT, "crash"),
])
def test_classify(raw, kind, reason):
    k, reasons = _kind(raw)
    assert k == kind, reasons
    assert (reasons[0][0] if reasons else None) == reason


def test_classify_json_and_silent_accept():
    assert _kind(_raw(0, out='{"a": NaN}'), argv=("design", "wire", "--json"))[1][0][0] == "nonfinite-output"
    assert _kind(_raw(0, out='{"a": 1.5}'), argv=("design", "wire", "--json"))[0] == OK
    k, r = _kind(_raw(0), nonfinite=("--power nan",))
    assert k == DEFECT and r[0][0] == "silent-accept"


def test_classify_verdict_and_stopped():
    assert _kind(_raw(3), argv=("flexure", "nmp-check", "mech1"))[0] == OK
    assert _kind(_raw(3, err="nanopos: stopped: diverged\n"), argv=("ilc", "run"))[0] == CLEAN_ERROR
    assert _kind(_raw(1, err="nanopos: stopped: diverged\n"), argv=("ilc", "run"))[1][0][0] == "exit-code"


def test_classify_files(tmp_path):
    (tmp_path / "out.toml").write_text("a = nan\n")
    (tmp_path / ".out.abcd1234.toml").write_text("x")
    (tmp_path / "kept.csv").write_text("t,u\n0,1\n")
    after = {"out.toml": ("file", "h1", 8), ".out.abcd1234.toml": ("file", "h2", 1), "kept.csv": ("file", "h", 1)}
    before = {"kept.csv": ("file", "h0", 1)}
    k, r = classify(Case(("init",)), _raw(1, err="nanopos: error: x\n"), before, after, tmp_path)
    kinds = [x[0] for x in r]
    assert k == DEFECT and kinds[:3] == ["data-loss", "temp-left", "nonfinite-output"], r


@pytest.mark.parametrize("name, data, bad", [
    ("a.toml", b"x = 1\n", False), ("a.toml", b"x = [", True), ("a.csv", b"t,u\n0,1\n1,2\n", False),
    ("a.csv", b"t,u\n0,1\n1\n", True), ("a.csv", b"t,u\n0,nan\n", True), ("a.png", b"\x89PNG\r\n\x1a\nxx", True),
    ("a.pdf", b"%PDF-1.4\n...%%EOF\n", False), ("a.svg", b"<svg></svg>", False), ("a.svg", b"<svg>", True),
    ("a.h5", b"not hdf5", True), ("a.json", b'{"a": Infinity}', True), ("a.txt", b"", True),
])
def test_check_output_file(tmp_path, name, data, bad):
    p = tmp_path / name
    p.write_bytes(data)
    assert (check_output_file(p) is not None) == bad


def test_time_bound_kills_and_recovers(tmp_path):
    """A case past the bound is a hang; the next case gets a fresh worker."""
    with Runner(tmp_path, timeout=0.3, confirm=False) as r:
        slow = r.execute(Case(("design", "mma", "--mesh", "medium")))
        assert slow.kind == DEFECT and slow.defect_kind == "hang"
        r.timeout = 120
        again = r.execute(Case(("design", "wire", "--json")))
        assert again.kind == OK, again.summary()
