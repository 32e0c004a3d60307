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
# # The thesis single axis, from plant to ILC (Chapters III and V)
#
# The single-axis stage of Chapter III: a moving-magnet actuator on a double-parallelogram
# flexure bearing, 10 kHz digital loop, voltage-mode amplifier. This script follows the
# thesis' path:
#
# 1. the identified plant P(s) (Eq. 3.1) and the loop-shaped controller C(s) (Eq. 3.2);
# 2. the loop: margins of the continuous and of the sampled loop, sensitivity peak, bandwidths;
# 3. the digital twin: a step and a sine on the simulated rig;
# 4. iterative learning control (§3.4-3.5): the convergence criterion, then ILC iterations on
#    the twin for the 4 mm, 2 Hz sine.
#
#     python examples/thesis_single_axis.py [--out DIR] [--quick]
#
# Figures go into `--out` (or `$NANOPOS_EXAMPLES_OUT`; default a new temporary folder), never
# into the repository. `--quick` (or `NANOPOS_EXAMPLES_QUICK=1`) shortens the twin runs and
# the number of ILC iterations.

# %%
import argparse
import os
import tempfile
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

import nanopos
from nanopos.control import analysis as CA
from nanopos.control.ilc import analysis as IA
from nanopos.control.ilc import experiments as X
from nanopos.control.ilc import rig as R
from nanopos.plotting import bode_figure, magnitude_figure, plot_bode, save_figure
from nanopos.sim import experiments as E
from nanopos.sim.ilc_experiments import make_rig

ap = argparse.ArgumentParser(description="thesis single axis: plant -> loop -> twin -> ILC")
ap.add_argument("--out", type=Path, default=os.environ.get("NANOPOS_EXAMPLES_OUT"), help="folder for the figures")
ap.add_argument("--quick", action="store_true", default=os.environ.get("NANOPOS_EXAMPLES_QUICK") == "1",
                help="short runs (tests, docs build)")
args, _ = ap.parse_known_args()          # parse_known_args: also runs as a notebook
OUT = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix="nanopos-single-axis-"))
OUT.mkdir(parents=True, exist_ok=True)
ITERATIONS = 10 if args.quick else 40
FS = 10_000.0

# %% [markdown]
# ## 1. Plant and controller
#
# Everything is SI inside nanopos: P is in m/V, C in V/m (the printed models are in V -> um;
# `si=False` gives them as printed).

# %%
P = nanopos.single_axis_plant()          # Eq. (3.1) [m/V]
C = nanopos.single_axis_controller()     # Eq. (3.2) [V/m]
L = P * C
print(f"P(s): {len(np.atleast_1d(P.poles()))} poles, DC gain {abs(P(0)) * 1e3:.3g} mm/V")

# %% [markdown]
# ## 2. The loop: continuous and sampled
#
# `loop_margins` lists every crossing and reports the worst margins; `sampled_loop` puts the
# plant behind a zero-order hold, the controller through Tustin, and the computation delay of
# the system file (`[loop] delay_samples`) into the loop.

# %%
m = nanopos.loop_margins(L)
system = nanopos.load_system("single-axis")   # the bundled system file of this stage
DELAY = int(system.loop["delay_samples"])     # computation delay of the rig's loop [samples]
Ld = nanopos.sampled_loop(P, C, FS, "tustin", DELAY)
md = nanopos.loop_margins(Ld)
ms_db, ms_hz = CA.peak_sensitivity(Ld)
print(f"continuous loop: crossover {m.gain_crossover_hz:.0f} Hz, PM {m.phase_margin_deg:.1f} deg, "
      f"GM {m.gain_margin_db:.1f} dB")
print(f"sampled loop (10 kHz, {DELAY}-sample delay): crossover {md.gain_crossover_hz:.0f} Hz, "
      f"PM {md.phase_margin_deg:.1f} deg, GM {md.gain_margin_db:.1f} dB; max|S| {ms_db:.1f} dB at {ms_hz:.0f} Hz")
k = X.reconciling_loop_gain_factor()
print(f"loop-gain factor that gives the thesis' reported 240 Hz crossover: k = {k:.3f} (docs/thesis-notes.md)")

f = np.logspace(0, np.log10(0.5 * FS), 800)
fig, am, aph = bode_figure("single axis: loop gain L = PC")
plot_bode(am, aph, CA.freqresp(L, f), f, "continuous P(s)C(s)")
plot_bode(am, aph, CA.freqresp(Ld, f), f, f"sampled at 10 kHz, {DELAY}-sample delay", ls="--")
save_figure(fig, OUT / "loop_bode.png", overwrite=True)
fig, ax = magnitude_figure("single axis: sensitivity and complementary sensitivity (sampled loop)")
for sys, name in ((CA.sensitivity(Ld), "S"), (CA.complementary_sensitivity(Ld), "T")):
    ax.semilogx(f, 20 * np.log10(np.abs(CA.freqresp(sys, f))), label=name)
