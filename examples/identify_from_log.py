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
# # Identify a plant from a recorded log (Chapter III §3.2.1)
#
# On a real rig you play an excitation, record the amplifier command and the position, and fit
# a model offline. This script does the same with the digital twin standing in for the rig, so
# that the answer is known:
#
# 1. design one period of a Schroeder multisine (2 Hz - 1 kHz, log-spaced lines);
# 2. play four periods open loop on the single-axis twin and **write the log** as a CSV file
#    (`t, u, y` with a `# fs = ...` line), as a rig's data logger would;
# 3. read the log back with `nanopos.identify.read_recording`, estimate the FRF with the periodic
#    estimator (exact for a periodic excitation, with the noise variance per line), and fit a
#    2/5 transfer function with a delay search (the structure of Eq. 3.1);
# 4. compare the fit with the model the twin ran, and save the model as TOML.
#
# The same steps from the command line are
# `nanopos identify --data log.csv --orders 2/5 --period-samples 10000 --out plant.toml`.
#
#     python examples/identify_from_log.py [--out DIR] [--quick]
#
# The log, the model and the figures go into `--out` (or `$NANOPOS_EXAMPLES_OUT`; default a new
# temporary folder), never into the repository. `--quick` (or `NANOPOS_EXAMPLES_QUICK=1`)
# records fewer periods.

# %%
import argparse
import os
import tempfile
from pathlib import Path

import control
import numpy as np

import nanopos
from nanopos.identify import excitation as X
from nanopos.identify import fit as FT
from nanopos.identify import frf as FR
from nanopos.identify.io import read_recording, write_model_toml, write_signal_csv
from nanopos.plotting import bode_figure, plot_bode, save_figure

ap = argparse.ArgumentParser(description="identify a plant from a recorded log")
ap.add_argument("--out", type=Path, default=os.environ.get("NANOPOS_EXAMPLES_OUT"), help="folder for every file")
ap.add_argument("--quick", action="store_true", default=os.environ.get("NANOPOS_EXAMPLES_QUICK") == "1",
                help="fewer periods (tests, docs build)")
args, _ = ap.parse_known_args()          # parse_known_args: also runs as a notebook
OUT = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix="nanopos-identify-"))
OUT.mkdir(parents=True, exist_ok=True)
FS = 10_000.0
N_PERIOD = 10_000                        # 1 s periods: 1 Hz line spacing
N_PERIODS = 3 if args.quick else 6       # the first period is skipped (transient)

# %% [markdown]
# ## 1-2. Excite the "rig" and write the log
#
# The twin with `fidelity="linear"` runs Eq. (3.1) itself, so the fit can be checked against
# the truth; `fidelity="full"` (K_t(x), reluctance force, amplifier distortion) is the harder test.

# %%
lines = X.multisine_lines(2.0, 1000.0, FS, N_PERIOD, grid="log", n_lines=200)
u_period = X.schroeder_multisine(lines, N_PERIOD, rms=0.01)          # [V]
u = X.repeat_periods(u_period, N_PERIODS)
rig = nanopos.SingleAxisTwin(seed=1, fidelity="linear")
y = rig.run_open_loop(u)                                             # [m]
log = write_signal_csv(OUT / "log.csv", {"t": np.arange(u.size) / FS, "u": u, "y": y}, FS, overwrite=True)
print(f"log: {log.name}, {u.size} samples, crest factor {X.crest_factor(u_period):.2f}, "
      f"peak position {np.max(np.abs(y)) * 1e6:.1f} um")

# %% [markdown]
# ## 3. Read the log, estimate the FRF, fit the model

# %%
rec = read_recording(log, input="u", output="y")
frf = FR.periodic_estimate(rec.u, rec.y, rec.fs, N_PERIOD, n_skip=1, lines=lines)
fit = FT.fit_with_delay_search(frf, 2, 5, 10.0 / rec.fs)
print(f"FRF: {frf.f_hz.size} lines, {frf.f_hz[0]:g}-{frf.f_hz[-1]:g} Hz ({frf.method})")
print(f"fit {fit.orders[0]}/{fit.orders[1]}, delay {fit.delay_s * 1e6:.0f} us")
for row in FT.modal_table(fit.poles()):
    print(f"  pole: {row['kind']:7s} {row['f_hz']:8.2f} Hz, zeta {row['zeta']:.4f}")
path = write_model_toml(OUT / "plant.toml", fit, "fit", input="amplifier command", output="position",
                        source="examples/identify_from_log.py", overwrite=True)
print(f"model written to {path.name}; nanopos.read_model_toml reads it back")

# %% [markdown]
# ## 4. Compare with the model the twin ran

# %%
P = nanopos.single_axis_plant()
dc_fit, dc_true = float(np.real(control.dcgain(fit.tf))), float(np.real(control.dcgain(P)))
f = frf.f_hz
err_db = 20 * np.log10(np.abs(fit.response(f)) / np.abs(P(2j * np.pi * f)))
print(f"DC gain: fit {dc_fit * 1e3:.4f} mm/V, Eq. (3.1) {dc_true * 1e3:.4f} mm/V ({100 * (dc_fit / dc_true - 1):+.2f} %)")
print(f"|fit| / |Eq. (3.1)| over the band: median {np.median(np.abs(err_db)):.3f} dB, max {np.max(np.abs(err_db)):.2f} dB")
fig, am, aph = bode_figure("single axis: plant identified from the log [m/V]")
plot_bode(am, aph, frf.response, f, "FRF from the log (periodic estimator)", lw=0, marker=".", ms=3, color="0.5")
ff = np.logspace(0, 3.2, 600)
plot_bode(am, aph, P(2j * np.pi * ff), ff, "Eq. (3.1), the twin's plant", lw=1.2)
plot_bode(am, aph, fit.response(ff), ff, "fit 2/5 with delay", lw=1.0, ls="--")
save_figure(fig, OUT / "identified_bode.png", overwrite=True)
print(f"files in {OUT}: {', '.join(sorted(p.name for p in OUT.iterdir()))}")
