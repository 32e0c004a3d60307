"""Controllers redesigned for the thesis' targets on the twins' measured FRFs (issue 12, item 6).

The producer (src/nanopos/reproduce/producers/redesign.py) runs once for the module; the loops are
re-checked here by an independent route (python-control's Tustin discretisation of the designed
controller evaluated on the unit circle, crossings found by interpolation on the FRF lines).
"""

import json
import math

import control
import numpy as np
import pytest
import scipy.signal as sps

from nanopos.control import shaping as sh
from nanopos.reproduce import registry
from nanopos.reproduce.producers import redesign as rd
from nanopos.reproduce.registry import Claim, ProducerContext, load_catalog

FS = 10_000.0
STAGE = {s.key: s for s in rd.STAGES}


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("redesign")
    claims = {cid: Claim.from_spec(s) for cid, s in load_catalog().items() if s.chapter in ("ch3", "ch5")}
    ctx = ProducerContext(claims, out, "redesign", rd.CHAPTERS, selected={"ch3", "ch5"})
    rd.produce(ctx)
    return ctx, claims, out


@pytest.fixture(scope="module")
def nums(run):
    return run[0].extra["redesign"]


def _controller(design: dict) -> sh.Controller:
    blocks = tuple(sh.Block.make(b["kind"], **{k: v for k, v in b.items() if k != "kind"}) for b in design["blocks"])
    return sh.Controller(blocks, design["gain_v_per_m"])


def _sampled_loop(key: str, design: dict):
    """(f, L) of the designed controller on a fresh measurement of the same FRF (seed 0 again)."""
    data, _ = rd.measure_frf(STAGE[key])
    f = data.frf.f_hz
    Cd = control.sample_system(_controller(design).ss(), 1 / FS, "tustin")
    c = np.ravel(Cd(np.exp(2j * np.pi * f / FS)))
    return f, data.frf.response * c


def _margins(f, L, fc):
    """Phase margin at the gain crossover nearest ``fc`` and the gain margin nearest 0 dB (interpolated)."""
    lm = np.log(np.abs(L))
    i = np.flatnonzero(np.sign(lm[:-1]) != np.sign(lm[1:]))
    t = lm[i] / (lm[i] - lm[i + 1])
    fx = f[i] * (f[i + 1] / f[i]) ** t
    k = int(np.argmin(np.abs(fx - fc)))
    Lx = L[i[k]] + t[k] * (L[i[k] + 1] - L[i[k]])
    pm = 180.0 + math.degrees(np.angle(Lx))
    im = L.imag
    j = np.flatnonzero((np.sign(im[:-1]) != np.sign(im[1:])) & (L.real[:-1] < 0))
    Ly = L[j] + im[j] / (im[j] - im[j + 1]) * (L[j + 1] - L[j])
    gms = -20 * np.log10(np.abs(Ly[Ly.real < 0]))
    return fx[k], pm, float(gms[np.argmin(np.abs(gms))])


# --------------------------------------------------------------------------- the designed loops
@pytest.mark.parametrize("key", ["single_axis", "xy"])
def test_designed_loop_meets_the_targets_on_the_sampled_loop(nums, key):
    s, n = STAGE[key], nums[key]
    assert n["controller"]["met"] and not n["controller"]["violations"]
    d = n["designed"]["loop"]
    assert d["gain_crossover_hz"] == pytest.approx(s.crossover_hz, rel=0.02)
    assert d["phase_margin_deg"] == pytest.approx(s.phase_margin_deg, abs=1.0)
    assert d["closed_loop_stable"] is True
    if s.min_gain_margin_db is not None:
        assert d["gain_margin_db"] >= s.min_gain_margin_db
    # independently: python-control's Tustin controller on a fresh measurement of the FRF
    fc, pm, gm = _margins(*_sampled_loop(key, n["controller"]["design"]), s.crossover_hz)
    assert fc == pytest.approx(s.crossover_hz, rel=0.02)
    assert pm == pytest.approx(s.phase_margin_deg, abs=1.0)
    assert gm == pytest.approx(d["gain_margin_db"], abs=0.2)
    if s.min_gain_margin_db is not None:
        assert gm >= s.min_gain_margin_db


def test_single_axis_design_has_the_margins_eq_3_2_lacks_on_the_same_frf(nums):
    d, t = nums["single_axis"]["designed"]["loop"], nums["single_axis"]["thesis"]["loop"]
    # Eq. (3.2) on the twin's FRF misses all three targets; the design meets them
    assert t["gain_margin_db"] < 9.0 < d["gain_margin_db"]
    assert t["phase_margin_deg"] < 43.0 - 10.0
    assert abs(t["gain_crossover_hz"] / 240.0 - 1) > 0.1
    assert d["s_peak_db"] < t["s_peak_db"] - 6.0
    assert d["disk_gain_margin_db"] > t["disk_gain_margin_db"]


def test_xy_design_is_the_lowest_s_peak_one_and_keeps_more_gain_margin_than_c_yy(nums):
    d, t = nums["xy"]["designed"]["loop"], nums["xy"]["thesis"]["loop"]
    # shape keeps the candidate with the lowest |S| peak among those meeting the targets; with the
    # rounding-level phase shortfall of the solved leads counted as met, that one beats C_yy here
    assert d["s_peak_db"] < t["s_peak_db"]
    assert d["gain_margin_db"] > t["gain_margin_db"]


