"""Validation of the public game model: every error names the field, expected vs found."""

import numpy as np
import pytest

from ilqg_envs import (
    AffineStrategy,
    LinearGaussianDynamics,
    LQGame,
    QuadraticCosts,
    SharedConstraints,
)
from ilqg_envs.errors import GameDimensionError, InvalidGameError


def dyn(T=4, n=2, m=(1, 1), **kw):
    return LinearGaussianDynamics(np.eye(n), [np.ones((n, mi)) for mi in m], horizon=T, **kw)


def costs(n=2, m=(1, 1), **kw):
    return QuadraticCosts([np.eye(n)] * len(m), None, [np.eye(mi) for mi in m], **kw)


def test_broadcast_and_readonly():
    d = dyn()
    assert d.A.shape == (4, 2, 2) and d.B[0].shape == (4, 2, 1) and d.W.shape == (4, 2, 2)
    assert d.B_all.shape == (4, 2, 2)
    with pytest.raises(ValueError):
        d.A[0, 0, 0] = 3.0
    g = LQGame(d, costs())  # time-invariant costs broadcast to the dynamics' horizon
    assert g.costs.Q[0].shape == (4, 2, 2) and g.costs.l[1].shape == (4, 2) and g.T == 4


def test_horizon_from_time_varying_array():
    d = LinearGaussianDynamics(np.zeros((7, 2, 2)) + np.eye(2), [np.ones((2, 1))])
    assert d.T == 7 and d.B[0].shape == (7, 2, 1)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(A=np.eye(3)[:2]), r"A: expected shape \(T, n, n\) or \(n, n\), found \(2, 3\)"),
        (
            dict(B=[np.ones((3, 1))]),
            r"B\[0\]: expected shape \(T, 2, m_0\) or \(2, m_0\), found \(3, 1\)",
        ),
        (dict(W=np.eye(3)), r"W: expected shape \(T, 2, 2\) or \(2, 2\), found \(3, 3\)"),
        (dict(mu0=np.zeros(3)), r"mu0: expected shape \(2,\), found \(3,\)"),
        (dict(Sigma0=np.eye(3)), r"Sigma0: expected shape \(2, 2\), found \(3, 3\)"),
        (
            dict(A=np.zeros((5, 2, 2)), B=[np.ones((4, 2, 1))]),
            r"B\[0\]: expected horizon T = 5 \(from A\), found 4",
        ),
        (dict(B=[]), r"B: expected at least one player, found an empty sequence"),
    ],
)
def test_dynamics_shape_errors(kwargs, match):
    base = dict(A=np.eye(2), B=[np.ones((2, 1))], horizon=None)
    base.update(kwargs)
    with pytest.raises(GameDimensionError, match=match):
        LinearGaussianDynamics(**base)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (
            dict(A=np.array([[np.nan, 0], [0, 1]])),
            r"A: expected finite values, found nan at index \(0, 0\)",
        ),
        (
            dict(W=np.array([[1.0, 0.5], [0.0, 1.0]])),
            r"W: expected a symmetric matrix, found \|M - M'\| = 0.5",
        ),
        (dict(W=-np.eye(2)), r"W: expected positive semidefinite, found smallest eigenvalue -1"),
        (
            dict(Sigma0=np.diag([1.0, -2.0])),
            r"Sigma0: expected positive semidefinite, found smallest eigenvalue -2",
        ),
        (dict(mu0=["a", "b"]), r"mu0: expected an array of real numbers"),
        (dict(mu0=[np.inf, 0.0]), r"mu0: expected finite values, found inf"),
    ],
)
def test_dynamics_value_errors(kwargs, match):
    base = dict(A=np.eye(2), B=[np.ones((2, 1))], horizon=3)
    base.update(kwargs)
    with pytest.raises(InvalidGameError, match=match):
        LinearGaussianDynamics(**base)


