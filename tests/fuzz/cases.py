"""Explicit cases: every bad input listed in issue 16 (plus a few found by the fuzz runs), as
:class:`~.harness.Case` builders with the outcome each must have.

``spec(argv, expect, **files)``: ``argv`` a shell-like string; ``expect`` ``CLEAN_ERROR`` (the
issue asks for a refusal), ``OK`` or ``ANY`` (OK or CLEAN_ERROR: either is legitimate, only a
DEFECT fails); ``files`` maps a file name to a seed key of the ``seeds`` fixture, to bytes, to
:data:`~.harness.FIFO` / :data:`~.harness.DIR`, or to a function ``seeds -> bytes``.
"""

from __future__ import annotations

import re
import shlex
from dataclasses import dataclass, field

from . import strategies as St
from .harness import CLEAN_ERROR, DIR, FIFO, OK, Case

ANY = "ANY"


@dataclass(frozen=True)
class Spec:
    id: str
    argv: str
    expect: str = ANY
    files: dict = field(default_factory=dict)
    fsize: int | None = None

    def case(self, seeds: dict) -> Case:
        files = []
        for name, v in self.files.items():
            if callable(v):
                v = v(seeds)
            elif isinstance(v, str) and v not in (FIFO, DIR):
                v = seeds[v]
            files.append((name, v))
        return Case(tuple(shlex.split(self.argv)), tuple(files), self.id, fsize=self.fsize)


def spec(id: str, argv: str, expect: str = ANY, fsize: int | None = None, **files) -> Spec:
    return Spec(id, argv, expect, {k.replace("__", "."): v for k, v in files.items()}, fsize)


# -- damaged seeds
def _sub(key: str, pattern: str, repl: str, count: int = 1):
    def make(seeds):
        text = seeds[key].decode()
        new, n = re.subn(pattern, repl, text, count=count, flags=re.M | re.S)
        assert n, f"pattern {pattern!r} not found in seed {key}"
        return new.encode()
    return make


def _csv(header: str, n: int = 100):
    def make(seeds):
        it = St.iteration_arrays(n)
        cols = header.split(",")
        pick = {"t": it["t"], "e": it["e"], "u": it["u"]}
        import numpy as np

        data = [pick.get(c, np.zeros(n)) * (1 + k) for k, c in enumerate(cols)]
        return St.csv_bytes(list(zip(cols, data)))
    return make


def _nested(depth: int):
    return lambda seeds: seeds["mechanism"] + b"\n" + St.nested_toml(depth, "inline")


def _mutate(key: str, how: str, rng_seed: int):
    """``strategies.MUTATIONS[how]`` applied to a seed with a fixed generator (reproducible)."""
    import numpy as np

    return lambda seeds: St.MUTATIONS[how](seeds[key], np.random.default_rng(rng_seed))


def _mutate_times(key: str, how: str, rng_seed: int, times: int):
    """``how`` applied ``times`` times in a row with one fixed generator."""
    import numpy as np

    def make(seeds):
        rng, data = np.random.default_rng(rng_seed), seeds[key]
        for _ in range(times):
            data = St.MUTATIONS[how](data, rng)
        return data
    return make


def _truncate(key: str, keep: float):
    return lambda seeds: seeds[key][: int(len(seeds[key]) * keep)]


ILC_BASE = "ilc run --backend linear --iterations 2 --frequency-hz 50 --amplitude-mm 0.1"
RESUME = "ilc run --backend linear --iterations 3 --frequency-hz 100 --amplitude-mm 0.1 --log run.h5 --resume"
REC = "identify --data rec.csv --orders 2/4 --f-max 400"
SIM_STEP = "simulate single-axis step --dwell 0.1 --steps 1 --size 1e-5"

