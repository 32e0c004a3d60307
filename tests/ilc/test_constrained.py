"""Constrained ILC (issue 13 item 2): the QP update keeps its limits and reduces to norm-optimal ILC."""

import subprocess
import sys
import warnings

import numpy as np
import pytest

from nanopos.control.ilc import constrained as K
from nanopos.control.ilc import rig as R
from nanopos.control.ilc import waveforms as W
from nanopos.control.ilc.update import NormOptimalIlc
from nanopos.errors import NanoposError

FS = 10_000.0


@pytest.fixture(scope="module")
def setup():
    paths = K.system_paths("single-axis", 0.63)
    ref = W.band_limited_triangle(20.0, 1.5e-3, None, 3e-3, FS).x          # 500 samples
    e = ref - paths.apply("output", ref, True)
    return paths, ref, e


def test_unconstrained_equals_norm_optimal(setup):
    paths, ref, e = setup
    u_k = 1e-7 * np.sin(2 * np.pi * np.arange(ref.size) / ref.size)
    res = K.constrained_step(u_k, e, paths, K.IlcConstraints(), input_weight=0.0, rate_weight=0.1, reference=ref)
    assert not res.any_active
    T = R.single_axis_loop(FS, 0.63)[0]
    u_no = NormOptimalIlc(T, FS, 0.0, 0.1).update([u_k], [e])
    assert np.max(np.abs(res.u_next - u_no)) <= 1e-6 * np.max(np.abs(u_no))


@pytest.mark.parametrize("periodic", [True])     # from rest: see the module docstring / report
def test_qp_satisfies_every_limit(setup, periodic):
    paths, ref, e = setup
    u0 = np.zeros(ref.size)
    free = K.constrained_step(u0, e, paths, K.IlcConstraints(), reference=ref).u_next
    e = ref - paths.apply("output", ref, periodic)          # the error of a trial with that boundary
    v_free = paths.offsets(ref, True)["command_v"] + paths.apply("command", free, True)
    lim = K.IlcConstraints(input_max_m=0.6 * np.max(np.abs(free)),
                           slew_max_m_per_s=0.6 * np.max(np.abs(np.diff(free))) * FS,
                           command_max_v=0.9 * np.max(np.abs(v_free)), stroke_m=5e-3)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = K.constrained_step(u0, e, paths, lim, reference=ref, periodic=periodic, tol=1e-3)
    assert res.any_active and res.active["command"] and res.active["slew"]
    u = res.u_next
    tol = 1e-3                                           # the stated feasibility tolerance (relative)
    assert np.max(np.abs(u)) <= lim.input_max_m * (1 + tol)
    du = np.diff(np.append(u, u[0])) if periodic else np.diff(u)
    assert np.max(np.abs(du)) <= lim.slew_max_m_per_s / FS * (1 + tol)
    v = paths.offsets(ref, periodic)["command_v"] + paths.apply("command", u, periodic)
    assert np.max(np.abs(v)) <= lim.command_max_v * (1 + tol)
    assert max(res.violation.values()) <= tol
    # the error of the constrained optimum is still well below the uncorrected error
    assert np.sqrt(np.mean(res.predicted_error ** 2)) < 0.5 * np.sqrt(np.mean(e ** 2))


def test_infeasible_limits_raise_in_one_line(setup):
    paths, ref, e = setup
    lim = K.IlcConstraints(command_max_v=1e-3)          # the reference alone needs volts
    with pytest.raises(NanoposError) as ei:
        K.constrained_step(np.zeros(ref.size), e, paths, lim, reference=ref)
    assert "\n" not in str(ei.value)


def test_bad_constraint_values_refused_in_one_line():
    for bad in (dict(command_max_v=-1.0), dict(input_max_m=float("nan")), dict(power_max_w=20.0)):
        with pytest.raises(NanoposError) as ei:
            K.IlcConstraints(**bad)
        assert "\n" not in str(ei.value)


def test_constrained_module_imports_without_osqp():
    code = "import sys; import nanopos.control.ilc.constrained; assert 'osqp' not in sys.modules"
    subprocess.run([sys.executable, "-c", code], check=True)


def test_power_bound_is_the_per_sample_current_interval():
    lim = K.IlcConstraints(power_max_w=20.0, coil_resistance_ohm=44.3, current_max_a=1.0)
    assert lim.current_bound_a() == pytest.approx(np.sqrt(20.0 / 44.3))
    lim2 = K.constraints_from_system("single-axis")
    assert lim2.command_max_v == pytest.approx(5.0)        # 25 V supply / 5 V/V amplifier gain < 10 V DAC
