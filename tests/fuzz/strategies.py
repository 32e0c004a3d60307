"""Hypothesis strategies: bad numbers for every verb's options, and bad input files.

Option values come from three pools: the *bad* numbers of issue 16 (zero, -1, NaN, +-inf,
+-1e308, 20-digit integers, tiny positives), *typical* valid values of the option, and, for
options that do not drive the run time, any float/int hypothesis draws.  Options that set how
long a run takes (durations, periods, iterations, sample counts, mesh, grid) only draw typical
(cheap) and bad values, so that every case stays well under a few seconds unless nanopos
fails to refuse a bad one -- which then shows up as a hang.

Files: :func:`mutated` turns a valid seed (written by nanopos itself: ``init``, ``ilc config
--template``, ``identify --out``, an ILC log) into truncated, bit-flipped, spliced, garbage,
empty, deeply nested, duplicated-key or value-swapped variants; :func:`file_or_special` also
puts a FIFO or a folder where the file is expected.
"""

from __future__ import annotations

import dataclasses
import io
import re
from typing import Callable

import numpy as np
from hypothesis import strategies as st

from .harness import DIR, FIFO, Case

# ============================================================================ numbers
BAD_FLOATS = ("0", "-1", "nan", "inf", "-inf", "1e308", "-1e308", "99999999999999999999", "1e-300", "5e-324")
BAD_INTS = ("0", "-1", "99999999999999999999", "-99999999999999999999", "1e308", "nan", "2.5")
NONFINITE = frozenset({"nan", "inf", "-inf", "+inf", "infinity", "-infinity", "-nan"})
BAD_NAMES = ("", "bogus", " ", "x" * 300, "../etc", "nan")


def _float_text(x: float) -> str:
    return repr(float(x))


def float_values(typical=(), cost: bool = False) -> st.SearchStrategy[str]:
    pools = [st.sampled_from(BAD_FLOATS)]
    if typical:   # twice: half the draws stay valid, so later options and the run itself get exercised
        pools[:0] = [st.sampled_from(tuple(typical))] * 2
    if not cost:
        pools.append(st.floats(allow_nan=True, allow_infinity=True).map(_float_text))
    return st.one_of(*pools)


def int_values(typical=(), cost: bool = False) -> st.SearchStrategy[str]:
    pools = [st.sampled_from(BAD_INTS)]
    if typical:
        pools[:0] = [st.sampled_from(tuple(typical))] * 2
    if not cost:
        pools.append(st.integers(-(10**6), 10**6).map(str))
    return st.one_of(*pools)


def choice_values(valid, bad=("bogus", "")) -> st.SearchStrategy[str]:
    """A valid choice three times in four, else a bad one (a bad choice ends the case early)."""
    v = st.sampled_from(tuple(valid))
    return st.one_of(v, v, v, st.sampled_from(tuple(bad)))


# ============================================================================ options
@dataclasses.dataclass(frozen=True)
class Opt:
    """One option: ``kind`` float | int | choice | flag | text | assign | out | in; ``values`` draws its text.

    ``out``/``in`` options draw a :class:`PathArg` (a path plus the files to create).
    ``repeat``: the option may be given several times (``--set``, ``--mass-dev``, ``--y-op``).
    """

    name: str
    kind: str
    values: st.SearchStrategy | None = None
    repeat: bool = False


@dataclasses.dataclass(frozen=True)
class PathArg:
    path: str
    files: tuple = ()
    note: str = ""


def F(name, typical=(), cost=False, repeat=False) -> Opt:
    return Opt(name, "float", float_values(typical, cost), repeat)


def I(name, typical=(), cost=False) -> Opt:  # noqa: E743 - short spec helpers
    return Opt(name, "int", int_values(typical, cost))


def C(name, valid, bad=("bogus", "")) -> Opt:
    return Opt(name, "choice", choice_values(valid, bad))


def B(name) -> Opt:
    return Opt(name, "flag")


def T(name, values, repeat=False) -> Opt:
    return Opt(name, "text", st.sampled_from(tuple(values)) if not isinstance(values, st.SearchStrategy)
               else values, repeat)


def assignments(keys, typical_values) -> st.SearchStrategy[str]:
    """``KEY=VALUE`` texts: known and unknown keys, bad and typical values, malformed items."""
    keys = tuple(keys) + ("bogus", "")
    vals = st.one_of(st.sampled_from(tuple(typical_values)), st.sampled_from(BAD_FLOATS + ("abc", "")))
    good = st.builds(lambda k, v: f"{k}={v}", st.sampled_from(keys), vals)
    return st.one_of(good, st.sampled_from(("novalue", "=1", "a==1", "k=1=2")))


PLOT_EXTS = (".png", ".pdf", ".svg")


