"""Every verb's options with bad and typical numbers: each case must end OK or in one
``nanopos: error:`` line (see harness.classify).  A fixed derandomized subset by default;
``NANOPOS_FUZZ_EXAMPLES=N`` for a long run."""

from __future__ import annotations

import pytest
from hypothesis import strategies as st

from . import strategies as S
from .settings import fuzz

DESIGN = S.design_verbs()
FLEXURE = S.flexure_verbs()


@pytest.mark.parametrize("verb", sorted(DESIGN))
def test_design(runner, verb):
    fuzz(runner, S.verb_case(DESIGN[verb]), f"design {verb}")


@pytest.mark.parametrize("verb", sorted(FLEXURE))
def test_flexure(runner, verb, seeds):
    v = FLEXURE[verb]
    # the mechanism argument: bundled names, bad names, or the example mechanism file
    mech_file = S.PathArg("mech.toml", (("mech.toml", seeds["mechanism"]),))
    pos = st.one_of(v.positional, st.just((mech_file,)))
    fuzz(runner, S.verb_case(S.dataclasses.replace(v, positional=pos)), f"flexure {verb}")


def _systems(seeds):
    return S.system_values({"system.toml": seeds["system_sa"], "xy.toml": seeds["system_xy"]})


def test_identify_data(runner, seeds):
    files = (("rec.csv", seeds["rec_csv"]),)
    v = S.identify_data_verb("rec.csv")
    fuzz(runner, S.verb_case(S.dataclasses.replace(v, files=files)), "identify --data")


def test_identify_on_twin(runner, seeds):
    fuzz(runner, S.verb_case(S.identify_twin_verb(_systems(seeds))), "identify --on-twin")


def test_identify_excite(runner, seeds):
    v = S.excite_verb()
    v = S.dataclasses.replace(v, files=(("model.toml", seeds["model"]),))
    opts = tuple(o for o in v.opts if o.name != "--prior") + (
        S.T("--prior", ("single-axis", "xy", "model.toml", "bogus", "missing.toml", "")),)
    fuzz(runner, S.verb_case(S.dataclasses.replace(v, opts=opts)), "identify excite")


def test_identify_show(runner, seeds):
    v = S.Verb(("identify", "show"), (S.T("--name", ("fit", "bogus", "", "tf")), S.JSON),
               positional=st.sampled_from(("model.toml", "missing.toml", "system.toml", "")).map(lambda p: (p,)),
               files=(("model.toml", seeds["model"]), ("system.toml", seeds["system_sa"])))
    fuzz(runner, S.verb_case(v), "identify show")


def test_simulate_single_axis(runner):
    exp = st.sampled_from(("hold", "step", "sine", "triangle", "chirp", "circle", "bogus"))
    fuzz(runner, S.simulate_verb("single-axis", exp), "simulate single-axis")


def test_simulate_xy(runner):
    exp = st.sampled_from(("hold", "step", "sine", "circle", "chirp", "triangle"))
    fuzz(runner, S.simulate_verb("xy", exp), "simulate xy")


def test_simulate_system(runner, seeds):
    files = st.sampled_from((("system.toml", seeds["system_sa"]), ("xy.toml", seeds["system_xy"])))
    sysargs = st.one_of(files.map(lambda f: S.PathArg(f[0], (f,))),
                        st.sampled_from(("single-axis", "xy", "bogus")).map(S.PathArg))
    exp = st.sampled_from(("hold", "step", "sine", "triangle", "circle", "chirp"))
    fuzz(runner, S.simulate_system_case(sysargs, exp), "simulate --system")


def test_ilc_analyze(runner, seeds):
    fuzz(runner, S.verb_case(S.ilc_analyze_verb(_systems(seeds))), "ilc analyze")


def test_ilc_run(runner, seeds):
    fuzz(runner, S.verb_case(S.ilc_run_verb(_systems(seeds))), "ilc run")


def test_ilc_update(runner, seeds):
    files = (("ilc.toml", seeds["ilc_cfg"]), ("it.csv", seeds["iter_csv"]), ("run.h5", seeds["ilc_log"]),
             ("it.mat", seeds["iter_mat"]))
    v = S.Verb(("ilc", "update"), (
        S.T("--log", ("it.csv", "run.h5", "it.mat", "missing.csv", "ilc.toml", "")),
        S.T("--config", ("ilc.toml", "missing.toml", "it.csv", "")),
        S.Opt("--out", "out", S.out_path("next", ".csv", (".txt", "", ".h5"))), S.B("--force"),
        S.F("--max-input-mm", ("10", "1", "1000", "1001")), S.JSON),
        base=(("--log", "it.csv"), ("--config", "ilc.toml"), ("--out", "next.csv")), files=files)
    fuzz(runner, S.verb_case(v), "ilc update")


def test_ilc_config(runner, seeds):
    fuzz(runner, S.verb_case(S.ilc_config_verb(_systems(seeds))), "ilc config")


def test_init(runner):
    fuzz(runner, S.verb_case(S.init_verb()), "init")
