# ---
# jupyter:
#   jupytext:
#     formats: py:percent
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # Design an ILC and run it offline against a rig
#
# A rig that runs its own real-time loop (dSPACE, a PLC, an FPGA) cannot host `IlcRun`: it plays
# a stored ILC input table each period and logs what happened. The learning then happens
# offline, one file exchange per iteration, the way `nanopos ilc update` does it:
#
#     rig: play u_k, record (t, e, u_k) -> trial.csv
#     PC:  nanopos ilc update --log trial.csv --config ilc.toml --out u_next.csv
#     rig: load u_next.csv as u_{k+1}, repeat
#
# This script designs the ILC (learning filter L and robustness filter Q, checked with the
# convergence criterion of Eq. 3.10), writes the `ilc.toml` configuration, and then runs that
# file exchange in a loop with the library calls behind `nanopos ilc update`
# (`load_config`, `read_recorded_iteration`, `next_input`, `write_input_csv`). The "rig" is the
# single-axis digital twin, driven only through the files.
#
#     python examples/ilc_offline.py [--out DIR] [--quick]
#
# Every file goes into `--out` (or `$NANOPOS_EXAMPLES_OUT`; default a new temporary folder),
# never into the repository. `--quick` (or `NANOPOS_EXAMPLES_QUICK=1`) runs fewer iterations.

# %%
import argparse
import os
import tempfile
from pathlib import Path

import numpy as np
import tomli_w
from matplotlib.figure import Figure

from nanopos.control.ilc import analysis as IA
from nanopos.control.ilc import experiments as X
from nanopos.control.ilc import filters as F
from nanopos.control.ilc import io as IO
from nanopos.control.ilc import rig as R
from nanopos.fileio import write_text_atomic
from nanopos.plotting import save_figure
from nanopos.sim.ilc_experiments import make_rig

ap = argparse.ArgumentParser(description="design an ILC and run it offline against a rig")
ap.add_argument("--out", type=Path, default=os.environ.get("NANOPOS_EXAMPLES_OUT"), help="folder for every file")
ap.add_argument("--quick", action="store_true", default=os.environ.get("NANOPOS_EXAMPLES_QUICK") == "1",
                help="fewer iterations (tests, docs build)")
args, _ = ap.parse_known_args()          # parse_known_args: also runs as a notebook
OUT = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix="nanopos-ilc-offline-"))
OUT.mkdir(parents=True, exist_ok=True)
ITERATIONS = 8 if args.quick else 25
FS = 10_000.0

# %% [markdown]
# ## Design: L and Q from the closed loop T(z)
#
# T(z) is the sampled closed loop of the single axis with the loop gain reconciled to the
# thesis' reported crossover (docs/thesis-notes.md). Two learning filters are compared with
# the same zero-phase Butterworth Q: the thesis' phase lead `0.5 z^6` and a ZPETC stable
# inverse of T(z). The one with the smaller max|Q(1-LT)| is used.

# %%
k = X.reconciling_loop_gain_factor()
T, _, _ = R.single_axis_loop(FS, loop_gain_factor=k)
Q = F.butterworth_q(7, 400.0, FS)
candidates = {
    "phase-lead": ({"kind": "phase-lead", "gain": 0.5, "lead_samples": 6}, F.phase_lead(0.5, 6, FS)),
    "zpetc": ({"kind": "zpetc", "gain": 0.5, "loop": "single-axis", "loop_gain_factor": k}, F.zpetc(T, 0.5)),
}
crit = {name: IA.convergence_criterion(T, L, Q) for name, (_, L) in candidates.items()}
for name, c in crit.items():
    print(f"L = {candidates[name][1].name:12s}: max|Q(1-LT)| = {c.max_value:.3f} at {c.f_at_max_hz:.0f} Hz "
          f"({'< 1: criterion met' if c.monotonic else '>= 1: criterion not met'})")
best = min(crit, key=lambda n: crit[n].max_value)
print(f"chosen: {best}")