ax.axhline(ms_db, color="0.5", lw=0.8, ls=":", label=f"max|S| = {ms_db:.1f} dB")
ax.legend()
save_figure(fig, OUT / "sensitivity.png", overwrite=True)

# %% [markdown]
# ## 3. The digital twin
#
# `SingleAxisTwin` runs the continuous plant (with K_t(x), reluctance force and amplifier
# distortion at `fidelity="full"`) under the 10 kHz controller, with DAC, encoder and noise.

# %%
twin = nanopos.SingleAxisTwin(seed=0, fidelity="full")
step = E.Step(size=100e-6, n_steps=2, dwell=0.1 if args.quick else 0.3, rise_time=0.005).run(twin)
twin.reset()
sine = E.Sine(amplitude=1e-3, frequency=2.0, periods=2 if args.quick else 5, measure_periods=1, fade_s=0.2).run(twin)
print(f"twin: 100 um step overshoot {step.metrics['overshoot_m'] * 1e6:.1f} um; "
      f"1 mm 2 Hz sine RMS error {sine.metrics['rms_error_m'] * 1e6:.2f} um")
fig = Figure(figsize=(6.4, 5.0), layout="constrained")
a1, a2 = fig.subplots(2, 1)
rec = step.record
a1.plot(rec.t * 1e3, rec.r * 1e6, label="reference")
a1.plot(rec.t * 1e3, rec.y * 1e6, label="measured")
a1.set(xlabel="time [ms]", ylabel="position [um]")
a1.legend(fontsize=8)
rec = sine.record
a2.plot(rec.t, rec.error * 1e6)
a2.set(xlabel="time [s]", ylabel="sine tracking error [um]")
for a in (a1, a2):
    a.grid(alpha=0.3)
save_figure(fig, OUT / "twin_step_sine.png", overwrite=True)

# %% [markdown]
# ## 4. Iterative learning control
#
# The §3.4 law: phase-lead learning `L = 0.5 z^6`, zero-phase 7th-order Butterworth Q at
# 400 Hz. On the printed loop the criterion max|Q(1-LT)| exceeds 1 (no monotonic convergence
# guaranteed); on the loop reconciled with the thesis' reported crossover (k above) it is below 1,
# and that is the loop the twin runs here.

# %%
law = X.single_axis_law()                       # ClassicalIlc(phase_lead(0.5, 6), butterworth_q(7, 400))
for factor, name in ((1.0, "printed loop"), (k, f"reconciled loop (k = {k:.3f})")):
    T, _, _ = R.single_axis_loop(FS, loop_gain_factor=factor)
    crit = IA.convergence_criterion(T, law.L, law.Q)
    print(f"ILC criterion on the {name}: max|Q(1-LT)| = {crit.max_value:.3f} at {crit.f_at_max_hz:.0f} Hz")
ref = X.sine_reference()                        # one period of the 4 mm, 2 Hz command
rig = make_rig("single-axis", "twin", seed=0, loop_gain_factor=k)
res = nanopos.IlcRun(rig, law, ref, ITERATIONS, warmup_iterations=1, fade_in=True, keep_history=True).run()
print(f"ILC on the twin: RMS error {res.rms_error[0] * 1e6:.2f} um -> {res.rms_error[-1] * 1e9:.1f} nm "
      f"in {res.iterations} iterations ({res.stop_reason})")

fig = Figure(figsize=(6.4, 6.0), layout="constrained")
a1, a2 = fig.subplots(2, 1)
a1.semilogy(np.arange(1, res.rms_error.size + 1), res.rms_error * 1e9, "o-")
a1.set(xlabel="iteration", ylabel="RMS error [nm]", title="ILC on the twin: 4 mm, 2 Hz sine")
a1.grid(True, which="both", alpha=0.3)
t = np.arange(ref.size) / FS
a2.plot(t, res.errors[0] * 1e6, label="iteration 1")
a2.plot(t, res.errors[-1] * 1e6, label=f"iteration {res.iterations}")
a2.set(xlabel="time [s]", ylabel="tracking error [um]")
a2.legend(fontsize=8)
a2.grid(alpha=0.3)
save_figure(fig, OUT / "ilc_convergence.png", overwrite=True)
print(f"figures in {OUT}: {', '.join(sorted(p.name for p in OUT.glob('*.png')))}")
