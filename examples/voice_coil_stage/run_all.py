"""The example voice-coil stage end to end: design -> modes/NMP -> plant -> loop -> twin ->
identification -> ILC -> offline ILC update from a recorded log.

    python examples/voice_coil_stage/run_all.py --out OUT_DIR [--quick] [--system stage.toml]

Everything it writes goes under ``--out`` (figures, the identified model, the ILC log, the
recorded trial, the ILC config, u_next, summary.json).  It prints a summary; the last line is
one JSON object with the key numbers.  ``--quick`` shortens the twin and identification runs
(for the test suite).  See README.md beside this file.
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent

# Bearing design figures the system file has no key for (nanopos.flexure.bearing.dp_bearing
# needs them besides the beam geometry of dp_flexure.toml):
BEARING_EXTRAS = {
    "shear_modulus": (26.0e9, "Pa", "Al 6061-T6 handbook value"),
    "yield_strength": (276.0e6, "Pa", "Al 6061-T6 handbook value"),
    "beam_spacing": (20.0e-3, "m", "assumption: 20 mm between the two beams of each PFM"),
    "design_safety": (4.0, "-", "assumption: safety factor 4 against yield (as the thesis' bearing)"),
    "negative_stiffness": (0.0, "N/m", "assumption: a moving-coil voice coil has no magnetic negative stiffness"),
}
# ILC design (L: ZPETC of the sampled closed loop with its one-sample delay; Q: zero-phase Butterworth)
ILC = {"gain": 0.6, "q_order": 4, "q_cutoff_hz": 150.0, "amplitude_m": 0.5e-3, "frequency_hz": 10.0}
# the offline update's fallback when the CLI's [learning] loop does not take a system file
FALLBACK = {"kind": "phase-lead", "gain": 0.3, "lead_samples": 3}


def say(msg: str = "") -> None:
    print(msg, flush=True)


def fmt(x: float, unit: str = "", digits: int = 4) -> str:
    return f"{x:.{digits}g} {unit}".rstrip()


# ------------------------------------------------------------------------------ steps
def step_design(s, out: dict) -> dict:
    """Flexure stiffness / natural frequency (DP bearing formulas and the builder), actuator at the limits."""
    from nanopos.flexure import analysis as FA
    from nanopos.flexure import bearing as B
    from nanopos.flexure import library as LIB

    ax = s.axis(0)
    act, fl = ax.actuator, ax.flexure
    desc = LIB.description(fl.mechanism, fl.thickness)
    beam = desc["beam"]
    masses = {st["name"]: st["mass"] for st in desc["stage"]}
    stroke = s.limits["stroke"]
    ex = {k: v[0] for k, v in BEARING_EXTRAS.items()}
    b = B.dp_bearing(beam["thickness"], beam["height"], beam["length"], ex["beam_spacing"],
                     youngs_modulus=beam["youngs_modulus"], shear_modulus=ex["shear_modulus"],
                     yield_strength=ex["yield_strength"], stroke=stroke, design_safety=ex["design_safety"],
                     stage_mass=masses["stage"] - act["moving_mass"], moving_mass=act["moving_mass"],
                     secondary_mass=masses["a"], negative_stiffness=ex["negative_stiffness"])
    # the builder's static stiffness at the centre: 1 / (c K^-1 b)
    fm = FA.model(fl.mechanism, 0.0, thickness=fl.thickness)
    bb, cc = (v[0] for v in fm.siso(fl.input, fl.output))
    k_builder = 1.0 / float(cc @ np.linalg.solve(fm.lin.K[0], bb))
    kt, R = act["force_constant"], act["resistance"]
    f_stroke = b.motion_stiffness * stroke
    i_stroke = f_stroke / kt
    i_peak = act["peak_force"] / kt
    w0 = 2 * math.pi * ILC["frequency_hz"]
    f_sine = abs(b.motion_stiffness - b.moving_mass * w0 ** 2) * ILC["amplitude_m"]
    d = {"beam_thickness_m": beam["thickness"], "beam_length_m": beam["length"], "beam_width_m": beam["height"],
         "k_dp_formula_n_per_m": b.motion_stiffness, "k_builder_n_per_m": k_builder,
         "natural_frequency_hz": b.natural_frequency, "moving_mass_kg": b.moving_mass,
         "beam_stress_at_stroke_pa": b.max_beam_stress, "yield_safety_at_stroke": b.safety_factor,
         "stroke_at_design_safety_m": b.stroke_at_design_safety,
         "offaxis_x_stiffness_n_per_m": b.offaxis_x_stiffness, "offaxis_z_stiffness_n_per_m": b.offaxis_z_stiffness,
         "force_at_stroke_n": f_stroke, "current_at_stroke_a": i_stroke, "power_at_stroke_w": i_stroke ** 2 * R,
         "voltage_at_stroke_v": i_stroke * R, "peak_current_a": i_peak, "peak_force_n": act["peak_force"],
         "force_ilc_sine_n": f_sine}
    say("1. design")
    say(f"   DP flexure: 8 beams {beam['length'] * 1e3:g} x {beam['thickness'] * 1e3:g} x {beam['height'] * 1e3:g} mm, "
        f"E = {beam['youngs_modulus'] / 1e9:g} GPa")
    say(f"   motion stiffness 24 EI/L^3 = {fmt(b.motion_stiffness, 'N/m')} (bearing formulas), "
        f"{fmt(k_builder, 'N/m')} (mechanism builder)")
    say(f"   natural frequency {fmt(b.natural_frequency, 'Hz')} with {fmt(b.moving_mass * 1e3, 'g')} effective mass; "
        f"beam stress at +-{stroke * 1e3:g} mm {fmt(b.max_beam_stress / 1e6, 'MPa')} (safety {b.safety_factor:.1f}; "
        f"stroke at safety {ex['design_safety']:g}: +-{b.stroke_at_design_safety * 1e3:.2f} mm)")
    say(f"   off-axis stiffness at the stroke: X {fmt(b.offaxis_x_stiffness, 'N/m')}, Z {fmt(b.offaxis_z_stiffness, 'N/m')}")
    say(f"   actuator at the stroke: {fmt(f_stroke, 'N')} = {fmt(i_stroke, 'A')}, {fmt(i_stroke ** 2 * R, 'W')} "
        f"(rating {s.limits['power']:g} W), {fmt(i_stroke * R, 'V')} static; peak force {act['peak_force']:g} N = "
        f"{i_peak:g} A")
    out["design"] = d
    return d


def step_modes(s, out: dict) -> dict:
    """Modes and the NMP check of the mechanism over the stroke."""
    from nanopos.flexure import analysis as FA

    ax = s.axis(0)
    fl = ax.flexure
    stroke = s.limits["stroke"]
    ops = [0.0, 0.5 * stroke, stroke]
    rows = []
    say("2. modes and NMP check (mechanism builder, input %s -> output %s)" % (fl.input, fl.output))
    for y in ops:
        fm = FA.model(fl.mechanism, y, thickness=fl.thickness)
        a = FA.analyse(fm, fl.input, fl.output, band_hz=(1.0, 0.5 * s.rate_hz))
        modes = a["modes_hz"][0]
        rows.append({"y_op_m": y, "modes_hz": [float(m) for m in modes[:4]],
                     "nmp_pairs": int(a["nmp"].nmp_pairs_total[0]), "nmp_real": int(a["nmp"].nmp_real[0]),
                     "complex_zeros_possible": bool(a["screen_possible"][0])})
        say(f"   y = {y * 1e3:4.2f} mm: modes {', '.join(f'{m:.1f}' for m in modes[:4])} Hz; "
            f"NMP complex pairs {rows[-1]['nmp_pairs']}, real NMP zeros {rows[-1]['nmp_real']}")
    thr = FA.nmp_threshold(fl.mechanism, {}, stroke, n_grid=21, input=fl.input, output=fl.output,
                           thickness=fl.thickness, band_hz=(1.0, 0.5 * s.rate_hz))
    mp = math.isnan(thr)
    say(f"   minimum phase over 0..{stroke * 1e3:g} mm: {'yes' if mp else f'no (NMP from {thr * 1e3:.3g} mm)'} "
        "(actuator and encoder on the same stage: collocated)")
    d = {"operating_points": rows, "minimum_phase_over_stroke": mp, "first_mode_hz": rows[0]["modes_hz"][0]}
    out["modes"] = d
    return d


def step_plant(s, out: dict):
    import control

    from nanopos.plant import compose

    P = compose.physics_plant(s)
    dc = float(np.real(control.dcgain(P)))
    say("3. plant (physics: current amplifier + DP mechanism at the operating point)")
    say(f"   P(s): {P.nstates} states, DC gain {fmt(dc * 1e6, 'um/V')}; "
        f"|P(j2pi 120 Hz)| = {fmt(abs(P(2j * math.pi * 120)) * 1e6, 'um/V')}")
    out["plant"] = {"states": int(P.nstates), "dc_gain_m_per_v": dc}
    return P


def step_loop(s, P, out: dict):
    import control

    from nanopos.control import analysis as CA
    from nanopos.plant import compose
    from nanopos.sim.sweep import loop_model

    C = compose.controller(s, form="ss")
    Lc = P * C
    Ld, T = loop_model(s, 0, "physics")
    mc = CA.loop_margins(Lc)
    md = CA.loop_margins(Ld)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        gm, pm, _, wpc, wgc, _ = control.stability_margins(Ld)
    ms_db, ms_hz = CA.peak_sensitivity(Ld)
    sbw = CA.sensitivity_bandwidth_hz(Ld)
    t3 = CA.level_crossings_hz(T, -3.0, direction="down")
    cl_bw = float(t3[0]) if len(t3) else float("nan")
    stable = CA.is_closed_loop_stable(Ld)
    gm_up = getattr(md, "upper_gain_margin_db", md.gain_margin_db)
    d = {"crossover_hz": md.gain_crossover_hz, "phase_margin_deg": md.phase_margin_deg,
         "gain_margin_db": gm_up, "phase_crossover_hz": getattr(md, "upper_phase_crossover_hz", md.phase_crossover_hz),
         "control_stability_margins": {"gain_margin_db": float(20 * np.log10(gm)) if gm > 0 and np.isfinite(gm) else float("inf"),
                                       "phase_margin_deg": float(pm), "crossover_hz": float(wgc / 2 / math.pi),
                                       "phase_crossover_hz": float(wpc / 2 / math.pi)},
         "continuous": {"crossover_hz": mc.gain_crossover_hz, "phase_margin_deg": mc.phase_margin_deg,
                        "gain_margin_db": getattr(mc, "upper_gain_margin_db", mc.gain_margin_db)},
         "peak_sensitivity_db": ms_db, "peak_sensitivity_hz": ms_hz, "sensitivity_bandwidth_hz": sbw,
         "closed_loop_bandwidth_hz": cl_bw, "stable": bool(stable)}
    say("4. loop analysis (sampled at %g kHz: ZOH plant, Tustin controller, %d-sample delay)"
        % (s.rate_hz / 1e3, int(s.loop["delay_samples"])))
    say(f"   crossover {md.gain_crossover_hz:.1f} Hz, PM {md.phase_margin_deg:.1f} deg, GM {gm_up:.1f} dB at "
        f"{d['phase_crossover_hz']:.0f} Hz (control.stability_margins: PM {pm:.1f} deg, GM "
        f"{d['control_stability_margins']['gain_margin_db']:.1f} dB)")
    say(f"   continuous loop: PM {mc.phase_margin_deg:.1f} deg (the sampling and the delay cost "
        f"{mc.phase_margin_deg - md.phase_margin_deg:.1f} deg); max|S| {ms_db:.1f} dB at {ms_hz:.0f} Hz; "
        f"|S| bandwidth {sbw:.1f} Hz; |T| -3 dB at {cl_bw:.0f} Hz")
    out["loop"] = d
    return C, Ld, T


def step_twin(s, quick: bool, seed: int, out: dict, figs: dict):
    from nanopos.sim import experiments as E
    from nanopos.sim.twin import StageTwin

    tw = StageTwin(s, seed=seed, on_limit="raise")
    step = E.Step(size=100e-6, n_steps=2, dwell=0.1 if quick else 0.25, rise_time=0.005).run(tw)
    tw.reset()
    sine = E.Sine(amplitude=ILC["amplitude_m"], frequency=ILC["frequency_hz"], periods=4 if quick else 10,
                  measure_periods=1, fade_s=0.2).run(tw)
    tw.reset()
    hold = E.Hold(duration=0.3 if quick else 1.0, settle=0.1).run(tw)
    d = {"step": step.metrics, "sine": sine.metrics, "hold": hold.metrics}
    say("5. twin (StageTwin: physics plant, DAC, amplifier noise/THD, encoder, delay, limits)")
    say(f"   100 um step (5 ms ramp): overshoot {step.metrics['overshoot_m'] * 1e6:.1f} um, settling (2 %) "
        f"{step.metrics['settling_time_s'] * 1e3:.1f} ms, peak power {step.metrics['peak_power_w']:.2f} W")
    say(f"   {ILC['amplitude_m'] * 1e3:g} mm {ILC['frequency_hz']:g} Hz sine: RMS error "
        f"{sine.metrics['rms_error_m'] * 1e6:.2f} um, peak {sine.metrics['peak_error_m'] * 1e6:.2f} um, "
        f"mean power {sine.metrics['window_mean_power_w']:.3f} W")
    say(f"   hold: noise {hold.metrics['noise_rms_m'] * 1e9:.2f} nm RMS (measured), "
        f"{hold.metrics['true_noise_rms_m'] * 1e9:.2f} nm RMS (true position)")
    out["twin"] = d
    figs["twin"] = (step, sine)
    return d


def step_identify(s, P, quick: bool, seed: int, outdir: Path, out: dict, figs: dict):
    import control

    from nanopos.identify import experiment as X
    from nanopos.identify import fit as FT
    from nanopos.identify.io import write_model_toml
    from nanopos.sim.twin import StageTwin

    tw = StageTwin(s, seed=seed + 1, on_limit="raise")

    def rig(u):
        tw.reset()
        return np.asarray(tw.run_open_loop(u), float)

    design = X.ChirpDesign(f_min=2.0, f_max=1000.0, period_s=1.0 if quick else 2.0, n_periods=2 if quick else 4,
                           n_skip=1, bound_m=200e-6, u_max=2.0)
    prior = lambda f: np.abs(P(2j * np.pi * np.asarray(f)))  # noqa: E731 - schedules the chirp amplitude only
    res = X.chirp_identification(rig, s.rate_hz, 0, 2, design, prior, None, "estimate", "sk")
    G = res.fit.tf
    dc_fit, dc_phys = float(np.real(control.dcgain(G))), float(np.real(control.dcgain(P)))
    mode_fit = FT.modal_table(res.fit.poles())
    cplx = [m for m in mode_fit if m["kind"] == "complex"]
    f_fit, z_fit = (cplx[0]["f_hz"], cplx[0]["zeta"]) if cplx else (float("nan"), float("nan"))
    # the physics plant's motion mode: its lowest lightly damped pole pair
    pp = np.asarray(control.poles(P))
    pp = pp[pp.imag > 0]
    pm = pp[np.argmin(np.abs(pp))]
    f_phys, z_phys = abs(pm) / (2 * math.pi), -pm.real / abs(pm)
    f = res.frf.f_hz
    mag_err_db = 20 * np.log10(np.abs(res.fit.response(f)) / np.abs(P(2j * np.pi * f)))
    expected_delay = (0.5 + int(s.loop["delay_samples"])) / s.rate_hz + 1 / (2 * math.pi * s.electronics["amplifier_bandwidth"])
    path = write_model_toml(outdir / "identified_plant.toml", res.fit, "fit", input="amplifier command",
                            output="position", source="run_all.py: chirp on the twin", overwrite=True,
                            extra={"band_hz": [design.f_min, design.f_max]})
    # the identified plant in the loop: same controller, margins
    from dataclasses import replace

    from nanopos.control import analysis as CA
    from nanopos.plant import compose
    from nanopos.system import FilterSpec

    s_id = replace(s, axes=(replace(s.axis(0), plant=FilterSpec(kind="model", file=str(path), name="fit")),))
    Pi = compose.axis_plant(s_id, 0, "identified")
    mi = CA.loop_margins(CA.sampled_loop(Pi, compose.controller(s_id, form="ss"), s.rate_hz, "tustin",
                                         int(s.loop["delay_samples"])))
    d = {"orders": list(res.fit.orders), "dc_gain_fit_m_per_v": dc_fit, "dc_gain_physics_m_per_v": dc_phys,
         "dc_gain_error_pct": 100 * (dc_fit / dc_phys - 1), "mode_fit_hz": f_fit, "mode_physics_hz": f_phys,
         "zeta_fit": z_fit, "zeta_physics": z_phys, "delay_fit_s": res.fit.delay_s,
         "delay_expected_s": expected_delay, "median_mag_error_vs_physics_db": float(np.median(np.abs(mag_err_db))),
         "max_mag_error_vs_physics_db": float(np.max(np.abs(mag_err_db))),
         "fit_report": res.report, "peak_displacement_m": res.peak_displacement_m, "model_file": str(path),
         "identified_loop": {"crossover_hz": mi.gain_crossover_hz, "phase_margin_deg": mi.phase_margin_deg}}
    say("6. identification on the twin (open-loop periodic chirp 2-1000 Hz, FRF, 0/2 fit + delay)")
    say(f"   fit: DC {fmt(dc_fit * 1e6, 'um/V')} vs physics {fmt(dc_phys * 1e6, 'um/V')} "
        f"({d['dc_gain_error_pct']:+.2f} %); mode {f_fit:.2f} Hz vs {f_phys:.2f} Hz, zeta {z_fit:.4f} vs {z_phys:.4f}")
    say(f"   delay {res.fit.delay_s * 1e3:.3f} ms (ZOH + computation delay + amplifier lag: "
        f"{expected_delay * 1e3:.3f} ms); |fit|/|physics| median {d['median_mag_error_vs_physics_db']:.3f} dB, "
        f"max {d['max_mag_error_vs_physics_db']:.2f} dB (the 213 Hz secondary-stage pair is not in a 0/2 model)")
    say(f"   loop with the identified plant: crossover {mi.gain_crossover_hz:.1f} Hz, PM {mi.phase_margin_deg:.1f} deg")
    out["identification"] = d
    figs["ident"] = res
    return d


def step_ilc(s, T, seed: int, iterations: int, outdir: Path, out: dict, figs: dict):
    from nanopos.control.ilc import analysis as IA
    from nanopos.control.ilc import filters as F
    from nanopos.control.ilc import update as U
    from nanopos.control.ilc.runner import IlcRun
    from nanopos.sim.sweep import reference_period
    from nanopos.sim.twin import StageTwin

    fs = s.rate_hz
    n = int(round(fs / ILC["frequency_hz"]))
    ref = reference_period("sine", ILC["amplitude_m"], n)
    L = F.zpetc(T, ILC["gain"])
    Q = F.butterworth_q(ILC["q_order"], ILC["q_cutoff_hz"], fs)
    conv = IA.convergence_criterion(T, L, Q)
    tw = StageTwin(s, seed=seed + 2, on_limit="raise")
    log = outdir / "ilc_log.h5"
    res = IlcRun(tw, U.ClassicalIlc(L, Q), ref, iterations, log=log, overwrite=True, warmup_iterations=1,
                 fade_in=True).run()
    pred = float(np.sqrt(np.mean(IA.converged_error(res_first_error(log), T, L, Q) ** 2)))
    d = {"learning": L.name, "q": Q.name, "criterion_max": conv.max_value, "iterations": int(res.iterations),
         "stop_reason": res.stop_reason, "rms_first_m": float(res.rms_error[0]), "rms_last_m": float(res.rms_error[-1]),
         "reduction_factor": float(res.rms_error[0] / res.rms_error[-1]), "predicted_converged_rms_m": pred,
         "rms_history_m": [float(x) for x in res.rms_error], "log": str(log), "samples_per_iteration": n}
    say(f"7. ILC on the twin ({ILC['amplitude_m'] * 1e3:g} mm {ILC['frequency_hz']:g} Hz sine, {n} samples/iteration; "
        f"L = ZPETC of T(z) x {ILC['gain']:g}, Q = {Q.name})")
    say(f"   max|Q(1-LT)| = {conv.max_value:.3f} (< 1: monotonic convergence); RMS error "
        f"{res.rms_error[0] * 1e9:.1f} nm -> {res.rms_error[-1] * 1e9:.2f} nm in {res.iterations} iterations "
        f"(x{d['reduction_factor']:.0f}); model prediction {pred * 1e9:.2f} nm; log {log.name}")
    out["ilc"] = d
    figs["ilc"] = res
    return tw, ref, res, L, Q


def res_first_error(log: Path) -> np.ndarray:
    from nanopos.control.ilc.runner import read_log

    return np.asarray(read_log(log)["e"][0], float)


def _cli(args: list[str], cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "nanopos.cli.main", *args], cwd=cwd, capture_output=True,
                          text=True, timeout=300)


def _ilc_config(s, n: int, learning: dict) -> str:
    import tomli_w

    return tomli_w.dumps({"fs_hz": s.rate_hz, "n_samples": n, "law": "classical", "boundary": "periodic",
                          "learning": learning,
                          "robustness": {"kind": "butterworth", "order": ILC["q_order"],
                                         "cutoff_hz": ILC["q_cutoff_hz"]}})


def step_offline(s, system_path: Path, tw, ref, res, L, Q, outdir: Path, out: dict):
    """Write the last iteration as CSV, run ``nanopos ilc update`` on it, apply u_next on the twin."""
    from nanopos.control.ilc import filters as F
    from nanopos.control.ilc import update as U
    from nanopos.control.ilc.runner import read_log
    from nanopos.fileio import write_text_atomic
    import io as _io

    log = read_log(outdir / "ilc_log.h5")
    e, u = np.asarray(log["e"][-1], float), np.asarray(log["u"][-1], float)
    fs, n = s.rate_hz, e.size
    buf = _io.StringIO()
    buf.write(f"# fs_hz = {fs:.10g}\n# last iteration of {outdir.name}/ilc_log.h5 [s, m, m]\nt,e,u\n")
    np.savetxt(buf, np.column_stack([np.arange(n) / fs, e, u]), delimiter=",", fmt="%.12g")
    trial = write_text_atomic(outdir / "trial.csv", buf.getvalue())
    cfg = outdir / "ilc.toml"
    u_next_path = outdir / "u_next.csv"
    tried = []
    learning = {"kind": "zpetc", "gain": ILC["gain"], "loop": str(system_path)}
    write_text_atomic(cfg, _ilc_config(s, n, learning))
    args = ["ilc", "update", "--log", str(trial), "--config", str(cfg), "--out", str(u_next_path), "--force", "--json"]
    p = _cli(args, outdir)
    tried.append({"learning": learning, "rc": p.returncode, "stderr": p.stderr.strip()[-400:]})
    used = "zpetc (loop = the system file)"
    if p.returncode != 0:
        learning = dict(FALLBACK)
        write_text_atomic(cfg, _ilc_config(s, n, learning))
        p = _cli(args, outdir)
        tried.append({"learning": learning, "rc": p.returncode, "stderr": p.stderr.strip()[-400:]})
        used = "phase-lead (fallback: the CLI refused a system file as learning.loop)"
    if p.returncode != 0:
        raise SystemExit(f"nanopos ilc update failed (rc {p.returncode}): {p.stderr.strip()}")
    rows = [ln for ln in u_next_path.read_text().splitlines() if ln and not ln.startswith("#")]
    u_next = np.array([[float(v) for v in ln.split(",")] for ln in rows[1:]])[:, 1]
    # the same step in this process from the same config: a check of the CSV / CLI round trip
    from nanopos.control.ilc import io as IO

    u_cfg = IO.load_config(cfg).build_law().update([u], [e])
    roundtrip = float(np.max(np.abs(u_cfg - u_next)) / max(np.max(np.abs(u_cfg)), 1e-30))
    # and against this script's own learning filter (ZPETC of T(z) with the computation delay):
    # compare the learning increments u_next - Q u
    qu = Q.apply(u)                        # periodic, as the law applies it
    if learning["kind"] == "zpetc":
        u_here = U.ClassicalIlc(L, Q).update([u], [e])
    else:
        u_here = U.ClassicalIlc(F.phase_lead(learning["gain"], learning["lead_samples"], fs), Q).update([u], [e])
    inc_here, inc_cli = u_here - qu, u_next - qu
    diff = float(np.linalg.norm(inc_cli - inc_here) / max(np.linalg.norm(inc_here), 1e-30))
    # apply u_next on the twin (it continues from the logged run): the next iteration's error
    y = tw.run_iteration(ref, u_next)
    e_next = float(np.sqrt(np.mean((ref - y) ** 2)))
    d = {"learning_used": used, "attempts": tried, "u_next_rms_m": float(np.sqrt(np.mean(u_next ** 2))),
         "roundtrip_rel_diff": roundtrip, "increment_rel_diff_vs_delay_aware_L": diff, "rms_error_recorded_m": float(np.sqrt(np.mean(e ** 2))),
         "rms_error_after_u_next_m": e_next, "trial_csv": str(trial), "config": str(cfg), "u_next_csv": str(u_next_path)}
    say("8. offline update from the recorded log (nanopos ilc update --log trial.csv --config ilc.toml)")
    if len(tried) > 1:
        say(f"   learning.loop = system file refused: {tried[0]['stderr'].splitlines()[-1] if tried[0]['stderr'] else tried[0]['rc']}")
    say(f"   used {used}; u_next RMS {d['u_next_rms_m'] * 1e6:.3f} um; CLI vs in-process (same config) "
        f"{roundtrip:.1e} relative; its learning increment differs from this script's delay-aware L by "
        f"{100 * diff:.1f} %")
    say(f"   on the twin: RMS error {d['rms_error_recorded_m'] * 1e9:.2f} nm (recorded) -> "
        f"{e_next * 1e9:.2f} nm with u_next")
    out["offline_update"] = d
    return d


# ------------------------------------------------------------------------------ figures
def write_figures(s, P, figs: dict, outdir: Path) -> list[str]:
    from nanopos.plotting import bode_figure, plot_bode, save_figure

    files = []
    res = figs.get("ident")
    if res is not None:
        f = np.logspace(0, np.log10(1500), 600)
        fig, am, ap = bode_figure(f"{s.name}: plant [m/V]")
        plot_bode(am, ap, res.frf.response, res.frf.f_hz, "FRF on the twin", lw=0.6, color="0.6")
        plot_bode(am, ap, P(2j * np.pi * f), f, "physics (continuous, no sampling delay)", lw=1.2)
        plot_bode(am, ap, res.fit.response(f), f, "fit 0/2 x exp(-s tau) (tau: ZOH + delay + amplifier)", lw=1.0, ls="--")
        files.append(str(save_figure(fig, outdir / "plant_bode.png", overwrite=True)))
    if "twin" in figs:
        from matplotlib.figure import Figure

        step, sine = figs["twin"]
        fig = Figure(figsize=(6.4, 5.0), layout="constrained")
        a1, a2 = fig.subplots(2, 1)
        r = step.record
        a1.plot(r.t * 1e3, r.r * 1e6, label="reference")
        a1.plot(r.t * 1e3, r.y * 1e6, label="measured")
        a1.set_xlabel("time [ms]"), a1.set_ylabel("position [um]"), a1.legend(fontsize=8), a1.grid(alpha=0.3)
        r = sine.record
        a2.plot(r.t, r.error * 1e6)
        a2.set_xlabel("time [s]"), a2.set_ylabel("sine tracking error [um]"), a2.grid(alpha=0.3)
        files.append(str(save_figure(fig, outdir / "twin_step_sine.png", overwrite=True)))
    if "ilc" in figs:
        from matplotlib.figure import Figure

        res = figs["ilc"]
        fig = Figure(figsize=(6.4, 3.6), layout="constrained")
        ax = fig.subplots()
        ax.semilogy(np.arange(1, res.rms_error.size + 1), res.rms_error * 1e9, "o-")
        ax.set_xlabel("iteration"), ax.set_ylabel("RMS error [nm]"), ax.grid(True, which="both", alpha=0.3)
        ax.set_title(f"{s.name}: ILC on the twin")
        files.append(str(save_figure(fig, outdir / "ilc_convergence.png", overwrite=True)))
    return files


# ------------------------------------------------------------------------------ main
def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True, type=Path, help="folder for every file this script writes")
    ap.add_argument("--quick", action="store_true", help="short twin/identification runs (tests)")
    ap.add_argument("--system", type=Path, default=HERE / "stage.toml", help="the system file (default: stage.toml)")
    ap.add_argument("--seed", type=int, default=0, help="noise seed of the twins")
    ap.add_argument("--iterations", type=int, default=None, help="ILC iterations (default 15; 10 with --quick)")
    a = ap.parse_args(argv)

    import matplotlib

    matplotlib.use("Agg")
    from nanopos.errors import NanoposError
    from nanopos.system import load_system

    t0 = time.perf_counter()
    outdir = a.out.resolve()
    outdir.mkdir(parents=True, exist_ok=True)
    system_path = a.system.resolve()
    try:
        s = load_system(system_path)
        say(f"stage: {s.name} - {s.description}")
        say(f"system file: {system_path}")
        out: dict = {"system": s.name, "system_file": str(system_path), "quick": bool(a.quick)}
        figs: dict = {}
        step_design(s, out)
        step_modes(s, out)
        P = step_plant(s, out)
        C, Ld, T = step_loop(s, P, out)
        step_twin(s, a.quick, a.seed, out, figs)
        step_identify(s, P, a.quick, a.seed, outdir, out, figs)
        iters = a.iterations or (10 if a.quick else 15)
        tw, ref, res, L, Q = step_ilc(s, T, a.seed, iters, outdir, out, figs)
        step_offline(s, system_path, tw, ref, res, L, Q, outdir, out)
        out["figures"] = write_figures(s, P, figs, outdir)
    except NanoposError as exc:
        print(f"run_all: error: {exc}", file=sys.stderr)
        return 1
    out["seconds"] = time.perf_counter() - t0
    from nanopos.fileio import write_text_atomic

    write_text_atomic(outdir / "summary.json", json.dumps(out, indent=2, default=float) + "\n")
    lp, idf, il, off = out["loop"], out["identification"], out["ilc"], out["offline_update"]
    key = {"crossover_hz": round(lp["crossover_hz"], 2), "phase_margin_deg": round(lp["phase_margin_deg"], 2),
           "gain_margin_db": round(lp["gain_margin_db"], 2), "stiffness_n_per_m": round(out["design"]["k_dp_formula_n_per_m"], 1),
           "natural_frequency_hz": round(out["design"]["natural_frequency_hz"], 2),
           "minimum_phase": out["modes"]["minimum_phase_over_stroke"],
           "dc_gain_physics_m_per_v": idf["dc_gain_physics_m_per_v"], "dc_gain_fit_m_per_v": idf["dc_gain_fit_m_per_v"],
           "dc_gain_error_pct": round(idf["dc_gain_error_pct"], 3), "mode_fit_hz": round(idf["mode_fit_hz"], 3),
           "mode_physics_hz": round(idf["mode_physics_hz"], 3), "ilc_rms_first_m": il["rms_first_m"],
           "ilc_rms_last_m": il["rms_last_m"], "ilc_reduction_factor": round(il["reduction_factor"], 1),
           "ilc_iterations": il["iterations"], "offline_learning": off["learning_used"].split(" ")[0],
           "offline_rms_after_u_next_m": off["rms_error_after_u_next_m"], "seconds": round(out["seconds"], 2),
           "out": str(outdir)}
    say(f"done in {out['seconds']:.1f} s; files in {outdir}")
    print(json.dumps(key), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
