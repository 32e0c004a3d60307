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
# # The XY stage and its non-minimum-phase zeros (Chapter IV)
#
# The XY mechanism of Fig. 4.14 has 13 rigid stages joined by double-parallelogram flexure
# modules. Its motion stage is driven by forces `Fx` (on stage 3) and `Fy` (on stage 6) and
# measured at stage 1 (`X1`, `Y1`), so actuator and sensor are *not* collocated: between them
# sit the intermediate stages, whose modes near 135-150 Hz can put a pair of zeros into the
# right half plane. Whether they do depends on the operating point (geometric stiffening of
# the beams) and on manufacturing asymmetry (mass deviations).
#
# This script builds the mechanism with `nanopos.flexure`, lists its modes, follows the zeros
# of the X axis, `X1/Fx`, while the stage sits at an offset `y` along Y (the operating point
# the loads on `Fy` hold it at) and under a mass deviation, finds the smallest operating point
# where an NMP pair appears and the damping that would remove it, and draws the figures.
#
#     python examples/xy_nmp_zeros.py [--out DIR] [--quick]
#
# Figures go into `--out` (or `$NANOPOS_EXAMPLES_OUT`; default a new temporary folder), never
# into the repository. `--quick` (or `NANOPOS_EXAMPLES_QUICK=1`) uses coarser grids.

# %%
import argparse
import os
import tempfile
from pathlib import Path

import numpy as np

from nanopos.flexure import analysis as A
from nanopos.flexure import library as LIB
from nanopos.flexure import plots as FP
from nanopos.plotting import save_figure

ap = argparse.ArgumentParser(description="XY mechanism: modes and NMP zeros")
ap.add_argument("--out", type=Path, default=os.environ.get("NANOPOS_EXAMPLES_OUT"), help="folder for the figures")
ap.add_argument("--quick", action="store_true", default=os.environ.get("NANOPOS_EXAMPLES_QUICK") == "1",
                help="coarser grids (tests, docs build)")
args, _ = ap.parse_known_args()          # parse_known_args: also runs as a notebook
OUT = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix="nanopos-xy-"))
OUT.mkdir(parents=True, exist_ok=True)
N_GRID = 21 if args.quick else 101
BAND_HZ = (100.0, 200.0)                 # where the intermediate-stage modes are

# %% [markdown]
# ## The mechanism and its modes at the centre

# %%
desc = LIB.description("xy")
print(f"XY mechanism: {len(desc['stage'])} stages; inputs {[i['name'] for i in desc['input']]}, "
      f"outputs {[o['name'] for o in desc['output']]}")
fm0 = A.model("xy", y_op=0.0)
f_modes, _ = A.modes(fm0.lin)
print("modes at the centre [Hz]:", ", ".join(f"{f:.1f}" for f in f_modes[0][:8]))
save_figure(FP.mode_shapes_figure(fm0, max_modes=6), OUT / "xy_modes.png", overwrite=True)

# %% [markdown]
# ## Zeros of X1/Fx over the Y operating point
#
# `linear_models` linearises the mechanism at many operating points in one batched call;
# `zeros_mu` returns the zeros in `mu = s^2` and `nmp_summary` counts the NMP pairs in the
# band, with the margin |Re z|/|z| of the worst one and the stiffness-proportional damping
# `D = beta K` that would make the transfer function minimum phase.

# %%
y_ops = np.linspace(0.0, 5e-3, N_GRID)
cm = A.compile_description("xy")
fm = A.linear_models(cm, y_ops)
b, c = fm.siso("Fx", "X1")
mu = A.zeros_mu(fm.lin, b, c)
nmp = A.nmp_summary(mu, BAND_HZ)
for y, n, m, beta in zip(y_ops[:: max(1, N_GRID // 5)], nmp.nmp_pairs[:: max(1, N_GRID // 5)],
                         nmp.nmp_margin[:: max(1, N_GRID // 5)], nmp.damping_to_min_phase[:: max(1, N_GRID // 5)]):
    print(f"  y = {y * 1e3:4.2f} mm: NMP pairs {int(n)}, margin {m:.2e}, damping to minimum phase beta = {beta:.2e} s")
y_nmp = A.nmp_threshold("xy", {}, 5e-3, n_grid=N_GRID, band_hz=BAND_HZ, input="Fx", output="X1")
print(f"first NMP pair of X1/Fx at y = {y_nmp * 1e3:.3f} mm" if np.isfinite(y_nmp)
      else "X1/Fx is minimum phase over 0..5 mm")

# %% [markdown]
# ## Zero loci: operating point and a mass deviation of stage 2
#
# A few percent of extra mass on one intermediate stage moves the zero pair across the
# imaginary axis (the thesis' Monte Carlo of §4.3 asks how often manufacturing does that).

# %%
vals_y, z_y = A.zero_locus("xy", "y_op", y_ops, input="Fx", output="X1")
devs = np.linspace(-10.0, 10.0, N_GRID)
vals_m, z_m = A.zero_locus("xy", "mass_dev", devs, y_op=3e-3, stage="2", input="Fx", output="X1")
fig = FP.zero_locus_figure([("X1/Fx zeros vs operating point y [m]", vals_y, z_y),
                            ("X1/Fx zeros vs mass deviation of stage 2 [%] at y = 3 mm", vals_m, z_m)],
                           title="XY mechanism: zeros between 100 and 200 Hz")
save_figure(fig, OUT / "xy_zero_loci.png", overwrite=True)


def nmp_pairs(z: np.ndarray) -> np.ndarray:
    """Right-half-plane zeros with 100 Hz < |z|/2pi < 200 Hz and Im z > 0, per row."""
    fz = np.abs(z) / (2 * np.pi)
    return np.sum(np.isfinite(z) & (z.real > 0) & (z.imag > 0) & (fz > BAND_HZ[0]) & (fz < BAND_HZ[1]), axis=1)


n_m = nmp_pairs(z_m)
print("at y = 3 mm, NMP pairs vs mass deviation of stage 2: "
      + ", ".join(f"{d:+.0f} %: {int(n)}" for d, n in list(zip(vals_m, n_m))[:: max(1, N_GRID // 5)]))

# %% [markdown]
# ## Bode plot of X1/Fx at the centre and at 3 mm

# %%
f_hz = np.logspace(1, np.log10(400.0), 400 if args.quick else 2000)
fm2 = A.linear_models(cm, np.array([0.0, 3e-3]))
G = A.frequency_response(fm2.lin, *fm2.siso("Fx", "X1"), f_hz, beta=1e-6)
curves = [{"y_op_m": y, "magnitude_m_per_n": np.abs(g), "phase_deg": np.degrees(np.unwrap(np.angle(g)))}
          for y, g in zip((0.0, 3e-3), G)]
save_figure(FP.bode_figure(f_hz, curves, title="XY mechanism: X1/Fx [m/N]"), OUT / "xy_bode.png", overwrite=True)
print(f"figures in {OUT}: {', '.join(sorted(p.name for p in OUT.glob('*.png')))}")