def out_path(stem: str, ext: str, other_exts=(".txt", "", ".TOML")) -> st.SearchStrategy[PathArg]:
    """An output path: fresh, in a missing folder, a wrong extension, an existing file (valid bytes
    or garbage), a folder, a FIFO."""
    name = stem + ext
    return st.one_of(
        st.just(PathArg(name)),
        st.just(PathArg(name)),
        st.just(PathArg(f"missing_dir/{name}")),
        st.sampled_from(other_exts).map(lambda e: PathArg(stem + e)),
        st.just(PathArg(name, ((name, b"previous contents\n"),), "output exists")),
        st.just(PathArg(name, ((name, DIR),), "output is a folder")),
        st.just(PathArg(name, ((name, FIFO),), "output is a FIFO")),
    )


def plot_path() -> st.SearchStrategy[PathArg]:
    return st.one_of(st.sampled_from(PLOT_EXTS).map(lambda e: PathArg("fig" + e)),
                     out_path("fig", ".png", (".xyz", "", ".h5")))


@dataclasses.dataclass(frozen=True)
class Verb:
    """A verb: ``words`` (e.g. design mma), ``base`` cheap defaults (overridable), ``opts`` to fuzz."""

    words: tuple[str, ...]
    opts: tuple[Opt, ...]
    base: tuple[tuple[str, str | None], ...] = ()
    positional: st.SearchStrategy | None = None     # draws a tuple of positional words (or PathArg)
    prefix: tuple[str, ...] = ()                    # group options before the verb (simulate --system)
    max_opts: int = 4
    files: tuple = ()                               # files every case needs


@st.composite
def verb_case(draw, verb: Verb, extra_files: tuple = (), note: str = "") -> Case:
    """One invocation of ``verb`` with up to ``verb.max_opts`` fuzzed options over its cheap base."""
    files = dict(verb.files)
    files.update(dict(extra_files))
    notes = [note] if note else []
    nonfinite = []
    args: dict[str, list] = {k: [v] for k, v in verb.base}
    chosen = draw(st.lists(st.sampled_from(verb.opts), max_size=verb.max_opts, unique_by=lambda o: o.name))
    for o in chosen:
        if o.kind == "flag":
            args[o.name] = [None]
            continue
        n = draw(st.integers(1, 2)) if o.repeat else 1
        vals = []
        for _ in range(n):
            v = draw(o.values)
            if isinstance(v, PathArg):
                files.update(dict(v.files))
                if v.note:
                    notes.append(f"{o.name}: {v.note}")
                v = v.path
            if o.kind == "float" and v.strip().lower() in NONFINITE:
                nonfinite.append(f"{o.name} {v}")
            vals.append(v)
        args[o.name] = vals
    pos = draw(verb.positional) if verb.positional is not None else ()
    pos_words = []
    for p in pos:
        if isinstance(p, PathArg):
            files.update(dict(p.files))
            if p.note:
                notes.append(p.note)
            p = p.path
        pos_words.append(p)
    argv = list(verb.prefix) + list(verb.words) + pos_words
    for name, vals in args.items():
        for v in vals:
            argv += [name] if v is None else [name, v]
    return Case(tuple(argv), tuple(files.items()), "; ".join(notes), tuple(nonfinite))


# ============================================================================ the verbs
LEN = ("5e-3", "1e-2", "2e-3")
JSON = B("--json")


def design_verbs() -> dict[str, Verb]:
    geo = dict(magnet_radius=("12.7e-3", "10e-3"), magnet_length=("25.4e-3", "30e-3"),
               coil_thickness=("15e-3", "10e-3"), coil_length=("26e-3", "20e-3"),
               coil_separation=("10e-3", "8e-3"), back_iron_thickness=("7.6e-3", "5e-3"),
               back_iron_length=("65e-3", "70e-3"))
    mma = Verb(("design", "mma"), tuple(F("--" + k.replace("_", "-"), v, cost=True) for k, v in geo.items()) + (
        F("--iron-mu-r", ("1000", "4000")), F("--wire-diameter", ("0.455e-3", "0.3e-3")), F("--fill", ("0.63", "0.5")),
        F("--stroke", ("5e-3", "3e-3")), F("--power", ("20", "10")), F("--voltage", ("25", "12")),
        C("--mesh", ("coarse",), ("bogus", "", "COARSE")), B("--radial"), C("--radial-engine", ("fe",), ("bogus", "")),
        JSON, Opt("--plot", "out", plot_path()), B("--force")), base=(("--mesh", "coarse"),), max_opts=3)
    proportions = Verb(("design", "proportions"), (
        F("--stroke", LEN), F("--coil-separation", ("10e-3", "5e-3")), F("--magnet-length", ("25.4e-3", "30e-3")),
        F("--max-outer-radius", ("36.8e-3", "0", "50e-3")), C("--engine", ("lumped",), ("bogus", "", "FE")),
        JSON, Opt("--plot", "out", plot_path()), B("--force")))
    tradeoff = Verb(("design", "tradeoff"), (
        F("--beta", ("14", "7")), F("--actuator-mass", ("0.106", "0.05")), F("--stage-mass", ("0.042", "0.1")),
        F("--power", ("20", "5")), F("--stroke", LEN), F("--scan-frequency", ("10", "2")),
        F("--natural-frequency", ("50", "20")), F("--driver-rating", ("20", "10")), JSON,
        Opt("--plot", "out", plot_path()), B("--force")))
    wire = Verb(("design", "wire"), (
        F("--power", ("20", "5")), F("--voltage-limit", ("25", "12")), I("--gauge-min", ("18", "20")),
        I("--gauge-max", ("32", "30")), F("--fill", ("0.63", "0.4")), JSON, Opt("--plot", "out", plot_path()),
        B("--force")))
    bearing = Verb(("design", "bearing"), (
        F("--thickness", ("0.75e-3", "1e-3")), F("--width", ("25.4e-3", "20e-3")), F("--length", ("80e-3", "60e-3")),
        F("--spacing", ("40e-3", "30e-3")), F("--stroke", LEN), F("--stage-mass", ("0.042", "0.1")),
        F("--moving-mass", ("0.106", "0")), F("--negative-stiffness", ("1.3e3", "0")), JSON))
    thermal = Verb(("design", "thermal"), (
        B("--no-tms"), B("--tms"), F("--power", ("20", "5")), F("--hours", ("1", "4", "0.5"), cost=True),
        C("--design-target", ("bobbin", "coil", "housing", "magnet", "frame", "stage"), ("ice", "", "bogus")),
        JSON, Opt("--plot", "out", plot_path()), B("--force")), base=(("--hours", "1"),))
    return {"mma": mma, "proportions": proportions, "tradeoff": tradeoff, "wire": wire, "bearing": bearing,
            "thermal": thermal}


