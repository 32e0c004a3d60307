"""The file readers with damaged files: truncated, bit-flipped, spliced, value-swapped,
duplicated-key/column, empty, binary, deeply nested; FIFOs and folders where files are expected;
and every writer with a FIFO, a folder or an existing file at its output path."""

from __future__ import annotations

from hypothesis import strategies as st

from . import strategies as S
from .harness import DIR, FIFO, Case
from .settings import fuzz


@st.composite
def _consumer_case(draw, files: st.SearchStrategy, commands, companions=()) -> Case:
    """A damaged input (``files`` draws a PathArg) read by one of ``commands`` (argv templates
    with ``{f}`` for the file's name); ``companions``: other (valid) files the command needs."""
    f = draw(files)
    argv = draw(st.sampled_from(commands))
    argv = tuple(a.replace("{f}", f.path) for a in argv)
    return Case(argv, tuple({**dict(companions), **dict(f.files)}.items()), f.note)


SYSTEM_COMMANDS = (
    ("simulate", "--system", "{f}", "hold", "--duration", "0.6", "--no-log", "--json"),
    ("simulate", "--system", "{f}", "sine", "--frequency", "20", "--periods", "1", "--amplitude", "1e-4", "--no-log"),
    ("simulate", "--system", "{f}", "step", "--dwell", "0.1", "--steps", "1", "--size", "1e-5", "--log", "s.h5"),
    ("ilc", "analyze", "--system", "{f}", "--json"),
    ("ilc", "run", "--system", "{f}", "--backend", "linear", "--iterations", "2", "--frequency-hz", "50",
     "--amplitude-mm", "0.1", "--json"),
    ("identify", "--on-twin", "{f}", "--period-s", "0.2", "--periods", "1", "--f-min", "10", "--f-max", "400",
     "--json"),
    ("ilc", "config", "--template", "--out", "ilc.toml", "--system", "{f}"),
)


def test_system_files(runner, seeds):
    files = st.one_of(S.file_or_special(seeds["system_sa"], "system.toml"),
                      S.file_or_special(seeds["system_xy"], "xy.toml"),
                      S.file_or_special(seeds["stage_example"], "stage.toml"))
    fuzz(runner, _consumer_case(files, SYSTEM_COMMANDS, (("dp_flexure.toml", seeds["mechanism"]),)), "file system")


MECH_COMMANDS = (
    ("flexure", "modes", "{f}", "--json"),
    ("flexure", "zeros", "{f}"),
    ("flexure", "bode", "{f}", "--points", "20", "--json"),
    ("flexure", "nmp-check", "{f}", "--points", "3"),
    ("flexure", "montecarlo", "{f}", "--out", "mc.h5", "--samples", "2", "--grid", "1", "--workers", "0"),
    ("simulate", "--system", "stage.toml", "hold", "--duration", "0.6", "--no-log", "--json"),
)


def test_mechanism_files(runner, seeds):
    files = S.file_or_special(seeds["mechanism"], "dp_flexure.toml")
    fuzz(runner, _consumer_case(files, MECH_COMMANDS, (("stage.toml", seeds["stage_example"]),)), "file mechanism")


MODEL_COMMANDS = (
    ("identify", "show", "{f}"),
    ("identify", "show", "{f}", "--json"),
    ("identify", "excite", "e.csv", "--prior", "{f}", "--bound-um", "10", "--fs", "1000", "--period-s", "0.5",
     "--periods", "2", "--f-max", "100"),
)


def test_model_files(runner, seeds):
    fuzz(runner, _consumer_case(S.file_or_special(seeds["model"], "model.toml"), MODEL_COMMANDS), "file model")


