"""Run one ``nanopos`` invocation in a warm worker process and classify what happened.

The worker (a ``spawn``-ed child with ``nanopos`` imported once) runs ``main(argv)`` in
process, in a fresh temporary folder, with Python's and the C level's stdout/stderr captured
and every warning that a plain ``nanopos`` process would print recorded.  The parent waits at
most ``timeout`` seconds; a case past the bound is a hang, the worker is killed and the next
case gets a fresh one.  A dead worker (segfault, ``os._exit``) is a crash.

Each case ends in one of

* ``OK`` -- exit 0 (or ``flexure nmp-check``'s verdict 3), every file written valid, JSON
  finite;
* ``CLEAN_ERROR`` -- a non-zero exit whose stderr is exactly one ``nanopos: error:`` line (or
  ``nanopos: stopped:`` for an ILC run stopped by its own checks), optionally after
  ``nanopos: warning:`` / ``nanopos: note:`` lines, with every pre-existing file unchanged and
  nothing corrupt or temporary left behind;
* ``DEFECT`` -- anything else (see :data:`SEVERITY` for the kinds, most important first).

This module imports neither pytest nor hypothesis nor nanopos, so the worker starts fast and
the harness can be used from a plain script (``python -m tests.fuzz.harness nanopos ARGS``).
"""

from __future__ import annotations

import dataclasses
import hashlib
import io
import json
import math
import multiprocessing as mp
import os
import re
import shlex
import shutil
import stat
import sys
import tempfile
import time
import traceback
from pathlib import Path

OK, CLEAN_ERROR, DEFECT = "OK", "CLEAN_ERROR", "DEFECT"

#: Special file contents of :class:`Case.files`: a named pipe or a folder where a file is expected.
FIFO = "<fifo>"
DIR = "<dir>"

#: Defect kinds, most important first (a case's kind is its most important reason).
SEVERITY = (
    "hang",                 # no answer within the time bound
    "crash",                # the worker died (segfault, os._exit, killed for memory)
    "data-loss",            # a file that existed before the run was changed or removed by a failed run
    "corrupt-output",       # a file written (or left) that its format's reader refuses
    "temp-left",            # an atomic writer's temporary file left behind
    "internal-error",       # `nanopos: internal error: ...`
    "exception",            # an exception escaped main() / a traceback printed
    "nonfinite-output",     # NaN/inf in JSON or text output, or in a written TOML/CSV
    "silent-accept",        # exit 0 although an option was given NaN/inf
    "warning",              # a Python warning (with its source line) would be printed
    "stderr",               # a failure whose stderr is not one `nanopos: error:` line
    "exit-code",            # odd exit status (aborted, error line with exit 0, failure with no message)
)

_INFO_PREFIXES = ("nanopos: warning:", "nanopos: note:", "warning: ", "wrote ")
_TERMINAL_PREFIXES = ("nanopos: error:", "nanopos: stopped:")
_NONFINITE_TEXT = re.compile(r"(?<![A-Za-z0-9_.])[-+]?(nan|inf|infinity)(?![A-Za-z0-9_])", re.IGNORECASE)
_WARNING_LINE = re.compile(r"^\s*\S+\.py:\d+: \w*Warning\b")
_SIDECAR_SUFFIXES = (".lock",)          # lock files beside a log (empty by design)
_TEMP_NAME = re.compile(r"^\..+\.[A-Za-z0-9_]{8}(\.[A-Za-z0-9]+)?$")   # atomic_path's mkstemp names


