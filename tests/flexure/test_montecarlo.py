"""Monte Carlo on a tiny dask LocalCluster: same numbers as in-process, HDF5 round trip."""

import numpy as np
import pytest

from nanopos.errors import NanoposError
from nanopos.flexure import analysis as A
from nanopos.flexure import mechanism as Mm
from nanopos.flexure import montecarlo as mc


def spec(**kw):
    base = dict(mechanism="xy", samples=6, grid=3, mass_tol_pct=10.0, stiffness_tol_pct=2.0, seed=1, chunk=10)
    base.update(kw)
    return mc.MonteCarloSpec(**base)


def test_local_cluster_matches_in_process_and_reopens(tmp_path):
    from dask.distributed import Client, LocalCluster

    s = spec()
    ref = mc.run(s, workers=0)
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=False, dashboard_address=None) as cl, \
            Client(cl) as client:
        res = mc.run(s, tmp_path / "mc.h5", client=client)
        via_address = mc.run(s, scheduler=cl.scheduler_address)      # --scheduler ADDRESS path
    np.testing.assert_array_equal(via_address.data["nmp_pairs"], ref.data["nmp_pairs"])
    np.testing.assert_array_equal(res.data["nmp_pairs"], ref.data["nmp_pairs"])
    np.testing.assert_allclose(res.data["nmp_margin"], ref.data["nmp_margin"])
    back = mc.load(tmp_path / "mc.h5")
    np.testing.assert_array_equal(back.data["nmp_pairs"], res.data["nmp_pairs"])
    np.testing.assert_allclose(back.probability_map(), res.probability_map())
    assert back.probability_map().shape == (3, 3)
    # the centre row (Y = 0) has no kinematic coupling along Y: no NMP pairs there
    assert np.all(back.probability_map()[1] == 0)
    with pytest.raises(NanoposError, match="exists"):
        mc.run(s, tmp_path / "mc.h5", workers=0)
    with pytest.raises(NanoposError, match="cannot connect"):
        mc.run(s, scheduler="tcp://127.0.0.1:9", connect_timeout="1s")


def test_chunk_results_agree_with_single_models():
    s = spec(samples=3, grid=2)
    res = mc.run(s, workers=0)
    mech = Mm.build(mc._description(s))
    cm = Mm.compile_mechanism(mech)
    for j in (0, 5, 11):
        fm = A.linear_models(cm, res.y_op[j][None], res.m_factor[j][None], res.k_factor[j][None],
                             op_inputs=["Fx", "Fy"], op_outputs=["X1", "Y1"])
        n = A.nmp_summary(A.zeros_mu(fm.lin, *fm.siso()))
        assert res.data["nmp_pairs"][j] == n.nmp_pairs[0]


def test_one_dimensional_mechanism_and_validation(tmp_path):
    res = mc.run(spec(mechanism="mech2", samples=4, grid=3), workers=0)
    assert res.probability_map().shape == (3, 1)
    with pytest.raises(NanoposError, match="samples"):
        mc.run(spec(samples=0), workers=0)
    with pytest.raises(NanoposError, match=".h5"):
        mc.run(spec(), tmp_path / "x.csv", workers=0)
    (tmp_path / "junk.h5").write_text("x")
    with pytest.raises(NanoposError):
        mc.load(tmp_path / "junk.h5")


def test_the_analysed_input_and_output_are_the_specs():
    """run() never passed input/output on: the mechanism's default pair was analysed whatever was asked."""
    s = spec(samples=3, grid=2, input="Fy", output="Y1")
    res = mc.run(s, workers=0)
    cm = Mm.compile_mechanism(Mm.build(mc._description(s)))
    for j in (0, 5, 11):
        fm = A.linear_models(cm, res.y_op[j][None], res.m_factor[j][None], res.k_factor[j][None],
                             op_inputs=["Fx", "Fy"], op_outputs=["X1", "Y1"])
        n = A.nmp_summary(A.zeros_mu(fm.lin, *fm.siso("Fy", "Y1")))
        assert res.data["nmp_pairs"][j] == n.nmp_pairs[0]
    assert res.spec["input"] == "Fy" and res.spec["output"] == "Y1"
    with pytest.raises(NanoposError, match="Z9"):
        mc.run(spec(samples=3, grid=2, output="Z9"), workers=0)