MECHS = ("mech1", "mech2", "xy")
MASS_DEV = assignments(("1", "2", "3", "stage"), ("10", "-10", "-100", "-99.9", "50"))
STIFF_DEV = assignments(("A1", "A2", "B1", "D1", "Z"), ("2", "-2", "-100", "100"))
BANDS = ("100,200", "0,1000", "150,160", "200,100", "0,0", "nan,1", "1,inf", "-1,5", "a,b", "100", "",
         "1e308,1e309", "100,200,300")
IN_NAMES = ("P", "Fx", "Fy", "bogus", "")
OUT_NAMES = ("X1", "Y", "X", "bogus", "")


def mechanism_arg(extra=()) -> st.SearchStrategy[tuple]:
    return st.one_of(st.sampled_from(MECHS).map(lambda m: (m,)),
                     st.sampled_from(("mech3", "", "missing.toml", "mech1.txt") + tuple(extra)).map(lambda m: (m,)))


def flexure_verbs() -> dict[str, Verb]:
    common = (F("--y-op", ("5e-3", "0", "-5e-3", "1e-3")), T("--mass-dev", MASS_DEV, repeat=True),
              T("--stiffness-dev", STIFF_DEV, repeat=True), F("--thickness", ("0.75e-3", "1e-3", "0.5e-3")),
              C("--model", ("simplified", "full"), ("bogus", "")))
    io_names = (T("--input", IN_NAMES), T("--output", OUT_NAMES))
    modes = Verb(("flexure", "modes"), common + (B("--no-geometric"), Opt("--plot", "out", plot_path()),
                                                  B("--force"), JSON), positional=mechanism_arg())
    zeros = Verb(("flexure", "zeros"), common + io_names + (T("--band", BANDS), B("--no-geometric"), JSON),
                 positional=mechanism_arg())
    bode = Verb(("flexure", "bode"), (F("--y-op", ("5e-3", "0", "-2e-3"), repeat=True),) + common[1:] + io_names + (
        F("--fmin", ("5", "1", "50")), F("--fmax", ("300", "1000", "100")), I("--points", ("20", "50", "200"), cost=True),
        F("--zeta", ("1e-3", "0", "0.5")), Opt("--plot", "out", plot_path()), B("--force"), JSON),
        base=(("--points", "50"),), positional=mechanism_arg())
    nmp = Verb(("flexure", "nmp-check"), common[1:] + io_names + (
        F("--y-max", ("5e-3", "1e-3")), I("--points", ("3", "5", "11"), cost=True), T("--band", BANDS), JSON),
        base=(("--points", "5"),), positional=mechanism_arg())
    mc = Verb(("flexure", "montecarlo"), (
        Opt("--out", "out", out_path("mc", ".h5", (".txt", "", ".hdf5"))), I("--samples", ("2", "5", "10"), cost=True),
        I("--grid", ("1", "2", "3"), cost=True), F("--range", ("5e-3", "1e-3", "0.01")),
        F("--mass-tol", ("5", "0", "50")), F("--stiffness-tol", ("2", "0", "20")), T("--mass-dev", MASS_DEV, repeat=True),
        T("--band", BANDS), I("--seed", ("0", "1", "12345")), Opt("--workers", "int", st.sampled_from(("0", "-1", "65",
        "99999999999999999999", "nan"))), C("--model", ("simplified", "full"), ("bogus",)),
        I("--chunk", ("1", "7", "500")), B("--force"), JSON),
        base=(("--out", "mc.h5"), ("--samples", "3"), ("--grid", "2"), ("--workers", "0")),
        positional=mechanism_arg())
    return {"modes": modes, "zeros": zeros, "bode": bode, "nmp-check": nmp, "montecarlo": mc}