# ============================================================================ cases
@dataclasses.dataclass(frozen=True)
class Case:
    """One CLI invocation: ``argv`` run in a fresh folder holding ``files``.

    ``files`` maps a relative path to its bytes, :data:`FIFO` or :data:`DIR`.  ``nonfinite``
    names the options given NaN or an infinity (exit 0 with them is a silent accept).
    ``note`` says how the input files were made (for the report).  ``fsize`` caps the size of
    every file the run writes (``RLIMIT_FSIZE``), as a full disk or a quota would.
    """

    argv: tuple[str, ...]
    files: tuple[tuple[str, object], ...] = ()
    note: str = ""
    nonfinite: tuple[str, ...] = ()
    fsize: int | None = None        # file-size limit [bytes] during the run (RLIMIT_FSIZE): a full disk

    @property
    def verb(self) -> str:
        """The verb for grouping: ``design mma``, ``simulate xy``, ``simulate --system``, ``identify --data`` ..."""
        a = self.argv
        if not a:
            return ""
        if a[0] == "simulate":
            if "--system" in a:
                return "simulate --system"
            return next((f"simulate {w}" for w in a if w in ("single-axis", "xy")), "simulate")
        if a[0] == "identify" and (len(a) < 2 or a[1] not in ("excite", "show")):
            return "identify --data" if "--data" in a else "identify --on-twin" if "--on-twin" in a else "identify"
        if a[0] in ("init", "reproduce") or len(a) < 2:
            return a[0]
        return f"{a[0]} {a[1]}"

    def command(self) -> str:
        return "nanopos " + " ".join(shlex.quote(a) for a in self.argv)

    def describe(self) -> str:
        return self.command() + (f"   [{self.note}]" if self.note else "")

    def to_json(self) -> dict:
        files = {}
        for name, content in self.files:
            if isinstance(content, bytes):
                files[name] = {"bytes": len(content), "sha256": hashlib.sha256(content).hexdigest()[:16]}
            else:
                files[name] = content
        return {"argv": list(self.argv), "note": self.note, "files": files, "fsize": self.fsize}


@dataclasses.dataclass
class Outcome:
    """What one case did and how it is classified."""

    case: Case
    kind: str
    reasons: list[tuple[str, str]]      # (defect kind, detail), most important first
    rc: int | None
    out: str
    err: str
    seconds: float
    test: str = ""
    confirmed: bool | None = None       # DEFECT re-run in a fresh worker: a DEFECT again?
    collected: dict = dataclasses.field(default_factory=dict, repr=False)   # execute(collect=...)
    folder: str | None = None           # where the case ran (kept for a DEFECT with keep_defects)

    @property
    def defect_kind(self) -> str | None:
        return self.reasons[0][0] if self.reasons else None

    def summary(self) -> str:
        head = f"{self.kind:<11} rc={self.rc} {self.seconds:6.2f}s  {self.case.describe()}"
        lines = [head] + [f"    {k}: {d}" for k, d in self.reasons]
        if self.kind == DEFECT:
            tail = self.err.strip().splitlines()[-3:]
            lines += [f"    stderr| {t[:300]}" for t in tail]
            if self.confirmed is False:
                lines.append("    (not reproduced in a fresh worker: state-dependent)")
        return "\n".join(lines)

    def to_json(self) -> dict:
        return {"test": self.test, "kind": self.kind, "reasons": self.reasons, "rc": self.rc,
                "seconds": round(self.seconds, 3), "case": self.case.to_json(),
                "stderr_tail": self.err.strip().splitlines()[-5:], "stdout_tail": self.out.strip().splitlines()[-3:],
                "confirmed": self.confirmed, "folder": self.folder}


# ============================================================================ worker (child process)
def _child_env() -> dict:
    env = {"MPLBACKEND": "Agg", "COLUMNS": "100", "NO_COLOR": "1", "TERM": "dumb"}
    if "NUMBA_CACHE_DIR" in os.environ:
        env["NUMBA_CACHE_DIR"] = os.environ["NUMBA_CACHE_DIR"]
    return env


def _worker(conn, env: dict) -> None:  # pragma: no cover - runs in the child
    os.environ.update(env)
    for k in ("NANOPOS_DEBUG", "PYTHONWARNINGS"):
        os.environ.pop(k, None)
    try:
        from nanopos.cli.main import main
    except BaseException:
        conn.send({"ready": False, "error": traceback.format_exc()})
        return
    conn.send({"ready": True})
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):
            return
        if msg is None:
            return
        cwd, argv, fsize = msg
        conn.send(run_in_process(main, cwd, argv, fsize))