# --------------------------------------------------------------------------- ILC criterion
def test_ilc_criterion_follows_the_loops(nums):
    sa, xy = nums["single_axis"], nums["xy"]
    # the thesis' single-axis ILC (0.5 z^6, Q 5th 500 Hz) diverges on Eq. (3.2)'s twin loop, not on the design's
    assert sa["thesis"]["ilc"]["max"] > 1.0 and sa["thesis"]["ilc"]["exit_hz"] is not None
    assert sa["designed"]["ilc"]["max"] < 1.0 and sa["designed"]["ilc"]["exit_hz"] is None
    # ZPETC inverts each loop's model: 1 - lambda at low frequency, both monotonic
    for name in ("designed", "thesis"):
        assert 0.5 <= xy[name]["ilc"]["max"] < 1.0 and xy[name]["ilc"]["monotonic"]


def test_single_axis_ilc_criterion_by_hand(nums):
    """max|Q(1 - 0.5 e^{j6wT} T)| with Q = |butter(5, 500 Hz)|^2 on the same lines, computed directly."""
    f, L = _sampled_loop("single_axis", nums["single_axis"]["controller"]["design"])
    z, p, k = sps.butter(5, 500.0, fs=FS, output="zpk")
    q = np.abs(sps.freqz_zpk(z, p, k, worN=f, fs=FS)[1]) ** 2
    crit = np.abs(q * (1 - 0.5 * np.exp(2j * np.pi * f * 6 / FS) * L / (1 + L)))
    assert float(np.max(crit)) == pytest.approx(nums["single_axis"]["designed"]["ilc"]["max"], abs=5e-3)


# --------------------------------------------------------------------------- the twin runs
@pytest.mark.parametrize("key, rel", [("single_axis", 0.05), ("xy", 0.2)])
def test_twin_tracking_follows_the_measured_loop(nums, key, rel):
    """The twin's steady tracking error is the FRF loop's linear prediction (|S|·r, or R·(1 - |T|) for the circle).

    The circle's radial error R·(1 - |T|) ~ R·Re(1/L) hangs on the phase of L at 1 Hz, the chirp's band edge,
    where the FRF is about 1 deg off the twin's model: the prediction is ~13 % high there, hence 20 %.
    """
    for name in ("designed", "thesis"):
        tr = nums[key][name]["twin"]["tracking"]
        assert tr["rms_error_m"] == pytest.approx(tr["frf_prediction_m"], rel=rel), name
    d, t = (nums[key][n]["twin"]["tracking"]["rms_error_m"] for n in ("designed", "thesis"))
    assert d < t


def test_single_axis_design_tracks_and_holds_better_than_eq_3_2(nums):
    d, t = nums["single_axis"]["designed"]["twin"], nums["single_axis"]["thesis"]["twin"]
    assert d["tracking"]["rms_error_m"] < 0.7 * t["tracking"]["rms_error_m"]
    # the 16 dB |S| peak of Eq. (3.2) on this plant amplifies the sensor noise that the hold measures
    assert d["hold_noise_rms_m"] < t["hold_noise_rms_m"]
    assert all(math.isfinite(x["hold_noise_rms_m"]) and x["hold_noise_rms_m"] > 0 for x in (d, t))


# --------------------------------------------------------------------------- the report
def test_producer_writes_four_figures_with_the_numbers_and_no_claim(run, nums):
    ctx, claims, out = run
    by_name = {f.name: f for f in ctx.figures}
    assert set(by_name) == {n for pair in rd.FIGURES.values() for n in pair}
    for s in rd.STAGES:
        loop_name, perf_name = rd.FIGURES[s.key]
        assert by_name[loop_name].chapter == by_name[perf_name].chapter == s.chapter
        for name in (loop_name, perf_name):
            assert (out / by_name[name].path).stat().st_size > 10_000
            assert "not a thesis claim" in by_name[name].caption
        n = nums[s.key]
        cap = by_name[loop_name].caption
        for x in ("designed", "thesis"):
            m = n[x]["loop"]
            assert f"PM {m['phase_margin_deg']:.1f}° at {m['gain_crossover_hz']:.1f} Hz" in cap
            assert f"GM {m['gain_margin_db']:.1f} dB" in cap
        assert s.thesis_controller in cap and n["controller"]["describe"] in cap
        perf = by_name[perf_name].caption
        for x in ("designed", "thesis"):
            assert f"max|Q(1−LT)| {n[x]['ilc']['max']:.3f}" in perf
            assert f"hold noise {n[x]['twin']['hold_noise_rms_m'] * 1e9:.2f} nm" in perf
    assert all(c.status == "not-implemented" and c.computed is None for c in claims.values())
    json.dumps(nums)                        # JSON-ready, as ctx.extra is meant to be
    assert not any("redesign" in cid for cid in load_catalog())


def test_producer_is_discovered_and_skips_other_chapters(tmp_path):
    info = {p.name: p for p in registry.producers()}["redesign"]
    assert info.chapters == ("ch3", "ch5")
    ctx = ProducerContext({}, tmp_path, "redesign", rd.CHAPTERS, selected={"ch4"})
    rd.produce(ctx)
    assert not ctx.figures and "redesign" not in ctx.extra and not (tmp_path / "figures").exists()


def test_shape_counts_a_rounding_level_phase_shortfall_as_met():
    """The leads are solved for exactly the target phase; 1e-14 deg short must not lose to a worse design."""
    t = sh.ShapeTargets(70.0, 37.0)
    a = {"phase_margin_deg": 37.0 - 1e-13, "gain_margin_db": 8.0, "s_peak_db": 4.8, "hf_gain_db": 0.0}
    assert sh._penalty(a, t) == 0.0
    assert sh._penalty({**a, "phase_margin_deg": 36.9}, t) > 0.0
    assert sh._penalty({**a, "closed_loop_stable": False}, t) == 10.0