ISSUE_CASES = [
    # ---- data lost or silently wrong
    spec("ilc-log-equals-plot", f"{ILC_BASE} --log same.png --plot same.png", CLEAN_ERROR),
    spec("ilc-log-equals-plot-dot", f"{ILC_BASE} --log same.png --plot ./same.png", CLEAN_ERROR),
    spec("simulate-log-equals-plot", f"{SIM_STEP} --log same.png --plot same.png", CLEAN_ERROR),
    spec("ilc-update-header-t-e-e", "ilc update --log it.csv --config ilc.toml --out next.csv", CLEAN_ERROR,
         it__csv=_csv("t,e,e"), ilc__toml="ilc_cfg"),
    spec("ilc-update-header-t-e-u-u", "ilc update --log it.csv --config ilc.toml --out next.csv", CLEAN_ERROR,
         it__csv=_csv("t,e,u,u"), ilc__toml="ilc_cfg"),
    spec("ilc-update-header-e-E", "ilc update --log it.csv --config ilc.toml --out next.csv", CLEAN_ERROR,
         it__csv=_csv("t,e,E,u"), ilc__toml="ilc_cfg"),
    spec("resume-other-law", f"{RESUME} --law three-buffer", CLEAN_ERROR, run__h5="ilc_log"),
    spec("resume-other-q-cutoff", f"{RESUME} --q-cutoff-hz 300", CLEAN_ERROR, run__h5="ilc_log"),
    spec("resume-other-amplitude", f"{RESUME} --amplitude-mm 0.2", CLEAN_ERROR, run__h5="ilc_log"),
    spec("resume-other-seed", f"{RESUME} --seed 3", CLEAN_ERROR, run__h5="ilc_log"),
    spec("resume-other-frequency", RESUME.replace("--frequency-hz 100", "--frequency-hz 50"), CLEAN_ERROR,
         run__h5="ilc_log"),
    spec("resume-twin-log-on-linear", RESUME.replace("run.h5", "twin.h5").replace("-hz 100", "-hz 50"), CLEAN_ERROR,
         twin__h5="ilc_log_twin"),
    spec("resume-twin-log-on-twin", RESUME.replace("run.h5", "twin.h5").replace("-hz 100", "-hz 50")
         .replace("--backend linear", "--backend twin"), OK, twin__h5="ilc_log_twin"),
    spec("resume-same-options", RESUME, OK, run__h5="ilc_log"),
    spec("resume-torn-tail-half", RESUME, ANY, run__h5=_truncate("ilc_log", 0.5)),
    spec("resume-torn-tail-90pct", RESUME, ANY, run__h5=_truncate("ilc_log", 0.9)),
    spec("resume-missing-log", RESUME, CLEAN_ERROR),
    # fixed (were known defects): HDF5 read in a bounded child process, repairs into a temporary file
    spec("resume-empty-log-intact-journal", RESUME, OK, run__h5=b"", run__h5__journal="ilc_journal"),
    spec("resume-flipped-bytes", RESUME + " --json", ANY, run__h5=_mutate("ilc_log", "bytes flipped", 13)),
    spec("resume-zeroed-blocks-hang", RESUME, CLEAN_ERROR, run__h5=_mutate_times("ilc_log", "zeroed", 1, 3)),
    spec("resume-zeroed-blocks-repair", RESUME, ANY, run__h5=_mutate_times("ilc_log", "zeroed", 3, 3)),
    spec("resume-spliced-log", RESUME + " --json", ANY, run__h5=_mutate("ilc_log", "spliced", 1)),
    spec("ilc-run-overwrite-without-force", f"{ILC_BASE} --log run.h5", CLEAN_ERROR, run__h5="ilc_log"),
    # ---- disk full (a 20 kB file-size limit): one error line, nothing corrupt left behind
    spec("disk-full-simulate-log", f"{SIM_STEP} --log s.h5", CLEAN_ERROR, fsize=20_000),
    spec("disk-full-ilc-log", f"{ILC_BASE} --iterations 5 --log r.h5", ANY, fsize=20_000),
    spec("disk-full-excite", "identify excite e.csv --fs 10000 --period-s 1 --periods 2", CLEAN_ERROR,
         fsize=20_000),
    spec("disk-full-plot", f"{SIM_STEP} --no-log --plot s.png", CLEAN_ERROR, fsize=5_000),
    # ---- limits not checked
    spec("excite-u-max-50", "identify excite e.csv --u-max 50 --fs 1000 --period-s 0.5", CLEAN_ERROR),
    spec("excite-u-max-11", "identify excite e.csv --u-max 11 --fs 1000 --period-s 0.5", CLEAN_ERROR),
    spec("excite-multisine-u-max-50", "identify excite e.csv --kind multisine --u-max 50 --fs 1000 --period-s 0.5",
         CLEAN_ERROR),
    spec("excite-multisine-crest", "identify excite e.csv --kind multisine --u-max 9 --fs 1000 --period-s 0.5",
         CLEAN_ERROR),
    spec("wire-power-100", "design wire --power 100", CLEAN_ERROR),
    spec("wire-voltage-1000", "design wire --voltage-limit 1000", CLEAN_ERROR),
    spec("ilc-linear-gain-50", "ilc run --backend linear --iterations 6 --frequency-hz 50 --amplitude-mm 0.1 "
                               "--gain 50 --diverge-after 0", CLEAN_ERROR),
    spec("ilc-update-gain-1e300", "ilc update --log it.csv --config ilc.toml --out next.csv", CLEAN_ERROR,
         it__csv="iter_csv", ilc__toml=_sub("ilc_cfg", r"^gain = 0\.5", "gain = 1e300")),
    spec("single-axis-chirp-15v", "simulate single-axis chirp --amplitude 15 --duration 0.5 --no-log",
         CLEAN_ERROR),
    # ---- inputs not validated: internal errors
    spec("bearing-width-1e308", "design bearing --width 1e308", CLEAN_ERROR),
    spec("bearing-length-1e308", "design bearing --length 1e308", CLEAN_ERROR),
    spec("analyze-loop-gain-inf", "ilc analyze --loop-gain-factor inf", CLEAN_ERROR),
    spec("analyze-loop-gain-1e308", "ilc analyze --loop-gain-factor 1e308", CLEAN_ERROR),
    spec("run-loop-gain-nan", f"{ILC_BASE} --loop-gain-factor nan", CLEAN_ERROR),
    spec("run-loop-gain-inf", f"{ILC_BASE} --loop-gain-factor inf", CLEAN_ERROR),
    spec("run-loop-gain-minus-inf", f"{ILC_BASE} --loop-gain-factor -inf", CLEAN_ERROR),
    spec("run-loop-gain-1e308", f"{ILC_BASE} --loop-gain-factor 1e308", CLEAN_ERROR),
    spec("run-loop-gain-0", f"{ILC_BASE} --loop-gain-factor 0", CLEAN_ERROR),
    spec("identify-output-scale-1e308", f"{REC} --output-scale 1e308", CLEAN_ERROR, rec__csv="rec_csv"),
    spec("montecarlo-grid-20-digits", "flexure montecarlo mech1 --out mc.h5 --grid 99999999999999999999", CLEAN_ERROR),
    spec("montecarlo-workers-20-digits", "flexure montecarlo mech1 --out mc.h5 --workers 99999999999999999999",
         CLEAN_ERROR),
    spec("montecarlo-seed-minus-1", "flexure montecarlo mech1 --out mc.h5 --seed -1 --workers 0", CLEAN_ERROR),
    spec("montecarlo-range-0", "flexure montecarlo mech1 --out mc.h5 --range 0 --workers 0", CLEAN_ERROR),
    spec("identify-per-decade-20-digits", f"{REC} --per-decade 99999999999999999999", CLEAN_ERROR,
         rec__csv="rec_csv"),
    spec("identify-seed-minus-1", "identify --on-twin single-axis --period-s 0.2 --periods 1 --seed -1", CLEAN_ERROR),
    spec("ilc-run-seed-minus-1", f"{ILC_BASE} --seed -1", CLEAN_ERROR),
    spec("simulate-seed-minus-1", f"{SIM_STEP} --no-log --seed -1", CLEAN_ERROR),
    spec("mechanism-nested-5000", "flexure modes mech.toml", CLEAN_ERROR, mech__toml=_nested(5000)),
    spec("mechanism-stage-mass-1e300", "flexure modes mech.toml", CLEAN_ERROR,
         mech__toml=_sub("mechanism", r"^mass = 0\.110", "mass = 1e300")),
    spec("model-tf-is-a-list", "identify show model.toml", CLEAN_ERROR,
         model__toml=_sub("model", r"\A.*?(?=^\[identify\])", 'tf = [1, 2]\n\n[meta]\nname = "model"\n\n')),
    # ---- hangs
    spec("mma-coil-thickness-1", "design mma --coil-thickness 1", CLEAN_ERROR),
    spec("ilc-update-log-fifo", "ilc update --log it.csv --config ilc.toml --out next.csv", CLEAN_ERROR,
         it__csv=FIFO, ilc__toml="ilc_cfg"),
    spec("ilc-update-config-fifo", "ilc update --log it.csv --config ilc.toml --out next.csv", CLEAN_ERROR,
         it__csv="iter_csv", ilc__toml=FIFO),
    spec("identify-data-fifo", REC, CLEAN_ERROR, rec__csv=FIFO),
    spec("identify-data-folder", REC, CLEAN_ERROR, rec__csv=DIR),
    spec("simulate-system-fifo", "simulate --system s.toml hold --no-log", CLEAN_ERROR, s__toml=FIFO),
    spec("mechanism-fifo", "flexure modes mech.toml", CLEAN_ERROR, mech__toml=FIFO),
    spec("show-model-fifo", "identify show model.toml", CLEAN_ERROR, model__toml=FIFO),
    # ---- degenerate values accepted
    spec("mma-stroke-0", "design mma --stroke 0", CLEAN_ERROR),
    spec("proportions-stroke-0", "design proportions --stroke 0", CLEAN_ERROR),
    spec("tradeoff-scan-frequency-0", "design tradeoff --scan-frequency 0", CLEAN_ERROR),
    spec("thermal-design-target-empty", "design thermal --design-target ''", CLEAN_ERROR),
    spec("identify-f-max-inf", f"{REC.replace('--f-max 400', '')} --f-max inf", CLEAN_ERROR, rec__csv="rec_csv"),
    spec("identify-nperseg-0", f"{REC} --nperseg 0", CLEAN_ERROR, rec__csv="rec_csv"),
    spec("excite-u-max-0", "identify excite e.csv --u-max 0", CLEAN_ERROR),
    spec("show-zero-gain", "identify show model.toml", CLEAN_ERROR,
         model__toml=_sub("model", r"^gain = \S+", "gain = 0.0")),
    spec("show-zero-gain-json", "identify show model.toml --json", CLEAN_ERROR,
         model__toml=_sub("model", r"^gain = \S+", "gain = 0.0")),
    spec("show-zero-unit-factor", "identify show model.toml", CLEAN_ERROR,
         model__toml=_sub("model", r"^to_si = \S+", "to_si = 0.0")),
    spec("show-more-zeros-than-poles", "identify show model.toml --json", CLEAN_ERROR,
         model__toml=_sub("model", r"^num = \[.*?^\]\n", "num = [[1.0, 1.0], [1.0, 2.0, 3.0], [1.0, 5.0, 6.0]]\n")),
    spec("show-quality-band-incomplete-json", "identify show model.toml --json", CLEAN_ERROR,
         model__toml=_sub("model", r"^median_rel_error = \S+\n", "")),
    # ---- found by the fuzz runs of this suite, fixed since
    spec("identify-fs-1e-300", "identify --data rec.csv --orders 2/4 --f-max 400 --fs 1e-300", CLEAN_ERROR,
         rec__csv="rec_csv"),
    spec("wire-fill-5e-324", "design wire --fill 5e-324", CLEAN_ERROR),
    spec("mma-wire-diameter-5e-324", "design mma --wire-diameter 5e-324", CLEAN_ERROR),
    # ---- MAT v7.3 in ilc update (identify reads it)
    spec("ilc-update-mat73", "ilc update --log it.mat --config ilc.toml --out next.csv", OK,
         it__mat="iter_mat73", ilc__toml="ilc_cfg"),
    spec("identify-mat73", "identify --data rec.mat --orders 2/4 --f-max 400", OK, rec__mat="rec_mat73"),
    # ---- found by the fuzz runs, fixed since (damaged HDF5/MAT v7.3, full disk, range checks, JSON null)
    spec("disk-full-montecarlo", "flexure montecarlo mech1 --out mc.h5 --samples 50 --grid 3 --workers 0",
         CLEAN_ERROR, fsize=4_000),
    spec("show-pole-at-zero-json", "identify show model.toml --json", OK,
         model__toml=_sub("model", r"(^den = \[\s*\[\s*1\.0,\s*\S+,\s*)\S+?(,?\s*\])", r"\g<1>0.0\2")),
    spec("show-pole-at-zero-text", "identify show model.toml", OK,
         model__toml=_sub("model", r"(^den = \[\s*\[\s*1\.0,\s*\S+,\s*)\S+?(,?\s*\])", r"\g<1>0.0\2")),
    spec("thermal-hours-1e-300-hang", "design thermal --hours 1e-300", CLEAN_ERROR),
    spec("show-quality-field-list", "identify show model.toml", CLEAN_ERROR,
         model__toml=_sub("model", r"^median_rel_error = \S+", "median_rel_error = [1.0, 2.0]")),
    spec("identify-nmp-pair-5e-324-json", "identify --data rec.csv --orders 2/4 --f-max 400 --nmp-pair 5e-324 --json",
         CLEAN_ERROR, rec__csv="rec_csv"),
    spec("proportions-magnet-length-1e308", "design proportions --magnet-length 1e308", CLEAN_ERROR),
    spec("nmp-check-y-max-2e170", "flexure nmp-check mech2 --points 5 --y-max 2.084357963209601e+170",
         CLEAN_ERROR),
    spec("hdf5-zeroed-identify", "identify --data rec.h5 --orders 2/4 --f-max 400", CLEAN_ERROR,
         rec__h5=_mutate("rec_h5", "tail zeroed", 0)),
    spec("mat73-damaged-identify", "identify --data rec.mat --orders 2/4 --f-max 400", CLEAN_ERROR,
         rec__mat=_mutate("rec_mat73", "bytes flipped", 4)),
    spec("hdf5-zeroed-ilc-update", "ilc update --log it.h5 --config ilc.toml --out next.csv", CLEAN_ERROR,
         it__h5=_mutate("iter_h5", "zeroed", 0), ilc__toml="ilc_cfg"),
    spec("mat73-damaged-ilc-update", "ilc update --log it.mat --config ilc.toml --out next.csv", CLEAN_ERROR,
         it__mat=_mutate("iter_mat73", "zeroed", 1), ilc__toml="ilc_cfg"),
    spec("twin-u-max-5e-324", "identify --on-twin single-axis --period-s 0.2 --periods 1 --f-min 10 --f-max 400 "
         "--u-max 5e-324", CLEAN_ERROR),
    spec("show-quality-inf-json", "identify show model.toml --json", CLEAN_ERROR,
         model__toml=_sub("model", r"^rms_phase_error_deg = \S+", "rms_phase_error_deg = inf")),
    spec("model-20-digit-coefficient", "identify show model.toml", OK,
         model__toml=_sub("model", r"^(\s+)1\.0,", r"\g<1>99999999999999999999,")),
    spec("model-20-digit-coefficient-prior", "identify excite e.csv --prior model.toml --bound-um 10 --fs 1000 "
         "--period-s 0.5 --periods 2 --f-max 100", OK,
         model__toml=_sub("model", r"^(\s+)1\.0,", r"\g<1>99999999999999999999,")),
    spec("bearing-negative-stiffness-0-json", "design bearing --negative-stiffness 0 --json", OK),
    spec("thermal-hours-5e-324", "design thermal --hours 5e-324 --no-tms", CLEAN_ERROR),
    spec("proportions-max-outer-radius-1e308", "design proportions --max-outer-radius 1e308", CLEAN_ERROR),
    spec("zeros-y-op-8e214", "flexure zeros mech1 --y-op 8.482558098100873e+214", CLEAN_ERROR),
    spec("bode-thickness-1e308", "flexure bode mech1 --points 50 --thickness 1e308", CLEAN_ERROR),
    # fixed after the fuzz runs (were KNOWN_DEFECTS); a missing sensor_quantization means none (schema default 0)
    spec("triangle-dwell-inf", "simulate single-axis triangle --frequency 10 --periods 1 --amplitude 1e-4 "
         "--no-log --dwell inf", CLEAN_ERROR),
    spec("xy-step-diameter-minus-inf", "simulate xy step --dwell 0.1 --steps 1 --size 1e-5 --no-log "
         "--diameter -inf", CLEAN_ERROR),
    spec("system-missing-sensor-quantization", "simulate --system system.toml hold --duration 0.6 --no-log --json",
         OK, system__toml=_sub("system_sa", r"^sensor_quantization = .*?\n", "")),
    spec("system-feedforward-den-1e-300", "simulate --system system.toml hold --duration 0.6 --no-log --json", CLEAN_ERROR,
         system__toml=_sub("system_sa", r"den = \[\[1\.0, 3350\.0\]\]", "den = [[1e-300, 3350.0]]")),
    # long run NANOPOS_FUZZ_SEED=7: a swapped value made the Tustin conversion ill-conditioned (LinAlgWarning)
    spec("system-feedforward-pole-at-tustin-point", "simulate --system system.toml hold --duration 0.6 --no-log",
         CLEAN_ERROR, system__toml=_sub("system_sa", r"den = \[\[1\.0, 3350\.0\]\]", "den = [[1.0, -20000.0]]")),
    spec("system-feedforward-pole-near-tustin-point", "simulate --system system.toml hold --duration 0.6 --no-log",
         CLEAN_ERROR, system__toml=_sub("system_sa", r"den = \[\[1\.0, 3350\.0\]\]", "den = [[1.0, -19999.999999999996]]")),
    spec("ilc-config-frequency-5e-324", "ilc config --template --out ilc.toml --frequency-hz 5e-324", CLEAN_ERROR),
    spec("set-dac-range-5e-324", "simulate --set electronics.dac_range=5e-324 xy step --dwell 0.1 --steps 1 "
         "--size 1e-5 --no-log", CLEAN_ERROR),
    # the 20 W rating of the XY driver is advisory (the thesis' own 5 mm circle exceeds it): a warning, exit 0
    spec("xy-circle-8mm-1hz", "simulate xy circle --diameter 8e-3 --frequency 1 --periods 1 --no-log", OK),
    spec("xy-circle-12mm-1hz", "simulate xy circle --diameter 12e-3 --frequency 1 --periods 2 --no-log", CLEAN_ERROR),
    spec("system-chirp-frequency-minus-inf", "simulate --system xy.toml chirp --duration 0.2 --amplitude 0.5 "
         "--no-log --frequency -inf", CLEAN_ERROR, xy__toml="system_xy"),
]

#: Found by the fuzz runs of this suite: DEFECT today, kept in test_known_defects.py (skipped)
#: until fixed, then moved to ISSUE_CASES.  Each: (Spec, the defect as seen).
KNOWN_DEFECTS: list[tuple[Spec, str]] = [
    # found by the long runs (NANOPOS_FUZZ_SEED=2 and 3) and targeted runs of one mutation over rng seeds
]