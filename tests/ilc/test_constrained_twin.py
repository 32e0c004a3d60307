"""Constrained ILC on the single-axis twin, triangle scan (issue 13 item 2, producer ``constrained_ilc``).

The producer's core at short settings (5 iterations instead of 15): the thesis' law exceeds a limit
(and a twin with ``on_limit="raise"`` stops the library's runner at the same iteration), the
constrained law stays inside every limit on every sample of every twin record (re-checked here
from the samples against the system file, independently of the producer's own check), and its RMS
error decreases over the iterations.
"""

import math
import warnings

import numpy as np
import pytest

from nanopos.reproduce.producers import constrained_ilc as C

ITER = 5


@pytest.fixture(scope="module")
def runs():
    ref = C.reference().x
    return ref, {"plain": C.run_scan("plain", ref, ITER),
                 "constrained": C.run_scan("constrained", ref, ITER, keep=True)}


def test_plain_law_exceeds_a_limit(runs):
    _, r = runs
    p = r["plain"]
    assert p.trip_iteration is not None and p.trip_iteration >= 1      # iteration 0 (u = 0) is inside the limits
    assert p.trip["record"] == "switch"                                 # the first period after the input change
    assert any("25 V supply" in m for m in p.trip["twin_report"])
    assert p.trip["peak_command_v"] > C.system_limits()["command_v"]


def test_runner_with_raising_twin_stops_plain_law_at_the_same_iteration(runs):
    from nanopos.control.ilc import experiments as X
    from nanopos.control.ilc.runner import IlcRun
    from nanopos.sim.ilc_experiments import make_rig

    ref, r = runs
    rig = make_rig("single-axis", "twin", 0, X.reconciling_loop_gain_factor(), on_limit="raise")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = IlcRun(rig, X.single_axis_law("classical"), ref, ITER, fade_in=True, trial_mode="settle",
                     settle_periods=C.SETTLE_PERIODS, diverge_after=None).run()
    assert res.stop_reason == "actuator-limit"
    assert res.iterations == r["plain"].trip_iteration
    np.testing.assert_allclose(res.rms_error, r["plain"].rms_m[: res.iterations], rtol=1e-9)


def test_constrained_law_inside_every_limit_on_every_sample(runs):
    from nanopos.system import load_system

    ref, r = runs
    c = r["constrained"]
    s = load_system("single-axis")
    supply, gain = s.limits["voltage"], abs(s.electronics["amplifier_gain"])
    power, res = s.limits["power"], s.axes[0].actuator["resistance"]
    tr = c.traces
    n_rec = 1 + ITER * (C.SETTLE_PERIODS + 1)               # faded-in period, then settle + recorded periods
    assert tr["command_v"].shape == (n_rec, ref.size) == tr["current_a"].shape == tr["position_m"].shape
    assert len(c.records) == n_rec
    assert np.max(np.abs(tr["command_v"])) <= supply / gain              # the rail, referred to the command
    assert np.max(np.abs(tr["command_v"])) < s.electronics["dac_range"]
    assert np.max(np.abs(tr["voltage_v"])) <= supply
    assert np.max(np.abs(tr["current_a"])) <= math.sqrt(power / res)     # 20 W on every sample
    assert np.max(tr["power_w"]) <= power and np.max(np.mean(tr["power_w"], axis=1)) <= power
    assert np.max(np.abs(tr["position_m"])) <= s.limits["stroke"]
    for rec in c.records:                                                # the twin's own limit report
        pk = rec["peaks"]
        assert pk["exceeded"] == [] and pk["dac_saturated_samples"] == 0 and pk["supply_saturated_samples"] == 0
    assert c.trip is None and c.trip_iteration is None
    assert min(c.worst_margins(C.system_limits()).values()) > 0


def test_constrained_rms_error_decreases(runs):
    _, r = runs
    rms = np.asarray(r["constrained"].rms_m)
    assert rms.size == ITER
    assert np.all(np.diff(rms) < 0)
    assert rms[-1] < 0.75 * rms[0]
    assert all(0 < a <= 1 for a in r["constrained"].alpha)


def test_switch_fraction_keeps_the_modelled_switch_period_inside_the_limits():
    from types import SimpleNamespace

    from nanopos.control.ilc.constrained import IlcConstraints, switch_fraction

    n = 200
    h = np.zeros(n)
    h[0], h[1] = 2.0, -1.0                     # a path with a high-frequency gain
    paths = SimpleNamespace(impulse=lambda name, m, periodic: h[:m])
    rec = SimpleNamespace(u=np.full(n, 3.0), current=np.zeros(n), y=np.zeros(n))
    lim = IlcConstraints(command_max_v=5.0)
    u_k, u_qp = np.zeros(n), np.full(n, 4.0)   # step of 4 at t = 0: 3 + 2*4 = 11 > 5 unless alpha <= 0.25
    a = switch_fraction(u_k, u_qp, paths, lim, command_v=rec.u, current_a=rec.current, position_m=rec.y)
    assert a == pytest.approx(0.25)
    assert switch_fraction(u_k, u_k + 0.1, paths, lim, command_v=rec.u) == 1.0
    assert switch_fraction(u_k, u_qp, paths, lim, command_v=np.full(n, 6.0)) == 0.0
    assert switch_fraction(u_k, u_qp, paths, lim) == 1.0          # nothing measured: nothing checked
