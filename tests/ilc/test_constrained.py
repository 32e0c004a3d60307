"""Constrained ILC (issue 13 items 2 and 6): the QP update keeps its limits, reduces to norm-optimal
ILC, and the structured interior-point solver is the exact QP solution (against the dense
active-set solver and an independent KKT check on dense lifted matrices), also from rest and for
long trials."""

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


# periodic only: from rest this triangle starts at full speed, and the reference's own command
# spike at t = 0 exceeds these limits (infeasible); from rest: the structured-solver tests below
@pytest.mark.parametrize("periodic", [True])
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


# ---------------------------------------------------------------- the structured solver (issue 13 item 6)
def _objective(u, u_k, c, paths, periodic, q=1.0, r=0.0, s=0.1):
    ep = c - paths.apply("output", u, periodic)
    return q * ep @ ep + r * u @ u + s * (u - u_k) @ (u - u_k)


def _limited(paths, ref, e, periodic, u_k, window=slice(None), **factors):
    """Limits at fractions of the unconstrained optimum's peaks (command, slew, input, current, band)
    within ``window`` (from rest: away from the trial's ends, where the optimum has end effects)."""
    free = K.constrained_step(u_k, e, paths, K.IlcConstraints(), reference=ref, periodic=periodic).u_next
    off = paths.offsets(ref, periodic)
    v = off["command_v"] + paths.apply("command", free, periodic)
    i = off["current_a"] + paths.apply("current", free, periodic)
    du = np.diff(np.append(free, free[0])) if periodic else np.append(np.diff(free), 0.0)
    c = e + paths.apply("output", u_k, periodic)
    eb = c - paths.apply("output", free, periodic)
    pk = {k: np.max(np.abs(x[window])) for k, x in (("command_max_v", v), ("slew_max_m_per_s", du * FS),
                                                    ("input_max_m", free), ("current_max_a", i), ("error_band_m", eb))}
    return K.IlcConstraints(**{k: f * pk[k] for k, f in factors.items()})


def _faded_triangle(n, periods, periodic):
    """``periods`` periods of the band-limited triangle in n samples; from rest, the first faded in."""
    m = n // periods
    ref = np.tile(W.band_limited_triangle(FS / m, 1.5e-3, None, 3e-3, FS).x, periods)
    if not periodic:
        ref[:m] *= 0.5 * (1 - np.cos(np.pi * np.arange(m) / m))
    return ref


def _exact_rows(paths, lim, ref, e, u_k, u, periodic):
    """Every limited quantity of input u on every sample, from the exact path responses, and its limit."""
    off = paths.offsets(ref, periodic)
    c = e + paths.apply("output", u_k, periodic)
    out = {}
    if lim.command_max_v:
        out["command"] = (off["command_v"] + paths.apply("command", u, periodic), lim.command_max_v)
    if lim.current_bound_a():
        out["current"] = (off["current_a"] + paths.apply("current", u, periodic), lim.current_bound_a())
    if lim.slew_max_m_per_s:
        out["slew"] = ((np.diff(np.append(u, u[0])) if periodic else np.diff(u)) * FS, lim.slew_max_m_per_s)
    if lim.input_max_m:
        out["input"] = (u, lim.input_max_m)
    if lim.error_band_m:
        out["error"] = (c - paths.apply("output", u, periodic), lim.error_band_m)
    if lim.stroke_m:
        out["stroke"] = (ref - c + paths.apply("output", u, periodic), lim.stroke_m)
    return out


@pytest.mark.parametrize("periodic", [True, False])
def test_structured_solver_equals_dense_active_set(setup, periodic):
    """The interior point and the earlier dense active-set solver (exact) give one optimum."""
    paths, ref, _ = setup
    e = ref - paths.apply("output", ref, periodic)
    u_k = np.zeros(ref.size)
    lim = _limited(paths, ref, e, periodic, u_k, command_max_v=0.97, slew_max_m_per_s=0.9)
    kw = dict(reference=ref, periodic=periodic)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        new = K.constrained_step(u_k, e, paths, lim, method="structured", **kw)
        old = K.constrained_step(u_k, e, paths, lim, method="dense", **kw)
    assert "interior point" in new.status and "dense" in old.status
    assert new.any_active and new.iterations > 0 and 0 < new.gap <= 1e-9
    c = e + paths.apply("output", u_k, periodic)
    j_new, j_old = _objective(new.u_next, u_k, c, paths, periodic), _objective(old.u_next, u_k, c, paths, periodic)
    assert abs(j_new - j_old) <= 1e-8 * j_old
    assert np.max(np.abs(new.u_next - old.u_next)) <= 1e-4 * np.max(np.abs(old.u_next))
    assert max(new.violation.values()) <= 1e-9


