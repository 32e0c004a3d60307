"""ILC logs that cannot lose or mix up data (issue 16, "What to build" 1).

Run identity checked on resume, row checksums, the journal beside the HDF5 file (torn tails),
one writer per log (a lock taken before anything is created), a run killed before its first
row, and disk-full ending in one line with the log still resumable.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

from nanopos.control.ilc import filters as F
from nanopos.control.ilc import rig as R
from nanopos.control.ilc import update as U
from nanopos.control.ilc.runner import IlcRun, read_log
from nanopos.errors import NanoposError

from .conftest import one_line_error

FS = 10_000.0
N = 2000          # samples per iteration (5 Hz): 16 kB per signal and iteration
FULL = 6          # iterations of the reference run


def _setup(seed=3):
    rig = R.LinearLoopRig.single_axis(noise_rms=4e-9, seed=seed, loop_gain_factor=0.63)
    law = U.ClassicalIlc(F.phase_lead(0.5, 6, FS), F.butterworth_q(7, 400.0, FS))
    r = 1e-3 * np.sin(2 * np.pi * 5.0 * np.arange(N) / FS)
    return rig, law, r


def _run(path, iterations=FULL, stop_after=None, **kw):
    rig, law, r = _setup()
    cb = None if stop_after is None else (lambda j, rms: j < stop_after - 1)
    return IlcRun(rig, law, r, iterations, log=path, warmup_iterations=1, **kw).run(callback=cb)


def _resume(path, iterations=FULL, wrap=None, **kw):
    """Resume ``path`` on a fresh rig; (result, the notes resume gave as warnings)."""
    import warnings

    rig, law, _ = _setup()
    rig = rig if wrap is None else wrap(rig)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        res = IlcRun.resume(rig, law, path, iterations, **kw).run()
    return res, [str(w.message) for w in caught if issubclass(w.category, UserWarning)]


@pytest.fixture(scope="module")
def full(tmp_path_factory):
    """The uninterrupted run every resumed run must reproduce bit for bit."""
    p = tmp_path_factory.mktemp("full") / "full.h5"
    _run(p)
    return read_log(p)


def _same_as_full(path, full, n=FULL):
    got = read_log(path)
    for key in ("u", "e", "y", "rms_error"):
        assert got[key].shape[0] == n, key
        assert np.array_equal(got[key], full[key][:n]), key


def _journal(path) -> Path:
    return path.with_name(path.name + ".journal")


def _files_digest(path) -> str:
    h = hashlib.sha256()
    for p in (path, _journal(path)):
        h.update(p.read_bytes() if p.exists() else b"-")
    return h.hexdigest()


# ============================================================================ 1. run identity
@pytest.fixture(scope="module")
def cli_log(tmp_path_factory):
    """A 2-iteration `ilc run` log on the linear backend (5 Hz, 2000 samples)."""
    from nanopos.cli.main import main

    p = tmp_path_factory.mktemp("cli") / "run.h5"
    assert main(["ilc", "run", "--backend", "linear", "--iterations", "2", "--frequency-hz", "5",
                 "--log", str(p), "--json"]) == 0
    return p


def test_log_records_the_run_identity(cli_log):
    with h5py.File(cli_log) as f:
        a = {k: (v.decode() if isinstance(v, bytes) else v) for k, v in f.attrs.items()}
        ident = {k: (v.item() if hasattr(v, "item") else v) for k, v in f["identity"].attrs.items()}
        ref = f["reference"][()]
        sums = f["row_sha256"].asstr()[()]
    assert "ClassicalIlc" in a["law"] and "0.5·z^6" in a["law"] and "Butterworth 7th 400 Hz" in a["law"]
    assert len(a["law_sha256"]) == 64 and a["rig"] == "LinearLoopRig" and a["fs_hz"] == FS
    want = hashlib.sha256(repr(ref.shape).encode() + np.ascontiguousarray(ref, "<f8").tobytes()).hexdigest()
    assert a["reference_sha256"] == want
    assert "identity" not in a                     # one attribute per field in /identity, no JSON string
    assert ident["--system"] == "single-axis" and ident["--backend"] == "linear" and ident["--law"] == "classical"
    assert ident["--amplitude-mm"] == 4.0 and ident["--frequency-hz"] == 5.0 and ident["--seed"] == 0
    assert ident["--q-cutoff-hz"] == 400.0 and ident["--waveform"] == "sine"
    assert len(ident["the system description (--system, --set; sha256)"]) == 64
    assert len(sums) == 2 and all(len(s) == 64 for s in sums)


@pytest.mark.parametrize("option, value, logged", [
    ("--law", "three-buffer", "'classical'"),
    ("--q-cutoff-hz", "300", "400.0"),
    ("--amplitude-mm", "3", "4.0"),
    ("--frequency-hz", "4", "5.0"),
    ("--seed", "1", "0"),
    ("--gain", "0.4", "0.5"),
    ("--backend", "twin", "'linear'"),
    ("--system", "xy", "'single-axis'"),
    ("--set", "axis.x.flexure.stiffness=4e3", None),
])
def test_resume_refuses_another_identity_naming_the_field(cli_log, tmp_path, cli, option, value, logged):
    p = _copy_log(cli_log, tmp_path / "run.h5")
    before = _files_digest(p)
    args = {"--backend": "linear", "--frequency-hz": "5", option: value}
    code, out, err = cli("ilc", "run", *[x for kv in args.items() for x in kv], "--iterations", "4",
                         "--log", p, "--resume")
    assert one_line_error(code, err), err
    field = "the system description" if option == "--set" else option
    assert "cannot resume" in err and field in err, err
    if logged is not None:
        assert f"is {logged} in the log" in err, err
    assert _files_digest(p) == before          # nothing was written


def test_library_resume_refuses_another_law(tmp_path):
    p = tmp_path / "log.h5"
    _run(p, 2)
    rig, _, _ = _setup()
    other = U.ClassicalIlc(F.phase_lead(0.5, 6, FS), F.butterworth_q(7, 300.0, FS))
    with pytest.raises(NanoposError, match="the law is .*400 Hz.* in the log but .*300 Hz"):
        IlcRun.resume(rig, other, p, 4)
    with pytest.raises(NanoposError, match="the law is 'ClassicalIlc"):
        IlcRun.resume(rig, U.ThreeBufferIlc(F.phase_lead(0.5, 6, FS), F.butterworth_q(7, 400.0, FS)), p, 4)
    with pytest.raises(NanoposError, match="does not record seed"):
        IlcRun.resume(rig, _setup()[1], p, 4, identity={"seed": 3})


def test_law_identity_names_the_filters_and_ignores_last_bit_differences():
    from nanopos.control.ilc.filters import IlcFilter
    from nanopos.control.ilc.runner import law_identity

    Q = F.butterworth_q(7, 400.0, FS)
    desc, sha = law_identity(U.ClassicalIlc(F.phase_lead(0.5, 6, FS), Q))
    assert desc.startswith("ClassicalIlc(L=0.5·z^6, Q=Butterworth 7th 400 Hz (zero-phase)")
    nudged = IlcFilter(Q.zeros, Q.poles * (1 + 1e-15), Q.gain, Q.lead, Q.zero_phase, Q.fs, Q.name)   # another BLAS
    assert law_identity(U.ClassicalIlc(F.phase_lead(0.5, 6, FS), nudged))[1] == sha
    moved = IlcFilter(Q.zeros, Q.poles * (1 + 1e-6), Q.gain, Q.lead, Q.zero_phase, Q.fs, Q.name)      # same name
    assert law_identity(U.ClassicalIlc(F.phase_lead(0.5, 6, FS), moved))[1] != sha


@pytest.fixture(scope="module")
def twin_log(tmp_path_factory):
    """A 1-iteration `ilc run` log on the twin (thesis sine, default options)."""
    from nanopos.cli.main import main

    p = tmp_path_factory.mktemp("twin") / "twin.h5"
    assert main(["ilc", "run", "--iterations", "1", "--log", str(p), "--json"]) == 0
    return p


def _copy_log(src: Path, dst: Path) -> Path:
    shutil.copy(src, dst)
    if _journal(src).exists():
        shutil.copy(_journal(src), _journal(dst))
    return dst


def test_twin_log_resumed_on_the_linear_backend_is_refused_in_one_line(twin_log, tmp_path, cli):
    p = _copy_log(twin_log, tmp_path / "twin.h5")
    code, out, err = cli("ilc", "run", "--backend", "linear", "--iterations", "2", "--log", p, "--resume")
    assert one_line_error(code, err), err
    assert "--backend is 'twin' in the log but 'linear' in this run" in err


# ============================================================================ 2. checksums
def _damage(path, how):
    with h5py.File(path, "r+") as f:
        if how == "zero-u":
            f["u"][-1] = np.zeros(N)
        elif how == "stale-e":
            f["e"][-1] = f["e"][-2]
        elif how == "between-resizes":        # killed after u/e/y grew, before rms_error did
            for name in ("u", "e", "y"):
                f[name].resize(f[name].shape[0] + 1, axis=0)
                f[name][-1] = np.full(N, 1e-3)


@pytest.mark.parametrize("journal", [False, True], ids=["hdf5-only", "with-journal"])
@pytest.mark.parametrize("how", ["zero-u", "stale-e"])
def test_damaged_last_row_is_detected_and_resume_is_exact(tmp_path, full, how, journal):
    p = tmp_path / "part.h5"
    _run(p, stop_after=4)
    if not journal:
        _journal(p).unlink(missing_ok=True)
    _damage(p, how)
    res, notes = _resume(p)
    assert res.completed and res.iterations == FULL
    assert len(notes) == 1, notes
    if journal:
        assert "iteration 3 failed its checksum" in notes[0] and "4 iterations kept" in notes[0]
    else:
        assert "kept the 3 intact iterations" in notes[0]
    _same_as_full(p, full)


def test_kill_between_row_resizes_resumes_with_the_intact_rows(tmp_path, full):
    p = tmp_path / "part.h5"
    _run(p, stop_after=3)
    _journal(p).unlink(missing_ok=True)
    _damage(p, "between-resizes")
    res, notes = _resume(p)
    assert res.completed and "kept the 3 intact iterations" in notes[0] and "1 dropped" in notes[0]
    _same_as_full(p, full)


# ============================================================================ 3. torn tail
def _cut(path: Path, nbytes: int) -> None:
    size = path.stat().st_size
    os.truncate(path, size - nbytes)


def test_torn_hdf5_tail_is_rebuilt_from_the_journal(tmp_path, full):
    p = tmp_path / "part.h5"
    _run(p, stop_after=4)
    _cut(p, 64 * 1024)
    with pytest.raises(OSError):
        h5py.File(p, "r")
    res, notes = _resume(p)
    assert res.completed and len(notes) == 1 and "rebuilt from part.h5.journal: 4 iterations recovered" in notes[0]
    _same_as_full(p, full)


def test_torn_hdf5_and_journal_keep_every_intact_journal_record(tmp_path, full):
    p = tmp_path / "part.h5"
    _run(p, stop_after=5)
    _cut(p, 64 * 1024)
    _cut(_journal(p), 64 * 1024)           # a record is ~50 kB: the last one and part of another are lost
    res, notes = _resume(p)
    m = re.search(r"rebuilt from part.h5.journal: (\d+) iterations recovered", notes[0])
    assert m and int(m.group(1)) == 3, notes
    assert res.completed
    _same_as_full(p, full)


def test_the_journal_is_append_only_npz_records_without_pickle(tmp_path):
    from nanopos.control.ilc.log import _scan

    p = tmp_path / "log.h5"
    _run(p, 3)
    scan = _scan(_journal(p))
    assert scan.count == 3 and scan.header["log_id"] == read_log(p)["attrs"]["log_id"]
    raw = _journal(p).read_bytes()
    off = 44 + int.from_bytes(raw[4:12], "little")            # the first row record
    n = int.from_bytes(raw[off + 4:off + 12], "little")
    payload = raw[off + 44:off + 44 + n]
    assert raw[off:off + 4] == b"NPJ1" and hashlib.sha256(payload).digest() == raw[off + 12:off + 44]
    import io
    with np.load(io.BytesIO(payload), allow_pickle=False) as z:
        assert {"u", "e", "y", "rms", "digest", "state"} <= set(z.files)
        assert str(z["digest"]) == read_log(p)["row_sha256"][0]


# ============================================================================ 4. one writer per log
def test_a_second_writer_is_refused_while_the_first_runs(tmp_path, full):
    p = tmp_path / "log.h5"
    seen = []

    def intruder(j, rms):
        if j == 1:
            for overwrite in (False, True):
                with pytest.raises(NanoposError, match="another run is writing this log"):
                    _run(p, 2, overwrite=overwrite)
            with pytest.raises(NanoposError, match="another run is writing this log"):
                rig, law, _ = _setup()
                IlcRun.resume(rig, law, p, 8).run()
            seen.append(j)

    rig, law, r = _setup()
    IlcRun(rig, law, r, FULL, log=p, warmup_iterations=1).run(callback=intruder)
    assert seen == [1]
    _same_as_full(p, full)


_WRITER = r"""
import json, sys, time, pathlib
import numpy as np
from nanopos.control.ilc import filters as F, rig as R, update as U
from nanopos.control.ilc.runner import IlcRun
from nanopos.errors import NanoposError
log, seed, overwrite, barrier = sys.argv[1], int(sys.argv[2]), sys.argv[3] == "1", pathlib.Path(sys.argv[4])