def run_in_process(main, cwd: str, argv, fsize: int | None = None) -> dict:
    """``main(argv)`` in ``cwd`` with stdout/stderr (Python and file-descriptor level) captured;
    ``fsize``: a file-size limit [bytes] for the run (writes past it fail with EFBIG)."""
    import resource
    import warnings

    sys.stdout.flush()
    sys.stderr.flush()
    fd_files = [tempfile.TemporaryFile(), tempfile.TemporaryFile()]
    saved = [os.dup(1), os.dup(2)]
    py_out, py_err = io.StringIO(), io.StringIO()
    old_streams = sys.stdout, sys.stderr
    old_cwd = os.getcwd()
    rc, exc_text, recorded = None, None, []
    old_fsize = resource.getrlimit(resource.RLIMIT_FSIZE)
    t0 = time.perf_counter()
    try:
        if fsize is not None:
            resource.setrlimit(resource.RLIMIT_FSIZE, (int(fsize), old_fsize[1]))
        os.dup2(fd_files[0].fileno(), 1)
        os.dup2(fd_files[1].fileno(), 2)
        sys.stdout, sys.stderr = py_out, py_err
        os.chdir(cwd)
        # entering catch_warnings resets the "shown once" registries: every case sees what a
        # fresh `nanopos` process would print (the default filters of a plain interpreter)
        with warnings.catch_warnings(record=True) as caught:
            try:
                rc = main(list(argv))
            except SystemExit as exc:
                code = exc.code
                rc = code if isinstance(code, int) else (0 if code is None else 1)
                if not isinstance(code, (int, type(None))):
                    py_err.write(f"{code}\n")
            except BaseException:
                exc_text = traceback.format_exc()
            recorded = [(w.category.__name__, str(w.message).splitlines()[0] if str(w.message) else "",
                         f"{w.filename}:{w.lineno}") for w in caught]
    finally:
        seconds = time.perf_counter() - t0
        if fsize is not None:
            resource.setrlimit(resource.RLIMIT_FSIZE, old_fsize)
        try:
            os.chdir(old_cwd)
        except OSError:
            os.chdir("/")
        sys.stdout, sys.stderr = old_streams
        for fd, s in zip((1, 2), saved):
            os.dup2(s, fd)
            os.close(s)
    texts = []
    for f in fd_files:
        f.seek(0)
        texts.append(f.read().decode("utf-8", "replace"))
        f.close()
    if rc is not None and not isinstance(rc, int):
        rc = 0
    return {"rc": rc, "out": py_out.getvalue() + texts[0], "err": py_err.getvalue() + texts[1],
            "exception": exc_text, "warnings": recorded, "seconds": seconds}


