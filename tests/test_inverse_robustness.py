"""The identifier on policies no quadratic cost explains: it reports, it does not crash."""

import warnings

import numpy as np

from ilqg_envs import irl
from ilqg_envs.core.inverse import identify
from ilqg_envs.irl.methods.algorithm1 import estimated_policy


def test_a_partial_observation_estimate_gives_a_report_on_both_stage_solvers():
    # seed 0 of the paper's game from partial observations: a later stage's multipliers grew
    # without bound and used to crash the Newton stage solver's warm start
    ds = irl.make_dataset("paper_linear_game", "partial", 100, seed=0)
    strategy = estimated_policy(ds)
    for solver in ("newton", "conic"):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            ident = identify(ds.dynamics, strategy, None, joint_fallback=False, stage_solver=solver)
        assert not ident.success and ident.message  # unexplained, and says why
        assert all(np.isfinite(q).all() for q in ident.costs.Q)