def _dense_lifted(paths, n, periodic):
    return {nm: K.lifted_operator(paths.impulse(nm, n, periodic), n, periodic, True)
            for nm in ("output", "command", "current")}


@pytest.mark.parametrize("periodic", [True, False])
def test_kkt_conditions_on_dense_lifted_matrices(periodic):
    """Independent optimality check: stationarity, complementarity and multiplier signs of the
    returned u on dense lifted matrices (impulse responses, no modal form), every limit family on."""
    paths = K.system_paths("single-axis", 0.63)
    n = 480
    ref = _faded_triangle(n, 1 if periodic else 2, periodic)
    e = ref - paths.apply("output", ref, periodic)
    rng = np.random.default_rng(3)
    u_k = 1e-5 * np.convolve(rng.normal(size=n), np.ones(25) / 25, "same")
    lim = _limited(paths, ref, e, periodic, u_k, slice(None) if periodic else slice(n // 2, n - 30),
                   command_max_v=0.95, slew_max_m_per_s=0.8, input_max_m=0.9, current_max_a=0.97, error_band_m=2.0)
    res = K.constrained_step(u_k, e, paths, lim, reference=ref, periodic=periodic, method="structured")
    u = res.u_next
    L = _dense_lifted(paths, n, periodic)
    q, s_ = 1.0, 0.1
    c = e + paths.apply("output", u_k, periodic)
    grad = 2 * (-q * L["output"].T @ (c - L["output"] @ u) + s_ * (u - u_k))
    off = paths.offsets(ref, periodic)
    Dm = np.roll(np.eye(n), 1, axis=1) - np.eye(n) if periodic else (np.eye(n, k=1) - np.eye(n))[:-1]
    fam = {"command": (L["command"], off["command_v"], lim.command_max_v),
           "current": (L["current"], off["current_a"], lim.current_bound_a()),
           "slew": (Dm, 0.0, lim.slew_max_m_per_s / FS), "input": (np.eye(n), 0.0, lim.input_max_m),
           "error": (-L["output"], c, lim.error_band_m)}
    rows, signs = [], []
    for key, (F, base, b) in fam.items():
        val = base + F @ u
        assert np.max(np.abs(val)) <= b * (1 + 1e-9), key                   # primal feasible
        at = np.abs(val) >= b * (1 - 1e-7)                                   # at a bound
        rows.append(F[at] * np.sign(val[at])[:, None])
        signs.append(np.full(int(at.sum()), 1.0))
    A = np.vstack(rows)
    assert A.shape[0] > 10                                                   # many limits active
    # stationarity grad + A^T lam = 0 with lam >= 0 (rows oriented outwards): least squares
    lam, *_ = np.linalg.lstsq(A.T, -grad, rcond=None)
    resid = grad + A.T @ lam
    assert np.linalg.norm(resid) <= 1e-8 * np.linalg.norm(grad)
    assert np.min(lam) >= -1e-8 * np.max(np.abs(lam))                       # dual feasible
    # no better point nearby along the feasible directions: the objective rises along random
    # feasible perturbations (projected onto the active rows' null space)
    Nspace = np.linalg.svd(A)[2][np.linalg.matrix_rank(A):].T
    j0 = _objective(u, u_k, c, paths, periodic)
    for k in range(5):
        d = Nspace @ rng.normal(size=Nspace.shape[1])
        d *= 1e-3 * np.max(np.abs(u)) / np.max(np.abs(d))
        assert _objective(u + d, u_k, c, paths, periodic) >= j0 * (1 - 1e-12)


@pytest.mark.parametrize("periodic", [True, False])
def test_every_limit_held_on_every_sample(periodic):
    """All limit families at once (command, current via power, slew, input, error band, stroke), the
    measured command/current given: every sample inside its limit on the exact path responses."""
    paths = K.system_paths("single-axis", 0.63)
    n = 600
    ref = _faded_triangle(n, 1 if periodic else 2, periodic)
    e = ref - paths.apply("output", ref, periodic)
    u_k = np.zeros(n)
    base = _limited(paths, ref, e, periodic, u_k, slice(None) if periodic else slice(n // 2, n - 30),
                    command_max_v=0.95, slew_max_m_per_s=0.85, input_max_m=0.9, current_max_a=0.96, error_band_m=3.0)
    r_coil = 4.0
    lim = K.IlcConstraints(command_max_v=base.command_max_v, slew_max_m_per_s=base.slew_max_m_per_s,
                           input_max_m=base.input_max_m, power_max_w=r_coil * base.current_max_a ** 2,
                           coil_resistance_ohm=r_coil, error_band_m=base.error_band_m,
                           stroke_m=0.999 * np.max(np.abs(ref)) + 1e-7)
    off = paths.offsets(ref, periodic)
    res = K.constrained_step(u_k, e, paths, lim, reference=ref, periodic=periodic,
                             command_v=off["command_v"], current_a=off["current_a"])
    assert res.any_active and sum(res.active.values()) >= 3
    for key, (val, b) in _exact_rows(paths, lim, ref, e, u_k, res.u_next, periodic).items():
        assert np.max(np.abs(val)) <= b * (1 + 1e-9), key


def test_long_trial_from_rest_with_many_active_rows():
    """N = 20,000 from rest (40 periods of a 20 Hz triangle, faded in), limits at 0.97x command and
    0.9x slew of the unconstrained optimum's peaks in the middle of the trial: thousands of
    active rows, solved and certified, every sample inside."""
    paths = K.system_paths("single-axis", 0.63)
    one = W.band_limited_triangle(20.0, 2e-3, None, 4e-3, FS).x
    n = 20_000
    ref = np.tile(one, n // one.size)
    ref[:one.size] *= 0.5 * (1 - np.cos(np.pi * np.arange(one.size) / one.size))
    e = ref - paths.apply("output", ref, False)
    u_k = np.zeros(n)
    free = K.constrained_step(u_k, e, paths, K.IlcConstraints(), reference=ref, periodic=False).u_next
    mid = slice(n // 4, 3 * n // 4)
    v = paths.offsets(ref, False)["command_v"] + paths.apply("command", free, False)
    lim = K.IlcConstraints(command_max_v=0.97 * np.max(np.abs(v[mid])),
                           slew_max_m_per_s=0.9 * np.max(np.abs(np.diff(free)[mid])) * FS)
    res = K.constrained_step(u_k, e, paths, lim, reference=ref, periodic=False)
    assert "interior point" in res.status and res.gap <= 1e-9
    rows = _exact_rows(paths, lim, ref, e, u_k, res.u_next, False)
    n_active = 0
    for key, (val, b) in rows.items():
        assert np.max(np.abs(val)) <= b * (1 + 1e-9), key
        n_active += int(np.sum(np.abs(val) >= b * (1 - 1e-6)))
    assert n_active > 2000
    assert np.sqrt(np.mean(res.predicted_error ** 2)) < 0.2 * np.sqrt(np.mean(e ** 2))


def test_path_model_without_state_space_and_defective_modes():
    """A PathModel from a transfer function (no ``ss``) uses the structured solver; one whose modes
    are defective (z^-2: a Jordan block) falls back to the dense solver; both keep the limits."""
    import control

    T = R.single_axis_loop(FS, 0.63)[0]
    n = 400
    ref = 1e-3 * np.sin(2 * np.pi * 3 * np.arange(n) / n)
    for sys_, solver in ((T, "interior point"), (control.tf([1], [1, 0, 0], 1 / FS), "dense")):
        pm = K.PathModel(FS, sys_)
        e = ref - pm.apply("output", ref, True)
        free = K.constrained_step(np.zeros(n), e, pm, K.IlcConstraints()).u_next
        lim = K.IlcConstraints(input_max_m=0.5 * np.max(np.abs(free)),
                               slew_max_m_per_s=0.5 * np.max(np.abs(np.diff(free))) * FS)
        res = K.constrained_step(np.zeros(n), e, pm, lim)
        assert solver in res.status
        assert np.max(np.abs(res.u_next)) <= lim.input_max_m * (1 + 1e-6)
        assert np.max(np.abs(np.diff(np.append(res.u_next, res.u_next[0])))) <= lim.slew_max_m_per_s / FS * (1 + 1e-6)
    with pytest.raises(NanoposError) as ei:
        K.constrained_step(np.zeros(n), e, pm, lim, method="structured")
    assert "\n" not in str(ei.value)