# ============================================================================ runner (parent)
class Runner:
    """Runs :class:`Case` s one at a time in a warm worker, at most ``timeout`` s each.

    ``recycle``: a fresh worker after this many cases (bounds state left by earlier cases).
    ``confirm``: re-run a DEFECT (not a hang) once in a fresh worker and record whether it
    reproduces.  Every outcome is appended to :attr:`outcomes`; ``report`` (a path) gets one
    JSON line per DEFECT, ``log`` one per case.
    """

    def __init__(self, root: str | Path | None = None, timeout: float = 60.0, recycle: int = 150,
                 confirm: bool = True, report: str | Path | None = None, keep_defects: bool = False,
                 log: str | Path | None = None):
        self.root = Path(root) if root else Path(tempfile.mkdtemp(prefix="nanopos-fuzz-"))
        self.root.mkdir(parents=True, exist_ok=True)
        self.timeout = float(timeout)
        self.recycle = int(recycle)
        self.confirm = confirm
        self.report = Path(report) if report else None
        self.keep_defects = keep_defects
        self.log = Path(log) if log else None
        self.outcomes: list[Outcome] = []
        self._proc = None
        self._conn = None
        self._served = 0
        self._n = 0

    # -- worker lifecycle
    def _start(self) -> None:
        ctx = mp.get_context("spawn")
        parent, child = ctx.Pipe()
        old = os.environ.pop("PYTHONWARNINGS", None)
        try:
            proc = ctx.Process(target=_worker, args=(child, _child_env()), daemon=True, name="nanopos-fuzz-worker")
            proc.start()
        finally:
            if old is not None:
                os.environ["PYTHONWARNINGS"] = old
        child.close()
        if not parent.poll(300):
            proc.kill()
            raise RuntimeError("the fuzz worker did not start within 300 s")
        hello = parent.recv()
        if not hello.get("ready"):
            proc.join(5)
            raise RuntimeError(f"the fuzz worker could not import nanopos:\n{hello.get('error')}")
        self._proc, self._conn, self._served = proc, parent, 0

    def _stop(self, kill: bool = False) -> None:
        if self._proc is None:
            return
        try:
            if not kill:
                self._conn.send(None)
                self._proc.join(10)
        except (OSError, BrokenPipeError):
            pass
        if self._proc.is_alive():
            self._proc.kill()
            self._proc.join(10)
        try:
            self._conn.close()
        except OSError:
            pass
        self._proc = self._conn = None

    def close(self) -> None:
        self._stop()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # -- one case
    def _exchange(self, cwd: Path, argv, fsize: int | None = None) -> dict:
        if self._proc is None or not self._proc.is_alive() or self._served >= self.recycle:
            self._stop()
            self._start()
        self._served += 1
        self._conn.send((str(cwd), tuple(argv), fsize))
        t0 = time.perf_counter()
        if self._conn.poll(self.timeout):
            try:
                return self._conn.recv()
            except (EOFError, OSError):
                self._proc.join(10)
                code = self._proc.exitcode
                self._stop(kill=True)
                return {"crash": f"the worker died (exit status {code})", "seconds": time.perf_counter() - t0}
        self._stop(kill=True)
        return {"hang": f"no answer within {self.timeout:g} s", "seconds": time.perf_counter() - t0}

    def execute(self, case: Case, test: str = "", collect: tuple[str, ...] = ()) -> Outcome:
        """Run ``case`` and classify it (no assertion); ``collect``: files whose bytes to keep."""
        self._n += 1
        d = self.root / f"case-{self._n:05d}"
        d.mkdir()
        materialise(case, d)
        before = snapshot(d)
        raw = self._exchange(d, case.argv, case.fsize)
        after = snapshot(d)
        kind, reasons = classify(case, raw, before, after, d)
        o = Outcome(case, kind, reasons, raw.get("rc"), raw.get("out", ""), raw.get("err", ""),
                    raw.get("seconds", 0.0), test)
        if kind == DEFECT and self.confirm and o.defect_kind != "hang":
            self._stop()
            d2 = self.root / f"case-{self._n:05d}-again"
            d2.mkdir()
            materialise(case, d2)
            b2 = snapshot(d2)
            raw2 = self._exchange(d2, case.argv, case.fsize)
            k2, r2 = classify(case, raw2, b2, snapshot(d2), d2)
            o.confirmed = k2 == DEFECT
            for r in r2:     # what the fresh worker saw in addition (a crash where the warm one raised)
                if r not in o.reasons:
                    o.reasons.append((r[0], f"in a fresh worker: {r[1]}"))
            _rmtree(d2)
        for name in collect:
            p = d / name
            if p.is_file():
                o.collected[name] = p.read_bytes()
        if kind == DEFECT and self.keep_defects:
            o.folder = str(d)
        self.outcomes.append(o)
        if self.log is not None:
            with open(self.log, "a", encoding="utf-8") as fh:
                fh.write(json.dumps(o.to_json()) + "\n")
        if kind == DEFECT and self.report is not None:
            with open(self.report, "a", encoding="utf-8") as fh:
                fh.write(json.dumps(o.to_json()) + "\n")
        if o.folder is None:
            _rmtree(d)
        return o

    # -- statistics
    @property
    def defects(self) -> list[Outcome]:
        return [o for o in self.outcomes if o.kind == DEFECT]

    def counts(self) -> dict:
        c = {OK: 0, CLEAN_ERROR: 0, DEFECT: 0}
        for o in self.outcomes:
            c[o.kind] += 1
        return c


