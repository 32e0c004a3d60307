"""Fixtures of the fuzz suite: one warm CLI worker for the session, valid seed files written by
nanopos itself, the ``fuzz`` marker, and a summary of every case at the end of the run."""

from __future__ import annotations

import collections
from pathlib import Path

import pytest

from . import settings as S
from . import strategies as St
from .harness import DEFECT, Case, Runner

REPO = Path(__file__).resolve().parents[2]
_RUNNERS: list[Runner] = []


def pytest_configure(config):
    config.addinivalue_line(
        "markers", "fuzz: CLI fuzz/fault cases (tests/fuzz); a fixed subset by default, "
                   "NANOPOS_FUZZ_EXAMPLES=N (make fuzz) for a long run")
    # seed files drawn by hypothesis make long reprs; they are never printed (cases are not shrunk)
    config.addinivalue_line("filterwarnings", "ignore:Generating overly large repr:hypothesis.errors.HypothesisWarning")


def pytest_collection_modifyitems(config, items):
    here = Path(__file__).parent
    for item in items:
        if here in Path(str(item.fspath)).parents:
            item.add_marker(pytest.mark.fuzz)


@pytest.fixture(scope="session")
def runner(tmp_path_factory):
    r = Runner(tmp_path_factory.mktemp("fuzz-cases"), timeout=S.TIMEOUT, report=S.REPORT, log=S.LOG,
               keep_defects=True)
    _RUNNERS.append(r)
    yield r
    r.close()


def _produce(runner: Runner, argv, want, files=()) -> dict[str, bytes]:
    o = runner.execute(Case(tuple(argv), tuple(files)), test="seed files", collect=tuple(want))
    missing = [w for w in want if w not in o.collected]
    assert o.kind == "OK" and not missing, f"could not make seed files {want}:\n{o.summary()}\n{o.err}"
    return o.collected


@pytest.fixture(scope="session")
def seeds(runner) -> dict[str, bytes]:
    """Valid inputs, each written by nanopos (or, for recordings, by numpy/h5py/scipy) once."""
    s: dict[str, bytes] = {}
    s["system_sa"] = _produce(runner, ["init", "single-axis", "--out", "system.toml"], ["system.toml"])["system.toml"]
    s["system_xy"] = _produce(runner, ["init", "xy", "--out", "system.toml"], ["system.toml"])["system.toml"]
    s["ilc_cfg"] = _produce(runner, ["ilc", "config", "--template", "--out", "ilc.toml", "--frequency-hz", "100"],
                            ["ilc.toml"])["ilc.toml"]
    ex = REPO / "examples" / "voice_coil_stage"
    s["mechanism"] = (ex / "dp_flexure.toml").read_bytes()
    s["stage_example"] = (ex / "stage.toml").read_bytes()
    rec = St.recording_arrays()
    s["rec_csv"] = St.csv_bytes(rec)
    s["rec_h5"] = St.h5_bytes({k: rec[k] for k in ("u", "y", "r")}, {"fs": 1000.0})
    s["rec_mat"] = St.mat_bytes({"u": rec["u"], "y": rec["y"], "r": rec["r"], "fs": 1000.0})
    s["rec_mat73"] = St.mat_bytes({"u": rec["u"], "y": rec["y"], "fs": [1000.0]}, v73=True)
    s["model"] = _produce(runner, ["identify", "--data", "rec.csv", "--orders", "2/4", "--f-max", "400",
                                   "--out", "model.toml"], ["model.toml"], [("rec.csv", s["rec_csv"])])["model.toml"]
    it = St.iteration_arrays()
    s["iter_csv"] = St.csv_bytes(it)
    s["iter_h5"] = St.h5_bytes({"e": it["e"], "u": it["u"]}, {"fs_hz": 10000.0})
    s["iter_mat"] = St.mat_bytes({"t": it["t"], "e": it["e"], "u": it["u"]})
    s["iter_mat73"] = St.mat_bytes({"t": it["t"], "e": it["e"], "u": it["u"]}, v73=True)
    log = _produce(runner, ["ilc", "run", "--backend", "linear", "--iterations", "2", "--frequency-hz", "100",
                            "--amplitude-mm", "0.1", "--log", "run.h5"], ["run.h5", "run.h5.journal"])
    s["ilc_log"], s["ilc_journal"] = log["run.h5"], log["run.h5.journal"]
    log = _produce(runner, ["ilc", "run", "--iterations", "2", "--frequency-hz", "50", "--amplitude-mm", "0.1",
                            "--log", "twin.h5"], ["twin.h5", "twin.h5.journal"])
    s["ilc_log_twin"], s["ilc_journal_twin"] = log["twin.h5"], log["twin.h5.journal"]
    return s


def pytest_terminal_summary(terminalreporter, exitstatus, config):
    runs = [o for r in _RUNNERS for o in r.outcomes]
    if not runs:
        return
    tr = terminalreporter
    tr.section("nanopos fuzz summary")
    mode = f"long run, NANOPOS_FUZZ_SEED={S.SEED}" if S.LONG else "CI subset (derandomized)"
    by_test = collections.OrderedDict()
    for o in runs:
        by_test.setdefault(o.test, collections.Counter())[o.kind] += 1
    total = collections.Counter(o.kind for o in runs)
    secs = sum(o.seconds for o in runs)
    tr.write_line(f"{len(runs)} cases ({mode}): {total['OK']} OK, {total['CLEAN_ERROR']} clean errors, "
                  f"{total[DEFECT]} defects; {secs:.0f} s in the CLI")
    for test, c in by_test.items():
        tr.write_line(f"  {test:<24} {sum(c.values()):5d}  OK {c['OK']:4d}  CLEAN_ERROR {c['CLEAN_ERROR']:4d}  "
                      f"DEFECT {c[DEFECT]:3d}")
    slow = sorted(runs, key=lambda o: -o.seconds)[:3]
    tr.write_line("slowest: " + "; ".join(f"{o.seconds:.1f} s {o.case.command()[:90]}" for o in slow))
    defects = [o for o in runs if o.kind == DEFECT]
    if defects:
        tr.write_line(f"{len(defects)} DEFECT case(s), by verb:")
        for verb in sorted({o.case.verb for o in defects}):
            tr.write_line(f"== {verb}")
            for o in sorted((o for o in defects if o.case.verb == verb),
                            key=_severity):
                tr.write_line(o.summary())
    if S.REPORT:
        tr.write_line(f"defects appended to {S.REPORT}")


def _severity(o) -> int:
    from .harness import SEVERITY

    return SEVERITY.index(o.defect_kind) if o.defect_kind in SEVERITY else len(SEVERITY)