def test_horizon_errors():
    with pytest.raises(
        GameDimensionError, match=r"LinearGaussianDynamics: expected horizon T >= 1, found 0"
    ):
        dyn(T=0)
    with pytest.raises(
        GameDimensionError, match=r"A: expected a horizon T >= 1, found shape \(0, 2, 2\)"
    ):
        LinearGaussianDynamics(np.zeros((0, 2, 2)), [np.ones((2, 1))])
    with pytest.raises(GameDimensionError, match=r"LQGame: the horizon T is not fixed by any part"):
        LQGame(
            LinearGaussianDynamics(np.eye(2), [np.ones((2, 1))]),
            QuadraticCosts([np.eye(2)], None, [np.eye(1)]),
        )


@pytest.mark.parametrize(
    "kwargs, match, err",
    [
        (
            dict(Q=[np.eye(2), np.eye(3)]),
            r"Q\[1\]: expected shape \(T, 2, 2\) or \(2, 2\), found \(3, 3\)",
            GameDimensionError,
        ),
        (dict(R=[np.eye(1)]), r"R: expected 2 players \(as in Q\), found 1", GameDimensionError),
        (dict(l=[np.zeros(2)]), r"l: expected 2 players \(as in Q\), found 1", GameDimensionError),
        (
            dict(l=[np.zeros(3), np.zeros(2)]),
            r"l\[0\]: expected shape \(T, 2\) or \(2,\), found \(3,\)",
            GameDimensionError,
        ),
        (
            dict(R=[np.eye(1), np.ones((1, 2))]),
            r"R\[1\]: expected shape \(T, m_1, m_1\) or \(m_1, m_1\), found \(1, 2\)",
            GameDimensionError,
        ),
        (
            dict(Q=[np.eye(2), np.array([[1.0, 2.0], [0.0, 1.0]])]),
            r"Q\[1\]: expected a symmetric matrix",
            InvalidGameError,
        ),
        (
            dict(Q=[np.eye(2), np.diag([1.0, -1.0])]),
            r"Q\[1\]: expected positive semidefinite, found smallest eigenvalue -1",
            InvalidGameError,
        ),
        (
            dict(R=[np.eye(1), np.zeros((1, 1))]),
            r"R\[1\]: expected positive definite, found smallest eigenvalue 0",
            InvalidGameError,
        ),
        (dict(R=[np.eye(1), -np.eye(1)]), r"R\[1\]: expected positive definite", InvalidGameError),
        (
            dict(Q=[np.zeros((3, 2, 2)), np.zeros((4, 2, 2))]),
            r"Q\[1\]: expected horizon T = 3 \(from Q\[0\]\), found 4",
            GameDimensionError,
        ),
    ],
)
def test_cost_errors(kwargs, match, err):
    base = dict(Q=[np.eye(2), np.eye(2)], l=None, R=[np.eye(1), np.eye(1)])
    base.update(kwargs)
    with pytest.raises(err, match=match):
        QuadraticCosts(**base)


def test_psd_singular_q_is_accepted():
    QuadraticCosts([np.diag([1.0, 0.0])], None, [np.eye(1)], horizon=2)


def test_game_consistency_errors():
    d = dyn()
    with pytest.raises(
        GameDimensionError, match=r"costs: expected 2 players \(from dynamics\), found 1"
    ):
        LQGame(d, QuadraticCosts([np.eye(2)], None, [np.eye(1)]))
    with pytest.raises(
        GameDimensionError, match=r"costs: expected n = 2 states \(from dynamics\), found 3"
    ):
        LQGame(d, costs(n=3))
    with pytest.raises(
        GameDimensionError,
        match=r"costs.R: expected input sizes \(1, 1\) \(from dynamics.B\), found \(1, 2\)",
    ):
        LQGame(d, costs(m=(1, 2)))
    with pytest.raises(
        GameDimensionError, match=r"costs: expected horizon T = 4 \(from dynamics\), found 5"
    ):
        LQGame(d, costs(horizon=5))
    with pytest.raises(GameDimensionError, match=r"constraints.C: expected horizon T = 4, found 3"):
        LQGame(d, costs(), SharedConstraints(np.zeros((1, 3, 2)), np.zeros(1)))
    with pytest.raises(GameDimensionError, match=r"constraints.C: expected n = 2 states, found 3"):
        LQGame(d, costs(), SharedConstraints(np.zeros((1, 4, 3)), np.zeros(1)))
    with pytest.raises(
        GameDimensionError, match=r"dynamics: expected LinearGaussianDynamics, found dict"
    ):
        LQGame({}, costs())