def _rmtree(d: Path) -> None:
    shutil.rmtree(d, ignore_errors=True)


# ============================================================================ files
def materialise(case: Case, d: Path) -> None:
    """Create ``case.files`` under ``d`` (bytes, FIFOs, folders)."""
    for name, content in case.files:
        p = d / name
        p.parent.mkdir(parents=True, exist_ok=True)
        if content == FIFO:
            os.mkfifo(p)
        elif content == DIR:
            p.mkdir(exist_ok=True)
        elif isinstance(content, bytes):
            p.write_bytes(content)
        else:
            raise TypeError(f"file content must be bytes, FIFO or DIR, got {type(content).__name__}")


def snapshot(d: Path) -> dict:
    """relative path -> ('file', sha256, size) / ('dir',) / ('other', mode); never opens a non-regular file."""
    out = {}
    for root, dirs, files in os.walk(d):
        for n in dirs + files:
            p = Path(root) / n
            rel = str(p.relative_to(d))
            try:
                st = os.lstat(p)
            except OSError:
                continue
            if stat.S_ISREG(st.st_mode):
                h = hashlib.sha256()
                with open(p, "rb") as fh:
                    for chunk in iter(lambda: fh.read(1 << 20), b""):
                        h.update(chunk)
                out[rel] = ("file", h.hexdigest(), st.st_size)
            elif stat.S_ISDIR(st.st_mode):
                out[rel] = ("dir",)
            else:
                out[rel] = ("other", st.st_mode)
    return out


def _nonfinite_in(obj, where: str = "") -> str | None:
    if isinstance(obj, float) and not math.isfinite(obj):
        return where or "value"
    if isinstance(obj, dict):
        for k, v in obj.items():
            r = _nonfinite_in(v, f"{where}.{k}" if where else str(k))
            if r:
                return r
    if isinstance(obj, list):
        for i, v in enumerate(obj):
            r = _nonfinite_in(v, f"{where}[{i}]")
            if r:
                return r
    return None