class Slow:
    def __init__(self, rig):
        self.rig, self.fs = rig, rig.fs
    def run_iteration(self, r, u):
        time.sleep(0.3)
        return self.rig.run_iteration(r, u)
    def get_state(self):
        return self.rig.get_state()

rig = Slow(R.LinearLoopRig.single_axis(noise_rms=4e-9, seed=seed, loop_gain_factor=0.63))
law = U.ClassicalIlc(F.phase_lead(0.5, 6, 1e4), F.butterworth_q(7, 400.0, 1e4))
r = 1e-3 * np.sin(2 * np.pi * 5.0 * np.arange(2000) / 1e4)
(barrier / f"ready{seed}").touch()
while len(list(barrier.glob("ready*"))) < 3:
    time.sleep(0.005)
try:
    res = IlcRun(rig, law, r, 8, log=log, overwrite=overwrite, warmup_iterations=1).run()
except NanoposError as exc:
    print(exc, file=sys.stderr)
    sys.exit(1)
print(json.dumps(res.rms_error.tolist()))
"""


def _verified_rows(path) -> int:
    """Rows of a log whose checksums all hold (asserts it)."""
    from nanopos.control.ilc.log import Row

    with h5py.File(path) as f:
        sums = f["row_sha256"].asstr()[()]
        for j, want in enumerate(sums):
            state = f["rig_state"].asstr()[j]
            row = Row(f["u"][j], f["e"][j], f["y"][j], float(f["rms_error"][j]), state)
            assert row.digest() == want, j
        assert all(f[k].shape[0] == len(sums) for k in ("u", "e", "y", "rms_error", "rig_state"))
        return len(sums)


@pytest.mark.parametrize("overwrite", [False, True], ids=["no-force", "force"])
def test_three_concurrent_writers_of_one_log_exactly_one_wins(tmp_path, overwrite):
    p = tmp_path / "same.h5"
    if overwrite:                                       # an earlier, complete log the losers must not empty
        rig, law, r = _setup(seed=99)
        IlcRun(rig, law, r, 2, log=p).run()
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    procs = [subprocess.Popen([sys.executable, "-c", _WRITER, str(p), str(seed), str(int(overwrite)), str(tmp_path)],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env) for seed in (1, 2, 3)]
    results = [(pr.wait(timeout=120),) + pr.communicate() for pr in procs]
    winners = [i for i, (rc, _, _) in enumerate(results) if rc == 0]
    assert len(winners) == 1, results
    for i, (rc, _, err) in enumerate(results):
        if i != winners[0]:
            assert rc == 1 and ("another run is writing this log" in err or "log exists" in err), err
    assert _verified_rows(p) == 8                       # complete, every checksum holds
    assert read_log(p)["rms_error"].tolist() == json.loads(results[winners[0]][1])     # the winner's data


# ============================================================================ 5. killed before the first row
class _Crash:
    """A rig that dies (like a kill) on its ``at``-th call of run_iteration."""

    def __init__(self, rig, at):
        self.rig, self.fs, self.calls, self.at = rig, rig.fs, 0, at

    def run_iteration(self, r, u):
        self.calls += 1
        if self.calls == self.at:
            raise KeyboardInterrupt
        return self.rig.run_iteration(r, u)

    def get_state(self):
        return self.rig.get_state()

    def set_state(self, state):
        self.rig.set_state(state)


def test_run_killed_before_its_first_row_resumes_as_a_fresh_run(tmp_path):
    fresh = tmp_path / "fresh.h5"
    rig, law, r = _setup()
    IlcRun(rig, law, r, 3, log=fresh, warmup_iterations=1, fade_in=True).run()
    p = tmp_path / "killed.h5"
    rig, law, r = _setup()
    with pytest.raises(KeyboardInterrupt):      # fade-in period, warm-up, then the kill in iteration 0
        IlcRun(_Crash(rig, 3), law, r, 3, log=p, warmup_iterations=1, fade_in=True).run()
    assert read_log(p)["u"].shape[0] == 0
    res, notes = _resume(p, 3, wrap=lambda rig: _Crash(rig, 0))      # the same rig class, now not dying
    assert res.completed and "starting the run afresh" in notes[0]
    a, b = read_log(fresh), read_log(p)
    for key in ("u", "e", "y", "rms_error"):
        assert np.array_equal(a[key], b[key]), key


def _strip_rows(path: Path) -> None:
    """The log as a run killed before its first row leaves it: header only."""
    with h5py.File(path, "r+") as f:
        for name in ("u", "e", "y", "rms_error", "rig_state", "row_sha256"):
            if name in f:
                f[name].resize(0, axis=0)
        if "rig_states" in f:
            del f["rig_states"]
    j = _journal(path)
    if j.exists():
        raw = j.read_bytes()
        j.write_bytes(raw[:44 + int.from_bytes(raw[4:12], "little")])


def test_twin_run_killed_before_its_first_row_resumes_without_a_limit_error(twin_log, tmp_path, cli):
    p = _copy_log(twin_log, tmp_path / "twin.h5")
    _strip_rows(p)
    code, out, err = cli("ilc", "run", "--iterations", "1", "--log", p, "--resume", "--json")
    assert code == 0, err
    assert json.loads(out)["iterations"] == 1 and "starting the run afresh" in err
    assert np.array_equal(read_log(p)["e"], read_log(twin_log)["e"])


# ============================================================================ 6. disk full
def _fail_after(monkeypatch, target, name, calls):
    """Make ``target.name`` raise ENOSPC from its ``calls``-th call on."""
    import errno

    orig = getattr(target, name)
    count = {"n": 0}

    def failing(*args, **kwargs):
        count["n"] += 1
        if count["n"] >= calls:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return orig(*args, **kwargs)

    monkeypatch.setattr(target, name, failing)


def test_disk_full_in_the_journal_ends_in_one_error_and_the_log_resumes(tmp_path, full, monkeypatch):
    from nanopos.control.ilc import log as LOG

    p = tmp_path / "log.h5"
    _fail_after(monkeypatch, LOG, "_write_all", 4)     # header, rows 0 and 1 written; row 2 fails
    with pytest.raises(NanoposError, match=r"log write failed: No space left on device; 2 iterations are in the log"):
        _run(p)
    monkeypatch.undo()
    res, notes = _resume(p)
    assert res.completed and notes == []
    _same_as_full(p, full)


def test_disk_full_in_the_hdf5_file_ends_in_one_error_and_the_log_resumes(tmp_path, full, monkeypatch):
    from nanopos.control.ilc import log as LOG

    p = tmp_path / "log.h5"
    rig, law, r = _setup()

    def fill_disk(j, rms):
        if j == 2:
            _fail_after(monkeypatch, LOG._GuardedFile, "_write_all", 1)

    with pytest.raises(NanoposError, match=r"log write failed: No space left on device; 4 iterations are in the log"):
        IlcRun(rig, law, r, FULL, log=p, warmup_iterations=1).run(callback=fill_disk)
    monkeypatch.undo()
    res, notes = _resume(p)
    assert res.completed and len(notes) == 1 and "4 iterations" in notes[0]
    _same_as_full(p, full)


def test_file_size_limit_ends_in_one_line_not_a_crash_and_the_log_resumes(tmp_path, cli):
    p = tmp_path / "run.h5"
    args = ["ilc", "run", "--backend", "linear", "--iterations", str(FULL), "--frequency-hz", "5", "--log", str(p)]
    code = ("import resource, sys; resource.setrlimit(resource.RLIMIT_FSIZE, (200_000, 200_000)); "
            "from nanopos.cli.main import main; sys.exit(main(sys.argv[1:]))")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    pr = subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True, env=env, timeout=300)
    assert pr.returncode == 1, (pr.returncode, pr.stderr)
    assert one_line_error(pr.returncode, pr.stderr), pr.stderr
    m = re.search(r"log write failed: File too large; (\d) iterations are in the log", pr.stderr)
    assert m and 1 <= int(m.group(1)) < FULL, pr.stderr
    code, out, err = cli(*args, "--resume", "--json")
    assert code == 0, err
    assert json.loads(out)["iterations"] == FULL
    ref = tmp_path / "ref.h5"
    assert cli(*args[:-1], ref, "--json")[0] == 0
    assert np.array_equal(read_log(p)["u"], read_log(ref)["u"]) and _verified_rows(p) == FULL


# ============================================================================ 6. damaged logs on --resume (fuzz)
# The fuzz suite's seeds (tests/fuzz/conftest.py) and mutations (tests/fuzz/strategies.py): every
# resume of a damaged log ends in success with a correct, resumable log, or in one error line with
# the user's files byte for byte as they were and nothing left behind.
_OPTS = ["--frequency-hz", "100", "--amplitude-mm", "0.1"]
_LINEAR = ["ilc", "run", "--backend", "linear", *_OPTS]
_TWIN = ["ilc", "run", "--frequency-hz", "50", "--amplitude-mm", "0.1"]


@pytest.fixture(scope="module")
def fuzz_seed(tmp_path_factory):
    """{"run.h5", "run.h5.journal", "twin.h5", "twin.h5.journal"}: the bytes of the fuzz seed logs."""
    from nanopos.cli.main import main

    d = tmp_path_factory.mktemp("fuzz-seed")
    assert main([*_LINEAR, "--iterations", "2", "--log", str(d / "run.h5"), "--json"]) == 0
    assert main([*_TWIN, "--iterations", "2", "--log", str(d / "twin.h5"), "--json"]) == 0
    return {p.name: p.read_bytes() for p in d.iterdir() if not p.name.endswith(".lock")}


def _mutated(data: bytes, how: str, rng_seed: int, times: int = 1) -> bytes:
    from tests.fuzz import strategies as St

    rng = np.random.default_rng(rng_seed)
    for _ in range(times):
        data = St.MUTATIONS[how](data, rng)
    return data


def _resume_ends_well(cli, folder: Path, files: dict, argv: list, log: str, iterations: int = 3) -> str:
    """Write ``files`` into ``folder``, resume ``log``; check the outcome; "ok" or "error"."""
    folder.mkdir(parents=True, exist_ok=True)
    for name, data in files.items():
        (folder / name).write_bytes(data)
    code, out, err = cli(*argv, "--iterations", str(iterations), "--log", folder / log, "--resume", "--json")
    left = sorted(p.name for p in folder.iterdir() if not p.name.endswith(".lock"))
    if code == 0:
        assert all(ln.startswith(("nanopos: note:", "nanopos: warning:")) for ln in err.splitlines()), err
        assert read_log(folder / log)["rms_error"].shape[0] == iterations
        assert left == sorted({log, log + ".journal"}), left
        code2, _, err2 = cli(*argv, "--iterations", str(iterations + 1), "--log", folder / log, "--resume", "--json")
        assert code2 == 0 and err2 == "", err2                       # resumable, nothing left to repair
        assert read_log(folder / log)["rms_error"].shape[0] == iterations + 1
        return "ok"
    assert one_line_error(code, err), err
    assert left == sorted(files), left                              # nothing created, nothing left behind
    for name, data in files.items():
        assert (folder / name).read_bytes() == data, f"{name} changed by the failed resume"
    return "error"


def test_resume_of_a_log_hdf5_cannot_read_in_bounded_time_is_refused_in_one_line(fuzz_seed, tmp_path, cli,
                                                                                 monkeypatch):
    """Defect 1: three zeroed blocks made HDF5 spin at 100 % CPU past 120 s (also with --law three-buffer)."""
    import time

    monkeypatch.setenv("NANOPOS_ILC_LOG_TIMEOUT", "4")
    bad = _mutated(fuzz_seed["run.h5"], "zeroed", 1, times=3)
    for k, extra in enumerate(([], ["--law", "three-buffer"])):
        t0 = time.monotonic()
        outcome = _resume_ends_well(cli, tmp_path / f"h{k}", {"run.h5": bad}, _LINEAR + extra, "run.h5")
        assert time.monotonic() - t0 < 30
        assert outcome == "error"
    # with its journal the log is rebuilt from it
    files = {"run.h5": bad, "run.h5.journal": fuzz_seed["run.h5.journal"]}
    assert _resume_ends_well(cli, tmp_path / "j", files, _LINEAR, "run.h5") == "ok"


@pytest.mark.parametrize("how,rng_seed,times", [("zeroed", 3, 3), ("spliced", 1, 1)])
def test_a_failed_repair_leaves_the_log_byte_for_byte_unchanged(fuzz_seed, tmp_path, cli, how, rng_seed, times):
    """Defect 2: 'cannot repair the log (... wrong B-tree signature)' but run.h5 had been modified in place."""
    bad = _mutated(fuzz_seed["run.h5"], how, rng_seed, times)
    _resume_ends_well(cli, tmp_path / "a", {"run.h5": bad}, _LINEAR, "run.h5")


@pytest.mark.parametrize("rng_seed", range(12))
def test_damaged_logs_without_a_journal_end_in_success_or_one_line(fuzz_seed, tmp_path, cli, rng_seed, monkeypatch):
    """Defects 2 and 3 over more generator seeds: zeroed blocks, flipped bytes and splices."""
    monkeypatch.setenv("NANOPOS_ILC_LOG_TIMEOUT", "4")
    for how, times in (("zeroed", 3), ("bytes flipped", 1), ("spliced", 1)):
        bad = _mutated(fuzz_seed["run.h5"], how, rng_seed, times)
        _resume_ends_well(cli, tmp_path / f"{how}-{rng_seed}", {"run.h5": bad}, _LINEAR, "run.h5")


def test_flipped_bytes_end_in_one_line_and_leave_no_journal_tmp(fuzz_seed, tmp_path, cli):
    """Defect 3: TypeError (keys must be str, not bytes) and an empty run.h5.journal.tmp left behind."""
    bad = _mutated(fuzz_seed["run.h5"], "bytes flipped", 13)
    _resume_ends_well(cli, tmp_path / "a", {"run.h5": bad}, _LINEAR, "run.h5")
    assert not (tmp_path / "a" / "run.h5.journal.tmp").exists()


@pytest.mark.parametrize("journal", [False, True], ids=["hdf5-only", "with-journal"])
@pytest.mark.parametrize("how,rng_seed", [("tail zeroed", 0), ("truncated", 0), ("zeroed", 2), ("bytes flipped", 4)])
def test_twin_log_with_a_damaged_tail_ends_well(fuzz_seed, tmp_path, cli, how, rng_seed, journal, monkeypatch):
    """Defect 4: a twin log (array rig state) with a damaged tail: KeyError (Couldn't delete link), log modified."""
    monkeypatch.setenv("NANOPOS_ILC_LOG_TIMEOUT", "4")
    files = {"twin.h5": _mutated(fuzz_seed["twin.h5"], how, rng_seed)}
    if journal:
        files["twin.h5.journal"] = fuzz_seed["twin.h5.journal"]
    outcome = _resume_ends_well(cli, tmp_path / "a", files, _TWIN, "twin.h5")
    if journal:
        assert outcome == "ok"


def test_empty_log_with_an_intact_journal_is_rebuilt_from_it(fuzz_seed, tmp_path, cli):
    """Defect 5: an empty run.h5 was refused as 'not a nanopos ILC log' and rewritten by the failed run."""
    files = {"run.h5": b"", "run.h5.journal": fuzz_seed["run.h5.journal"]}
    assert _resume_ends_well(cli, tmp_path / "a", files, _LINEAR, "run.h5") == "ok"
    assert _resume_ends_well(cli, tmp_path / "b", {"run.h5": b""}, _LINEAR, "run.h5") == "error"