ORDERS = ("2/4", "1/2", "0/2", "2/5", "4/2", "x", "-1/2", "2/0", "99999999999999999999/99999999999999999999",
          "2/4/6", "", "3/3")
DELAYS = ("estimate", "0", "100", "-1", "nan", "inf", "1e308", "abc", "ESTIMATE")


def identify_common() -> tuple[Opt, ...]:
    return (F("--f-min", ("1", "10", "5")), F("--f-max", ("400", "200", "100")), I("--per-decade", ("0", "10", "50")),
            T("--orders", ORDERS), F("--nmp-pair", ("7500", "1000")), T("--delay-us", DELAYS),
            C("--method", ("sk", "aaa", "best"), ("bogus",)),
            C("--weights", ("auto", "relative", "uniform", "variance", "coherence"), ("bogus",)),
            T("--name", ("fit", "plant", "bad name", "", "1x")), Opt("--out", "out", out_path("model", ".toml")),
            Opt("--frf-out", "out", out_path("frf", ".csv", (".txt", "", ".toml"))),
            Opt("--plot", "out", plot_path()), B("--force"), JSON)


def identify_twin_verb(systems: st.SearchStrategy | None = None) -> Verb:
    systems = system_values() if systems is None else systems
    return Verb(("identify",), identify_common() + (
        F("--bound-um", ("10", "5", "1")), F("--u-max", ("1", "2", "0.5")), C("--sweep", ("log", "linear"), ("bogus",)),
        F("--period-s", ("0.2", "0.1"), cost=True), I("--periods", ("1", "2"), cost=True), I("--seed", ("0", "7")),
        B("--closed-loop"), Opt("--on-twin", "in", systems)),
        base=(("--on-twin", "single-axis"), ("--period-s", "0.2"), ("--periods", "1"), ("--f-min", "10"),
              ("--f-max", "400")))


def identify_data_verb(data_name: str) -> Verb:
    return Verb(("identify",), identify_common() + (
        T("--input", ("u", "y", "t", "bogus", "")), T("--output", ("y", "u", "bogus")), T("--reference", ("r", "u", "bogus")),
        F("--fs", ("1000", "2000", "500")), F("--output-scale", ("1", "1e-6", "-1", "1e6")),
        C("--estimator", ("auto", "h1", "h2", "periodic", "three-point"), ("bogus",)),
        I("--period-samples", ("256", "512", "100"), cost=True), I("--skip-periods", ("0", "1", "2")),
        I("--nperseg", ("256", "512", "8"), cost=True)),
        base=(("--data", data_name), ("--orders", "2/4"), ("--f-max", "400")))


def excite_verb() -> Verb:
    return Verb(("identify", "excite"), (
        C("--kind", ("chirp", "multisine"), ("bogus", "")), F("--f-min", ("1", "10")), F("--f-max", ("100", "400")),
        F("--fs", ("1000", "2000"), cost=True), F("--period-s", ("0.5", "1"), cost=True), I("--periods", ("1", "2"), cost=True),
        C("--sweep", ("log", "linear"), ("bogus",)), F("--bound-um", ("10", "1")),
        T("--prior", ("single-axis", "xy", "bogus", "missing.toml", "")), F("--u-max", ("1", "0.5", "10", "11")),
        B("--force")), base=(("--fs", "1000"), ("--period-s", "0.5"), ("--periods", "2"), ("--f-max", "100")),
        positional=out_path("exc", ".csv", (".txt", "", ".CSV")).map(lambda p: (p,)))


SIM_EXPERIMENT_BASE = {
    "hold": (("--duration", "0.6"),),
    "step": (("--dwell", "0.1"), ("--steps", "1"), ("--size", "1e-5")),
    "sine": (("--frequency", "20"), ("--periods", "1"), ("--amplitude", "1e-4")),
    "triangle": (("--frequency", "20"), ("--periods", "1"), ("--amplitude", "1e-4")),
    "circle": (("--frequency", "20"), ("--periods", "1"), ("--diameter", "1e-4")),
    "chirp": (("--duration", "0.2"), ("--amplitude", "0.5")),
}