def check_output_file(path: Path) -> tuple[str, str] | None:
    """``(defect kind, detail)`` if ``path`` is not a valid file of its extension, else None."""
    ext = path.suffix.lower()
    try:
        data = path.read_bytes()
    except OSError as exc:
        return "corrupt-output", f"{path.name}: unreadable ({exc})"
    if not data:
        return "corrupt-output", f"{path.name}: empty file"
    if ext == ".toml":
        import tomllib

        try:
            doc = tomllib.loads(data.decode("utf-8"))
        except (UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
            return "corrupt-output", f"{path.name}: not valid TOML ({exc})"
        bad = _nonfinite_in(doc)
        if bad:
            return "nonfinite-output", f"{path.name}: non-finite value at {bad}"
    elif ext == ".csv":
        try:
            text = data.decode("utf-8")
        except UnicodeDecodeError:
            return "corrupt-output", f"{path.name}: not UTF-8 text"
        rows = [ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
        if not rows:
            return "corrupt-output", f"{path.name}: no header/rows"
        width = len(rows[0].split(","))
        for i, ln in enumerate(rows[1:], 2):
            cells = ln.split(",")
            if len(cells) != width:
                return "corrupt-output", f"{path.name}: row {i} has {len(cells)} fields, header {width}"
            try:
                vals = [float(c) for c in cells]
            except ValueError:
                return "corrupt-output", f"{path.name}: row {i} is not numeric: {ln[:80]!r}"
            if not all(math.isfinite(v) for v in vals):
                return "nonfinite-output", f"{path.name}: non-finite value in row {i}: {ln[:80]!r}"
        if len(rows) < 2:
            return "corrupt-output", f"{path.name}: header but no data rows"
    elif ext in (".h5", ".hdf5"):
        try:
            import h5py
            import numpy as np

            problems = []
            with h5py.File(path, "r") as f:
                def visit(name, obj):
                    if isinstance(obj, h5py.Dataset) and obj.size <= 50_000_000:
                        np.asarray(obj[()])
                f.visititems(visit)
            if problems:
                return "corrupt-output", problems[0]
        except Exception as exc:  # noqa: BLE001 - any failure to read back is the finding
            return "corrupt-output", f"{path.name}: not readable as HDF5 ({type(exc).__name__}: {exc})"
    elif ext == ".png":
        if not data.startswith(b"\x89PNG\r\n\x1a\n") or not data.endswith(b"IEND\xaeB`\x82"):
            return "corrupt-output", f"{path.name}: not a complete PNG"
    elif ext == ".pdf":
        if not data.startswith(b"%PDF-") or b"%%EOF" not in data[-2048:]:
            return "corrupt-output", f"{path.name}: not a complete PDF"
    elif ext in (".svg", ".svgz"):
        import gzip
        import xml.etree.ElementTree as ET

        try:
            ET.fromstring(gzip.decompress(data) if ext == ".svgz" else data)
        except Exception as exc:  # noqa: BLE001
            return "corrupt-output", f"{path.name}: not valid SVG ({exc})"
    elif ext == ".json":
        try:
            json.loads(data, parse_constant=_refuse_constant)
        except ValueError as exc:
            return "corrupt-output", f"{path.name}: not valid finite JSON ({exc})"
    return None


def _refuse_constant(name):
    raise ValueError(f"non-finite JSON constant {name}")


# ============================================================================ classification
def _verdict_exit(case: Case, rc, err: str) -> bool:
    """``flexure nmp-check`` exits 3 (and says nothing on stderr) when NMP zeros appear: a result."""
    return rc == 3 and case.argv[:2] == ("flexure", "nmp-check") and not err.strip()


def classify(case: Case, raw: dict, before: dict, after: dict, d: Path) -> tuple[str, list[tuple[str, str]]]:
    """``(OK | CLEAN_ERROR | DEFECT, [(defect kind, detail), ...])`` for one run."""
    reasons: list[tuple[str, str]] = []
    if "hang" in raw:
        reasons.append(("hang", raw["hang"]))
    if "crash" in raw:
        reasons.append(("crash", raw["crash"]))
    rc = raw.get("rc")
    out, err = raw.get("out", ""), raw.get("err", "")
    ran = "hang" not in raw and "crash" not in raw
    if ran:
        if raw.get("exception"):
            last = raw["exception"].strip().splitlines()[-1]
            reasons.append(("exception", f"escaped main(): {last}"))
        for line in err.splitlines():
            if line.startswith("nanopos: internal error"):
                reasons.append(("internal-error", line[:400]))
                break
        if "Traceback (most recent call last)" in err or "Traceback (most recent call last)" in out:
            reasons.append(("exception", "a traceback was printed"))
        for cat, msg, where in raw.get("warnings", []):
            reasons.append(("warning", f"{cat}: {msg} ({_short(where)})"))
        for line in err.splitlines():
            if _WARNING_LINE.match(line):
                reasons.append(("warning", f"printed: {line.strip()[:200]}"))
                break
    ok_exit = ran and (rc == 0 or _verdict_exit(case, rc, err))
    failed = ran and not ok_exit

    # files: what changed, what is new
    changed = [p for p, v in before.items() if after.get(p) != v]
    new = [p for p in after if p not in before]
    if ran:
        for p in changed:
            if failed:
                reasons.append(("data-loss", f"{p} existed before and was "
                                f"{'removed' if p not in after else 'changed'} by a failed run"))
        for p in new + [p for p in changed if p in after]:
            name = Path(p).name
            if after[p][0] == "file" and _TEMP_NAME.match(name):
                reasons.append(("temp-left", f"{p}"))
                continue
            if after[p][0] != "file" or name.endswith(_SIDECAR_SUFFIXES):
                continue
            bad = check_output_file(d / p)
            if bad:
                reasons.append((bad[0], bad[1] + ("" if ok_exit else " (left by a failed run)")))

    if ok_exit:
        if "--json" in case.argv and rc == 0:
            try:
                json.loads(out, parse_constant=_refuse_constant)
            except ValueError as exc:
                kind = "nonfinite-output" if "non-finite" in str(exc) else "exception"
                reasons.append((kind, f"--json output: {exc}"[:300]))
        else:
            for line in out.splitlines():
                if _NONFINITE_TEXT.search(line):
                    reasons.append(("nonfinite-output", f"stdout: {line.strip()[:200]}"))
                    break
        if case.nonfinite:
            reasons.append(("silent-accept", f"exit 0 with {', '.join(case.nonfinite)}"))
        for line in err.splitlines():
            if line.startswith(_TERMINAL_PREFIXES):
                reasons.append(("exit-code", f"exit {rc} but stderr says: {line[:200]}"))
                break
    elif failed:
        lines = [ln for ln in err.splitlines() if ln.strip()]
        if any(r[0] == "internal-error" for r in reasons):   # already the finding; its line is the message
            lines = [ln for ln in lines if not ln.startswith("nanopos: internal error")] or ["nanopos: error: -"]
        terminal = [ln for ln in lines if ln.startswith(_TERMINAL_PREFIXES)]
        others = [ln for ln in lines if not ln.startswith(_TERMINAL_PREFIXES + _INFO_PREFIXES)]
        if rc in (130,) or any(ln.startswith(("nanopos: aborted", "nanopos: interrupted")) for ln in lines):
            reasons.append(("exit-code", f"exit {rc}: {lines[-1][:200] if lines else ''}"))
        elif not lines:
            reasons.append(("exit-code", f"exit {rc} with nothing on stderr"))
        elif len(terminal) != 1 or others or not lines[-1].startswith(_TERMINAL_PREFIXES):
            shown = (others or lines)[0]
            reasons.append(("stderr", f"{len(lines)} stderr line(s), not one error line: {shown[:200]!r}"))
        if terminal and terminal[-1].startswith("nanopos: stopped:") and rc != 3:
            reasons.append(("exit-code", f"'stopped' with exit {rc} (expected 3)"))

    reasons = _dedupe(sorted(reasons, key=lambda r: SEVERITY.index(r[0])))
    if reasons:
        return DEFECT, reasons
    return (OK if ok_exit else CLEAN_ERROR), []


def _dedupe(reasons):
    seen, out = set(), []
    for r in reasons:
        if r not in seen:
            seen.add(r)
            out.append(r)
    return out


def _short(where: str) -> str:
    for marker in ("site-packages/", "src/"):
        i = where.find(marker)
        if i >= 0:
            return where[i + len(marker):]
    return where


# ============================================================================ command line
def _main(argv: list[str]) -> int:  # pragma: no cover - a debugging aid
    """``python -m tests.fuzz.harness [--timeout S] nanopos ARGS...``: run and classify one invocation."""
    timeout = 60.0
    if argv[:1] == ["--timeout"]:
        timeout, argv = float(argv[1]), argv[2:]
    if argv[:1] == ["nanopos"]:
        argv = argv[1:]
    with Runner(timeout=timeout, confirm=False) as r:
        o = r.execute(Case(tuple(argv)))
    print(o.summary())
    print(o.out[-2000:])
    print(o.err[-2000:], file=sys.stderr)
    return 0 if o.kind != DEFECT else 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(_main(sys.argv[1:]))