def test_ilc_config_files(runner, seeds):
    files = S.file_or_special(seeds["ilc_cfg"], "ilc.toml")
    cmds = (("ilc", "update", "--log", "it.csv", "--config", "{f}", "--out", "next.csv"),
            ("ilc", "update", "--log", "run.h5", "--config", "{f}", "--out", "next.csv", "--json"))
    fuzz(runner, _consumer_case(files, cmds, (("it.csv", seeds["iter_csv"]), ("run.h5", seeds["ilc_log"]))),
         "file ilc-config")


def _recordings(seeds, names):
    """Damaged recordings: byte-level mutations of each format plus semantic CSV variants."""
    rec = S.recording_arrays()
    out = [S.file_or_special(seeds[k], n, text=n.endswith(".csv")) for k, n in names]
    csv_name = next(n for _, n in names if n.endswith(".csv"))
    out.append(S.csv_variants(rec if "rec" in csv_name else S.iteration_arrays())
               .map(lambda m: S.PathArg(csv_name, ((csv_name, m[0]),), f"{csv_name}: {m[1]}")))
    return st.one_of(*out)


def test_recording_files(runner, seeds):
    names = (("rec_csv", "rec.csv"), ("rec_h5", "rec.h5"), ("rec_mat", "rec.mat"), ("rec_mat73", "rec73.mat"))
    cmds = (("identify", "--data", "{f}", "--orders", "2/4", "--f-max", "400", "--json"),
            ("identify", "--data", "{f}", "--orders", "2/4", "--f-max", "400", "--fs", "1000", "--out", "m.toml"),
            ("identify", "--data", "{f}", "--orders", "2/4", "--reference", "r", "--f-max", "400", "--fs", "1000"))
    fuzz(runner, _consumer_case(_recordings(seeds, names), cmds), "file recording")


@st.composite
def _iteration_case(draw, seeds) -> Case:
    names = (("iter_csv", "it.csv"), ("iter_h5", "it.h5"), ("iter_mat", "it.mat"), ("iter_mat73", "it73.mat"),
             ("ilc_log", "run.h5"))
    f = draw(_recordings(seeds, names))
    if f.path == "run.h5" and draw(st.booleans()):   # a damaged log resumed
        argv = ("ilc", "run", "--backend", "linear", "--iterations", "3", "--frequency-hz", "100", "--amplitude-mm",
                "0.1", "--log", "run.h5", "--resume", "--json")
    else:
        argv = ("ilc", "update", "--log", f.path, "--config", "ilc.toml", "--out", "next.csv")
    return Case(argv, tuple({"ilc.toml": seeds["ilc_cfg"], **dict(f.files)}.items()), f.note)


def test_iteration_files(runner, seeds):
    fuzz(runner, _iteration_case(seeds), "file iteration")


RESUME = ("ilc", "run", "--backend", "linear", "--iterations", "3", "--frequency-hz", "100", "--amplitude-mm", "0.1",
          "--log", "run.h5", "--resume")
RESUME_VARIANTS = ((), ("--json",), ("--law", "three-buffer"), ("--amplitude-mm", "0.2"), ("--seed", "4"),
                   ("--iterations", "2"), ("--iterations", "1"), ("--backend", "other"), ("--q-cutoff-hz", "300"),
                   ("--force",), ("--plot", "run.h5"))