def sim_opts(twin: str) -> tuple[Opt, ...]:
    opts = [F("--amplitude", ("1e-4", "1e-5", "0.5")), F("--frequency", ("10", "20", "50"), cost=True),
            I("--periods", ("1", "2"), cost=True), F("--duration", ("0.6", "0.3"), cost=True),
            F("--size", ("1e-5", "2e-3", "20e-9")), I("--steps", ("1", "2"), cost=True), F("--dwell", ("0.1", "0.2"), cost=True),
            I("--seed", ("0", "3")), B("--no-noise"), C("--on-limit", ("raise", "warn", "ignore"), ("bogus",)),
            Opt("--log", "out", out_path("run", ".h5", (".txt", "", ".H5"))), B("--no-log"), B("--force"), JSON,
            Opt("--plot", "out", plot_path())]
    if twin in ("single-axis", "xy"):
        opts += [C("--fidelity", ("full", "linear"), ("bogus",)), B("--delay")]
    if twin == "single-axis":
        opts += [B("--feedforward"), B("--eddy"), C("--mma", ("parametric", "thesis"), ("bogus",)),
                 C("--thd", ("appendix_b", "ch3"), ("bogus",))]
    if twin == "xy":
        opts += [F("--diameter", ("1e-4", "5e-4")), F("--coupling", ("0.01", "0", "-0.01"))]
    if twin == "system":
        opts += [F("--diameter", ("1e-4", "5e-4")), C("--plant", ("auto", "physics", "identified"), ("bogus",))]
    return tuple(opts)


SET_KEYS_SA = ("loop.rate", "electronics.dac_range", "electronics.amplifier_gain", "limits.power", "limits.voltage",
               "limits.stroke", "axis.x.flexure.stiffness", "axis.x.flexure.mass", "axis.x.flexure.damping_ratio",
               "axis.x.actuator.force_constant", "axis.x.actuator.resistance", "axis.x.actuator.inductance",
               "axis.z.flexure.mass", "loop.delay_samples")
SET_VALUES = ("4e3", "1e4", "0.05", "10", "0.5")


def simulate_verb(twin: str, experiment: st.SearchStrategy) -> st.SearchStrategy[Case]:
    """`simulate single-axis|xy EXP` (twin names the thesis stage) with cheap per-experiment defaults."""
    @st.composite
    def build(draw):
        exp = draw(experiment)
        base = SIM_EXPERIMENT_BASE.get(exp, ()) + (("--no-log", None),)
        v = Verb(("simulate", twin), sim_opts(twin), base=base, positional=st.just((exp,)), max_opts=3)
        case = draw(verb_case(v))
        # --set on the group (before the verb): what-ifs on the thesis stage
        sets = draw(st.lists(assignments(SET_KEYS_SA, SET_VALUES), max_size=1))
        if sets:
            pre = sum((["--set", s] for s in sets), [])
            case = dataclasses.replace(case, argv=("simulate", *pre) + case.argv[1:])
        return case
    return build()


def simulate_system_case(system_files: st.SearchStrategy, experiment: st.SearchStrategy) -> st.SearchStrategy[Case]:
    """`simulate --system FILE [--set K=V] EXP ...` with the system file drawn from ``system_files``."""
    @st.composite
    def build(draw):
        sysarg = draw(system_files)
        exp = draw(experiment)
        base = SIM_EXPERIMENT_BASE.get(exp, ()) + (("--no-log", None),)
        v = Verb((exp,), sim_opts("system"), base=base, max_opts=3)
        case = draw(verb_case(v, extra_files=sysarg.files, note=sysarg.note))
        sets = draw(st.lists(assignments(SET_KEYS_SA, SET_VALUES), max_size=1))
        pre = ["simulate", "--system", sysarg.path] + sum((["--set", s] for s in sets), [])
        return dataclasses.replace(case, argv=tuple(pre) + case.argv)
    return build()


LEARN = ("phase-lead", "zpetc", "zmetc", "nmp-ignore", "shaped")


def system_values(files: dict[str, bytes] | None = None) -> st.SearchStrategy[PathArg]:
    """A --system value: a bundled name, a bad name, or a system file (``files``: name -> bytes)."""
    names = st.sampled_from(("single-axis", "xy", "single_axis", "bogus", "", "missing.toml")).map(PathArg)
    if not files:
        return names
    return st.one_of(names, st.sampled_from(sorted(files)).map(lambda n: PathArg(n, ((n, files[n]),))))


def ilc_analyze_verb(systems: st.SearchStrategy | None = None) -> Verb:
    return Verb(("ilc", "analyze"), (
        Opt("--system", "in", system_values() if systems is None else systems), T("--set", assignments(SET_KEYS_SA, SET_VALUES), repeat=True),
        C("--learning", LEARN, ("bogus", "")), F("--gain", ("0.5", "1", "0.1")), I("--lead", ("6", "0", "20")),
        I("--q-order", ("7", "2", "1"), cost=True), F("--q-cutoff-hz", ("400", "0", "200", "4999")),
        F("--loop-gain-factor", ("1", "0.631", "2")), B("--robustness"), Opt("--plot", "out", plot_path()),
        B("--force"), JSON))