ref = X.sine_reference()                 # one period of the 4 mm, 2 Hz command
n = ref.size
config = {"fs_hz": FS, "n_samples": n, "law": "classical", "boundary": "periodic",
          "learning": candidates[best][0],
          "robustness": {"kind": "butterworth", "order": 7, "cutoff_hz": 400.0}}
cfg_path = write_text_atomic(OUT / "ilc.toml", tomli_w.dumps(config), overwrite=True)
cfg = IO.load_config(cfg_path)
print(f"config: {cfg_path.name} ({n} samples per iteration at {FS:g} Hz)")

# %% [markdown]
# ## The rig and the file exchange
#
# The rig runs period after period with its own controller; `play` stands for loading the input
# table on the rig, running one period and saving the log as CSV (`t, e, u`, `# fs_hz` line).

# %%
rig = make_rig("single-axis", "twin", seed=3, loop_gain_factor=k)


def play(u: np.ndarray, path: Path) -> Path:
    """One period on the rig with ILC input u [m]; its log written to ``path``."""
    y = rig.run_iteration(ref, u)
    e = ref - y
    rows = np.column_stack([np.arange(n) / FS, e, u])
    text = f"# fs_hz = {FS:.10g}\nt,e,u\n" + "\n".join(",".join(f"{v:.12g}" for v in r) for r in rows) + "\n"
    return write_text_atomic(path, text, overwrite=True)


rig.run_iteration(ref, np.zeros(n))      # one period to reach periodic operation (not learned from)
u = np.zeros(n)
rms, errors = [], []
for it in range(1, ITERATIONS + 1):
    trial = play(u, OUT / "trial.csv")
    rec = IO.read_recorded_iteration(trial, cfg)        # validated: length, NaN, sample rate
    rms.append(float(np.sqrt(np.mean(rec.error ** 2))))
    errors.append(rec.error.copy())
    u_next = IO.next_input(rec, cfg)                    # what `nanopos ilc update` computes
    IO.write_input_csv(OUT / "u_next.csv", u_next, FS, force=True)
    table = np.loadtxt(OUT / "u_next.csv", delimiter=",", comments="#", skiprows=3)
    u = table[:, 1]                                     # the rig loads u_next.csv
    print(f"iteration {it:2d}: RMS error {rms[-1] * 1e9:9.1f} nm")
rms = np.array(rms)
print(f"offline ILC: {rms[0] * 1e6:.2f} um -> {rms[-1] * 1e9:.1f} nm in {ITERATIONS} file exchanges")

# %% [markdown]
# ## Figures: RMS per iteration, error before and after, error spectra

# %%
fig = Figure(figsize=(6.4, 8.0), layout="constrained")
a1, a2, a3 = fig.subplots(3, 1)
a1.semilogy(np.arange(1, rms.size + 1), rms * 1e9, "o-")
a1.set(xlabel="iteration", ylabel="RMS error [nm]", title=f"offline ILC ({best}) against the twin")
t = np.arange(n) / FS
a2.plot(t, errors[0] * 1e6, label="iteration 1")
a2.plot(t, errors[-1] * 1e6, label=f"iteration {ITERATIONS}")
a2.set(xlabel="time [s]", ylabel="error [um]")
a2.legend(fontsize=8)
fk = np.fft.rfftfreq(n, 1 / FS)
for e, lab in ((errors[0], "iteration 1"), (errors[-1], f"iteration {ITERATIONS}")):
    a3.loglog(fk[1:], np.abs(np.fft.rfft(e))[1:] * 2 / n * 1e9, label=lab, lw=0.8)
a3.set(xlabel="frequency [Hz]", ylabel="|E| [nm]")
a3.legend(fontsize=8)
for a in (a1, a2, a3):
    a.grid(True, which="both", alpha=0.3)
save_figure(fig, OUT / "ilc_offline.png", overwrite=True)
print(f"files in {OUT}: {', '.join(sorted(p.name for p in OUT.iterdir()))}")