@st.composite
def _resume_case(draw, seeds) -> Case:
    """A damaged ILC log (torn tail, zeroed block, flipped bytes, splice, ...) and/or journal resumed,
    maybe with other options.  The journal beside the log: intact, damaged, or missing."""
    which = draw(st.sampled_from(("ilc_log", "ilc_log", "ilc_log_twin")))
    journal = seeds["ilc_journal" + ("_twin" if which == "ilc_log_twin" else "")]
    damage = draw(st.sampled_from(("log", "log", "journal", "both")))
    j_state = draw(st.sampled_from(("intact", "missing"))) if damage == "log" else "damaged"
    data, note = (draw(S.mutated(seeds[which], "run.h5", text=False)) if damage in ("log", "both")
                  else (seeds[which], "run.h5 intact"))
    files = {"run.h5": data}
    if j_state == "intact":
        files["run.h5.journal"] = journal
    elif j_state == "damaged":
        jdata, jnote = draw(S.mutated(journal, "run.h5.journal", text=False))
        files["run.h5.journal"] = jdata
        note += f"; {jnote}"
    if j_state != "damaged":
        note += f"; journal {j_state}"
    extra = draw(st.sampled_from(RESUME_VARIANTS))
    argv = RESUME + extra
    if which == "ilc_log_twin":   # the twin log was run on the twin at 50 Hz
        argv = tuple({"100": "50", "linear": "twin"}.get(a, a) for a in argv)
    argv = tuple(("linear" if which == "ilc_log_twin" else "twin") if a == "other" else a for a in argv)
    return Case(argv, tuple(files.items()), note + (" (twin log)" if which == "ilc_log_twin" else ""))


def test_ilc_log_resume(runner, seeds):
    fuzz(runner, _resume_case(seeds), "file ilc-log resume")


WRITERS = (
    ("init", "single-axis", "--out", "{f}.toml"),
    ("ilc", "config", "--template", "--out", "{f}.toml"),
    ("identify", "excite", "{f}.csv", "--fs", "1000", "--period-s", "0.5", "--periods", "2", "--f-max", "100"),
    ("identify", "--data", "rec.csv", "--orders", "2/4", "--f-max", "400", "--out", "{f}.toml"),
    ("identify", "--data", "rec.csv", "--orders", "2/4", "--f-max", "400", "--plot", "{f}.png"),
    ("flexure", "montecarlo", "mech1", "--out", "{f}.h5", "--samples", "2", "--grid", "1", "--workers", "0"),
    ("flexure", "modes", "mech1", "--plot", "{f}.svg"),
    ("design", "wire", "--plot", "{f}.pdf"),
    ("simulate", "single-axis", "step", "--dwell", "0.1", "--steps", "1", "--size", "1e-5", "--log", "{f}.h5"),
    ("simulate", "single-axis", "step", "--dwell", "0.1", "--steps", "1", "--size", "1e-5", "--no-log",
     "--plot", "{f}.png"),
    ("ilc", "run", "--backend", "linear", "--iterations", "2", "--frequency-hz", "100", "--amplitude-mm", "0.1",
     "--log", "{f}.h5"),
    ("ilc", "run", "--backend", "linear", "--iterations", "2", "--frequency-hz", "100", "--amplitude-mm", "0.1",
     "--plot", "{f}.png"),
    ("ilc", "update", "--log", "it.csv", "--config", "ilc.toml", "--out", "{f}.csv"),
)


@st.composite
def _writer_case(draw, seeds) -> Case:
    argv = draw(st.sampled_from(WRITERS))
    target = next(a for a in argv if "{f}" in a).replace("{f}", "out")
    what = draw(st.sampled_from(("fifo", "dir", "existing", "existing+force", "garbage+force", "missing-dir",
                                 "same-as-input")))
    files = {"rec.csv": seeds["rec_csv"], "it.csv": seeds["iter_csv"], "ilc.toml": seeds["ilc_cfg"]}
    extra = []
    if what == "fifo":
        files[target] = FIFO
    elif what == "dir":
        files[target] = DIR
    elif what.startswith(("existing", "garbage")):
        files[target] = b"previous contents\n" if what.startswith("existing") else bytes(range(256))
        if what.endswith("+force"):
            extra = ["--force"]
    elif what == "missing-dir":
        target = "missing_dir/" + target
    elif what == "same-as-input":
        target = next((n for n in ("rec.csv", "it.csv", "ilc.toml") if n in argv), target)
    argv = tuple(target if "{f}" in a else a for a in argv) + tuple(extra)
    return Case(argv, tuple(files.items()), f"output {target}: {what}")


def test_output_paths(runner, seeds):
    fuzz(runner, _writer_case(seeds), "file outputs")