def ilc_run_verb(systems: st.SearchStrategy | None = None) -> Verb:
    return Verb(("ilc", "run"), (
        Opt("--system", "in", system_values() if systems is None else systems), T("--set", assignments(SET_KEYS_SA, SET_VALUES), repeat=True),
        C("--backend", ("twin", "linear"), ("bogus", "")), C("--waveform", ("sine", "triangle", "circle"), ("bogus",)),
        F("--amplitude-mm", ("0.1", "0.05", "0.2")), F("--frequency-hz", ("50", "100"), cost=True),
        F("--diameter-mm", ("0.2", "0.1")), I("--iterations", ("1", "2", "3"), cost=True),
        C("--law", ("classical", "three-buffer", "norm-optimal", "ccilc"), ("bogus",)),
        C("--learning", LEARN, ("bogus",)), F("--gain", ("0.5", "1", "0.1")), I("--lead", ("6", "0", "20")),
        I("--q-order", ("7", "2"), cost=True), F("--q-cutoff-hz", ("0", "400", "200")),
        F("--loop-gain-factor", ("1", "0.631")), I("--seed", ("0", "5")),
        Opt("--log", "out", out_path("ilc", ".h5", (".txt", "", ".hdf5"))), B("--resume"), B("--force"),
        F("--input-limit-mm", ("0", "1", "0.01")), I("--diverge-after", ("3", "0", "1")),
        Opt("--plot", "out", plot_path()), JSON),
        base=(("--backend", "linear"), ("--iterations", "2"), ("--frequency-hz", "50"), ("--amplitude-mm", "0.1")))


def ilc_config_verb(systems: st.SearchStrategy | None = None) -> Verb:
    return Verb(("ilc", "config"), (
        B("--template"), Opt("--out", "out", out_path("ilc", ".toml")), Opt("--system", "in", system_values() if systems is None else systems),
        F("--frequency-hz", ("2", "100", "50")), B("--force")), base=(("--template", None), ("--out", "ilc.toml")))


def init_verb() -> Verb:
    return Verb(("init",), (Opt("--out", "out", out_path("system", ".toml")), B("--force")),
                base=(("--out", "system.toml"),),
                positional=st.sampled_from(("single-axis", "xy", "single_axis", "bogus", "", "XY")).map(lambda t: (t,)))


# ============================================================================ files
def _flip(data: bytes, rng: np.random.Generator, n: int) -> bytes:
    b = bytearray(data)
    for _ in range(n):
        if b:
            i = int(rng.integers(len(b)))
            b[i] ^= int(rng.integers(1, 256))
    return bytes(b)


_NUMBER = re.compile(rb"(?<![\w.\"])[-+]?\d+(?:\.\d+)?(?:[eE][-+]?\d+)?(?![\w.])")
BAD_TOML_VALUES = (b"nan", b"inf", b"-inf", b"0", b"-1", b"1e308", b"-1e308", b"99999999999999999999", b"1e-300",
                   b'"text"', b"[]", b"[1.0, 2.0]", b"{}", b"true", b'""', b"0.0")


def _swap_value(data: bytes, rng: np.random.Generator) -> bytes:
    """Replace one number (or, failing that, one value after '=') by a bad one."""
    hits = list(_NUMBER.finditer(data))
    new = BAD_TOML_VALUES[int(rng.integers(len(BAD_TOML_VALUES)))]
    if hits:
        m = hits[int(rng.integers(len(hits)))]
        return data[:m.start()] + new + data[m.end():]
    return data


def _dup_line(data: bytes, rng: np.random.Generator) -> bytes:
    lines = data.splitlines(keepends=True)
    if not lines:
        return data
    i = int(rng.integers(len(lines)))
    return b"".join(lines[:i + 1] + [lines[i]] + lines[i + 1:])


def _drop_line(data: bytes, rng: np.random.Generator) -> bytes:
    lines = data.splitlines(keepends=True)
    if not lines:
        return data
    i = int(rng.integers(len(lines)))
    return b"".join(lines[:i] + lines[i + 1:])


def _splice(data: bytes, rng: np.random.Generator) -> bytes:
    if len(data) < 4:
        return data
    i, j = sorted(int(x) for x in rng.integers(0, len(data), 2))
    return data[:i] + data[j:] if rng.random() < 0.5 else data[:j] + data[i:j] + data[j:]


def _ascii(data: bytes, rng: np.random.Generator, n: int) -> bytes:
    """Overwrite ``n`` random bytes with printable ASCII (the file stays UTF-8 text)."""
    b = bytearray(data)
    pool = b"0123456789.-+eE=[]{}\"',# \nabcxyz"
    for _ in range(n):
        if b:
            b[int(rng.integers(len(b)))] = pool[int(rng.integers(len(pool)))]
    return bytes(b)


def _zero(data: bytes, rng: np.random.Generator) -> bytes:
    """A run of zero bytes (a stale or never-written block)."""
    if not data:
        return data
    i = int(rng.integers(len(data)))
    n = int(rng.integers(1, 4097))
    return data[:i] + bytes(min(n, len(data) - i)) + data[i + n:]