def test_constraint_errors():
    with pytest.raises(GameDimensionError, match=r"C: expected shape \(O, T, n\), found \(2, 3\)"):
        SharedConstraints(np.zeros((2, 3)), np.zeros(2))
    with pytest.raises(GameDimensionError, match=r"d: expected shape \(2,\), found \(3,\)"):
        SharedConstraints(np.zeros((2, 3, 1)), np.zeros(3))
    with pytest.raises(InvalidGameError, match=r"d: expected finite values"):
        SharedConstraints(np.zeros((1, 3, 1)), [np.nan])
    c = SharedConstraints(np.ones((1, 2, 1)), [-1.0])
    assert np.allclose(c.values(np.array([[5.0], [1.0], [2.0]])), [2.0])


def test_strategy_validation_and_act():
    K = [np.ones((3, 1, 2)), 2 * np.ones((3, 2, 2))]
    a = [np.zeros((3, 1)), np.ones((3, 2))]
    s = AffineStrategy(K, a)
    assert s.K_all.shape == (3, 3, 2) and s.alpha_all.shape == (3, 3) and s.input_dims == (1, 2)
    u = s.act(1, np.array([1.0, 2.0]))
    assert np.allclose(u[0], [-3.0]) and np.allclose(u[1], [-7.0, -7.0])
    ub = s.act(0, np.ones((5, 2)))
    assert ub[1].shape == (5, 2)
    with pytest.raises(
        GameDimensionError, match=r"K\[1\]: expected shape \(3, m_1, 2\), found \(4, 2, 2\)"
    ):
        AffineStrategy([np.ones((3, 1, 2)), np.ones((4, 2, 2))])
    with pytest.raises(
        GameDimensionError, match=r"alpha\[1\]: expected shape \(3, 2\), found \(3, 1\)"
    ):
        AffineStrategy(K, [np.zeros((3, 1)), np.zeros((3, 1))])
    with pytest.raises(GameDimensionError, match=r"t: expected an integer in \[0, 2\], found 3"):
        s.act(3, np.ones(2))
    with pytest.raises(
        GameDimensionError, match=r"x: expected shape \(2,\) or \(b, 2\), found \(3,\)"
    ):
        s.act(0, np.ones(3))
    with pytest.raises(InvalidGameError, match=r"K\[0\]: expected finite values"):
        AffineStrategy([np.full((3, 1, 2), np.nan)])


def test_joint_input_cost_is_the_block_diagonal_of_the_players_R():
    """QuadraticCosts.R_all against scipy.linalg.block_diag, and u'R_all u = sum_i u^i'R^i u^i."""
    from scipy.linalg import block_diag

    rng = np.random.default_rng(3)
    dims, T, n = (1, 3, 2), 4, 2
    Rs = []
    for m in dims:
        X = rng.standard_normal((T, m, m))
        Rs.append(X @ np.swapaxes(X, 1, 2) + np.eye(m))
    costs = QuadraticCosts([np.eye(n)] * 3, None, Rs)
    assert costs.R_all.shape == (T, 6, 6) and not costs.R_all.flags.writeable
    for t in range(T):
        np.testing.assert_array_equal(costs.R_all[t], block_diag(*(R[t] for R in Rs)))
    u = rng.standard_normal(6)
    parts = np.split(u, np.cumsum(dims)[:-1])
    assert np.isclose(u @ costs.R_all[2] @ u, sum(p @ R[2] @ p for p, R in zip(parts, Rs)))