#: byte-level mutations (name -> function); value swaps listed thrice and ASCII edits twice in
#: :data:`MUTATION_DRAWS`: they keep the file parseable more often and reach the schema checks
MUTATIONS: dict[str, Callable[[bytes, np.random.Generator], bytes]] = {
    "truncated": lambda d, r: d[: int(r.integers(0, max(1, len(d))))],
    "bytes flipped": lambda d, r: _flip(d, r, int(r.integers(1, 8))),
    "ascii edited": lambda d, r: _ascii(d, r, int(r.integers(1, 6))),
    "zeroed": lambda d, r: _zero(d, r),
    "tail zeroed": lambda d, r: d[: len(d) - len(d) // 8] + bytes(len(d) // 8),
    "value swapped": _swap_value,
    "line duplicated": _dup_line,
    "line dropped": _drop_line,
    "spliced": _splice,
}


MUTATION_DRAWS = ("value swapped",) * 3 + ("ascii edited",) * 2 + (
    "truncated", "bytes flipped", "line duplicated", "line dropped", "spliced")
BINARY_MUTATION_DRAWS = ("bytes flipped", "bytes flipped", "truncated", "spliced", "ascii edited", "zeroed",
                         "tail zeroed")


def nested_toml(depth: int, style: str) -> bytes:
    if style == "array":
        return b"x = " + b"[" * depth + b"]" * depth + b"\n"
    if style == "inline":
        return b"x = " + b"{a = " * depth + b"1" + b"}" * depth + b"\n"
    return b"[" + b".".join([b"a"] * depth) + b"]\nv = 1\n"


@st.composite
def mutated(draw, seed: bytes, name: str, text: bool = True) -> tuple[bytes, str]:
    """A damaged copy of ``seed``: ``(bytes, description)``."""
    kind = draw(st.sampled_from(("mutate", "mutate", "mutate", "mutate", "garbage", "empty", "nested", "binary-head")
                                if text else ("mutate", "mutate", "garbage", "empty", "binary-head")))
    if kind == "garbage":
        data = draw(st.binary(min_size=1, max_size=2048))
        return data, f"{name}: {len(data)} bytes of binary garbage"
    if kind == "empty":
        return b"", f"{name}: empty"
    if kind == "nested":
        depth = draw(st.sampled_from((17, 100, 1000, 5000)))
        style = draw(st.sampled_from(("array", "inline", "table")))
        return seed + b"\n" + nested_toml(depth, style), f"{name}: valid file plus a {style} nested {depth} deep"
    if kind == "binary-head":
        return b"\x00\xff\xfe" + seed, f"{name}: valid file behind 3 binary bytes"
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    pool = MUTATION_DRAWS if text else BINARY_MUTATION_DRAWS
    steps = draw(st.lists(st.sampled_from(pool), min_size=1, max_size=3))
    data = seed
    for s in steps:
        data = MUTATIONS[s](data, rng)
    return data, f"{name}: {' + '.join(steps)} ({len(data)} of {len(seed)} bytes)"


def file_or_special(seed: bytes, name: str, text: bool = True) -> st.SearchStrategy[PathArg]:
    """``name`` holding a damaged ``seed``, or a FIFO / folder / missing file there."""
    return st.one_of(
        mutated(seed, name, text).map(lambda m: PathArg(name, ((name, m[0]),), m[1])),
        mutated(seed, name, text).map(lambda m: PathArg(name, ((name, m[0]),), m[1])),
        mutated(seed, name, text).map(lambda m: PathArg(name, ((name, m[0]),), m[1])),
        st.just(PathArg(name, ((name, FIFO),), f"{name} is a FIFO")),
        st.just(PathArg(name, ((name, DIR),), f"{name} is a folder")),
        st.just(PathArg(name, (), f"{name} does not exist")),
    )


# -- recordings (identify --data) and recorded iterations (ilc update --log), built with numpy
def recording_arrays(n: int = 4096, fs: float = 1000.0, seed: int = 0) -> dict[str, np.ndarray]:
    """u (white noise, V), y (a 50 Hz, zeta 0.05 resonance, 1 um/V, in m), r, t: an identification record."""
    from scipy import signal

    rng = np.random.default_rng(seed)
    u = rng.normal(size=n)
    wn = 2 * np.pi * 50.0
    b, a = signal.bilinear([wn ** 2], [1.0, 2 * 0.05 * wn, wn ** 2], fs)
    y = signal.lfilter(b, a, u) * 1e-6
    return {"t": np.arange(n) / fs, "u": u, "y": y, "r": u + 0.1 * y / 1e-6}


def iteration_arrays(n: int = 100, fs: float = 10_000.0) -> dict[str, np.ndarray]:
    """One recorded ILC iteration matching ``ilc config --template --frequency-hz 100`` (100 samples, 10 kHz)."""
    k = np.arange(n)
    return {"t": k / fs, "e": 1e-6 * np.sin(2 * np.pi * k / n), "u": 1e-7 * np.cos(2 * np.pi * k / n)}


def csv_bytes(cols, comment: str = "") -> bytes:
    """CSV text of ``cols`` (a dict, or a list of (name, array) pairs: names may repeat)."""
    pairs = list(cols.items()) if isinstance(cols, dict) else list(cols)
    buf = io.StringIO()
    if comment:
        buf.write(comment)
    buf.write(",".join(n for n, _ in pairs) + "\n")
    if pairs and len(pairs[0][1]):
        np.savetxt(buf, np.column_stack([v for _, v in pairs]), delimiter=",", fmt="%.10g")
    return buf.getvalue().encode()


def h5_bytes(cols: dict[str, np.ndarray], attrs: dict | None = None, userblock: bytes | None = None) -> bytes:
    import h5py

    buf = io.BytesIO()
    kw = {"userblock_size": 512} if userblock else {}
    with h5py.File(buf, "w", **kw) as f:
        for k, v in cols.items():
            d = f.create_dataset(k, data=np.atleast_2d(np.asarray(v)).T if userblock else np.asarray(v))
            if userblock:
                d.attrs["MATLAB_class"] = np.bytes_("double")
        for k, v in (attrs or {}).items():
            f.attrs[k] = v
    data = buf.getvalue()
    if userblock:
        data = userblock.ljust(512, b"\x00") + data[512:]
    return data


MAT73_HEAD = (b"MATLAB 7.3 MAT-file, Platform: GLNXA64, Created on: Mon Jan  1 00:00:00 2024 HDF5 schema 1.00 ."
              .ljust(116, b" ") + b"\x00" * 8 + b"\x00\x02" + b"IM")


def mat_bytes(cols: dict, v73: bool = False) -> bytes:
    if v73:
        return h5_bytes(cols, userblock=MAT73_HEAD)
    from scipy import io as sio

    buf = io.BytesIO()
    sio.savemat(buf, cols)
    return buf.getvalue()


def csv_variants(cols: dict[str, np.ndarray]) -> st.SearchStrategy[tuple[bytes, str]]:
    """Semantically bad CSV recordings (parseable text, wrong content)."""
    names = list(cols)

    def dup_col(c):
        other = cols[names[(names.index(c) + 1) % len(names)]]
        return csv_bytes(list(cols.items()) + [(c, other)]), f"duplicated column {c} (second copy differs)"

    def nan_cell(k):
        bad = {n: v.copy() for n, v in cols.items()}
        bad[names[k % len(names)]][k % 7] = np.nan
        return csv_bytes(bad), f"NaN in column {names[k % len(names)]}"

    def huge(v):
        bad = {n: vv.copy() for n, vv in cols.items()}
        bad[names[-1]][3] = v
        return csv_bytes(bad), f"{v:g} in column {names[-1]}"

    def short(n):
        return csv_bytes({k: v[:n] for k, v in cols.items()}), f"only {n} rows"

    def ragged():
        text = csv_bytes(cols).decode().splitlines()
        text[5] = text[5] + ",1"
        text[9] = text[9].rsplit(",", 1)[0]
        return ("\n".join(text) + "\n").encode(), "ragged rows"

    def nonuniform_t():
        bad = dict(cols)
        if "t" in bad:
            bad = {**bad, "t": bad["t"] ** 1.01}
        return csv_bytes(bad), "non-uniform time column"

    def reversed_t():
        return csv_bytes({**cols, "t": cols["t"][::-1]} if "t" in cols else cols), "decreasing time column"

    def no_header():
        return csv_bytes(cols).split(b"\n", 1)[1], "no header row"

    def header_only():
        return (",".join(names) + "\n").encode(), "header only"

    def crlf_bom():
        return b"\xef\xbb\xbf" + csv_bytes(cols).replace(b"\n", b"\r\n"), "UTF-8 BOM and CRLF"

    def semicolons():
        return csv_bytes(cols).replace(b",", b";"), "semicolon separated"

    def text_cell():
        t = csv_bytes(cols).decode().splitlines()
        t[4] = "abc," + t[4].split(",", 1)[1]
        return ("\n".join(t) + "\n").encode(), "a text cell"

    def fs_meta(v):
        return csv_bytes({k: x for k, x in cols.items() if k != "t"}, comment=f"# fs = {v}\n"), f"'# fs = {v}', no t"

    return st.one_of(
        st.sampled_from(names).map(dup_col), st.integers(0, 50).map(nan_cell),
        st.sampled_from((1e308, -1e308, 1e150, np.inf)).map(huge), st.sampled_from((0, 1, 2, 15, 16, 17)).map(short),
        st.builds(ragged), st.builds(nonuniform_t), st.builds(reversed_t), st.builds(no_header), st.builds(header_only),
        st.builds(crlf_bom), st.builds(semicolons), st.builds(text_cell),
        st.sampled_from(("0", "-1", "1e308", "nan", "5e-324", "1000")).map(fs_meta))
