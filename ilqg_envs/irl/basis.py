"""Linear cost parametrisations ("known features, unknown weights") for the parametric methods.

Player i's costs are a weighted sum of K_i feature costs, each a triple (Q_k (T, n, n), l_k (T, n),
R_k (T, m_i, m_i)) in the eq. (2) convention:  Q^i = sum_k theta^i_k Q_k, l^i = sum_k theta^i_k l_k,
R^i = sum_k theta^i_k R_k.  The costs are linear in theta, which both ``kkt_residual`` (a linear
least-squares residual) and ``max_likelihood`` (a smooth likelihood) exploit.  Two bases:

* ``"diagonal"`` (every game): time-invariant diag(q) (n features, theta >= 0), l (n features,
  signed) and diag(r) (m_i features, theta >= R_MIN) -- 2n + m_i weights per player.  Exact for the
  paper's linear game (diagonal Q, R, l = 0); mis-specified for a random game (dense Q,
  time-varying l).
* ``"scenario"`` (the intersection and the robots with their default configuration): the
  scenario's own cost terms with unit weight, the weights unknown (as in the inverse-game papers,
  which fit the weights of known cost terms).  Intersection: goal tracking on (p_x, p_y, theta, v),
  input, speed, wall, proximity (8 weights per car); robots: goal, terminal goal, heading,
  coupling, input (5 per robot).  The features are the exact expansions along the scenario's
  reference with each weight set to 1 and the others to 0 (the expansions are linear in the
  weights), so the truth lies in the span: theta_true = the configuration's weights.

``cost_basis(dataset, "auto")`` picks ``"scenario"`` when the dataset's nominal dynamics are those
of the default intersection / robots scenario (same fingerprint), else ``"diagonal"``.
Every player's costs are identified only up to a positive scale, so each method fixes one: the
weights of player i's R features sum to their number (kkt_residual), or player i's first R
weight is 1 (max_likelihood).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..core.game import QuadraticCosts
from ..errors import ConfigError
from .datasets import Dataset, fingerprint

__all__ = ["CostBasis", "cost_basis", "diagonal_basis", "scenario_basis", "R_MIN", "BASES"]

R_MIN = 1e-4
BASES = ("auto", "diagonal", "scenario")


@dataclasses.dataclass(frozen=True, eq=False)
class CostBasis:
    """Feature costs per player: Q[i] (K_i, T, n, n), l[i] (K_i, T, n), R[i] (K_i, T, m_i, m_i).

    ``lower[i]`` (K_i,) lower bounds of the weights (0, R_MIN or -inf); ``names[i]`` feature names;
    ``kind`` the basis name.  theta is the concatenation of the players' weight vectors.
    """

    kind: str
    Q: tuple
    l: tuple
    R: tuple
    lower: tuple
    names: tuple

    @property
    def n_players(self) -> int:
        return len(self.Q)

    @property
    def sizes(self) -> list:
        return [q.shape[0] for q in self.Q]

    @property
    def offsets(self) -> np.ndarray:
        return np.concatenate([[0], np.cumsum(self.sizes)]).astype(int)

    @property
    def size(self) -> int:
        return int(sum(self.sizes))

    @property
    def T(self) -> int:
        return self.Q[0].shape[1]

    def player(self, theta, i: int):
        o = self.offsets
        return theta[..., o[i] : o[i + 1]]

    def r_features(self, i: int) -> np.ndarray:
        """Indices of player i's features with a nonzero R part."""
        return np.flatnonzero(np.abs(self.R[i]).reshape(self.sizes[i], -1).max(axis=1) > 0)

    def bounds(self) -> list:
        out = []
        for i in range(self.n_players):
            lo = self.lower[i]
            out += [(None if not np.isfinite(v) else float(v), None) for v in lo]
        return out

    def arrays(self, theta):
        """theta (D, P) -> Q (D, N, T, n, n), l (D, N, T, n), R_all (D, T, M, M) block diagonal."""
        D = theta.shape[0]
        Q = np.stack(
            [
                np.einsum("dk,ktab->dtab", self.player(theta, i), self.Q[i])
                for i in range(self.n_players)
            ],
            1,
        )
        l = np.stack(
            [
                np.einsum("dk,kta->dta", self.player(theta, i), self.l[i])
                for i in range(self.n_players)
            ],
            1,
        )
        dims = [r.shape[-1] for r in self.R]
        M = sum(dims)
        R = np.zeros((D, self.T, M, M), dtype=theta.dtype)
        o = 0
        for i, m in enumerate(dims):
            R[:, :, o : o + m, o : o + m] = np.einsum(
                "dk,ktab->dtab", self.player(theta, i), self.R[i]
            )
            o += m
        return Q, l, R

    def costs(self, theta) -> QuadraticCosts:
        """The :class:`QuadraticCosts` of a real weight vector (P,) (Q symmetrised, PSD part kept)."""
        theta = np.asarray(theta, float)
        Q, l, R = [], [], []
        for i in range(self.n_players):
            w = self.player(theta, i)
            q = np.einsum("k,ktab->tab", w, self.Q[i])
            q = 0.5 * (q + np.swapaxes(q, 1, 2))
            ev, V = np.linalg.eigh(q)
            Q.append(np.einsum("tab,tb,tcb->tac", V, np.maximum(ev, 0.0), V))
            l.append(np.einsum("k,kta->ta", w, self.l[i]))
            R.append(np.einsum("k,ktab->tab", w, self.R[i]))
        return QuadraticCosts(Q, l, R)

    def from_costs(self, costs: QuadraticCosts) -> np.ndarray:
        """Least-squares weights of any costs in this basis (clipped to the bounds)."""
        out = []
        for i in range(self.n_players):
            k = self.sizes[i]
            F = np.hstack(
                [self.Q[i].reshape(k, -1), self.l[i].reshape(k, -1), self.R[i].reshape(k, -1)]
            ).T
            y = np.concatenate(
                [
                    np.asarray(costs.Q[i]).ravel(),
                    np.asarray(costs.l[i]).ravel(),
                    np.asarray(costs.R[i]).ravel(),
                ]
            )
            w, *_ = np.linalg.lstsq(F, y, rcond=None)
            out.append(np.maximum(w, self.lower[i]))
        return np.concatenate(out)


def diagonal_basis(n: int, input_dims, T: int) -> CostBasis:
    """Time-invariant diagonal Q, free l, diagonal R (module docstring)."""
    Qs, ls, Rs, lows, names = [], [], [], [], []
    for m in input_dims:
        K = 2 * n + m
        Q, l, R = np.zeros((K, T, n, n)), np.zeros((K, T, n)), np.zeros((K, T, m, m))
        for j in range(n):
            Q[j, :, j, j] = 1.0
            l[n + j, :, j] = 1.0
        for j in range(m):
            R[2 * n + j, :, j, j] = 1.0
        Qs.append(Q)
        ls.append(l)
        Rs.append(R)
        lows.append(np.concatenate([np.zeros(n), np.full(n, -np.inf), np.full(m, R_MIN)]))
        names.append(
            tuple(
                [f"q{j}" for j in range(n)]
                + [f"l{j}" for j in range(n)]
                + [f"r{j}" for j in range(m)]
            )
        )
    return CostBasis("diagonal", tuple(Qs), tuple(ls), tuple(Rs), tuple(lows), tuple(names))


def _stack(expansions, base):
    """Per player features from a list of (name, (Q, l, R)) expansions minus the input-only base."""
    Qb, lb, Rb = base
    N = Qb.shape[0]
    out = []
    for i in range(N):
        Q = np.stack([e[1][0][i] - Qb[i] for e in expansions] + [Qb[i]])
        l = np.stack([e[1][1][i] - lb[i] for e in expansions] + [lb[i]])
        R = np.stack([e[1][2][i] - Rb[i] for e in expansions] + [Rb[i]])
        out.append((Q, l, R))
    return out


def _intersection_features():
    from ..scenarios.intersection import intersection_scenario, lq_game_along

    # the game is the re-centred expansion along the linearisation trajectory (its costs Q, l + 2 Q s,
    # R are linear in the weights: the shift s depends on the dynamics and reference inputs only)
    sc = intersection_scenario()
    cfg, xs, us = sc.config, sc.linearisation_car_states, sc.linearisation_car_inputs
    zero = dataclasses.replace(
        cfg,
        goal_weights=(0.0, 0.0, 0.0, 0.0),
        input_weight=1.0,
        speed_weight=0.0,
        wall_weight=0.0,
        proximity_weight=0.0,
    )

    def exp(c):
        g = lq_game_along(c, xs, us).costs
        return np.stack(g.Q), np.stack(g.l), np.stack(g.R)

    base = exp(zero)
    exps = []
    for c, nm in enumerate(("goal_px", "goal_py", "goal_theta", "goal_v")):
        gw = [0.0] * 4
        gw[c] = 1.0
        exps.append((nm, exp(dataclasses.replace(zero, goal_weights=tuple(gw)))))
    for nm in ("speed_weight", "wall_weight", "proximity_weight"):
        exps.append((nm.replace("_weight", ""), exp(dataclasses.replace(zero, **{nm: 1.0}))))
    names = tuple(e[0] for e in exps) + ("input",)
    return sc.game.dynamics, _stack(exps, base), names


def _robot_features():
    from ..scenarios.unicycle import unicycle_scenario

    keys = ("goal_weight", "terminal_goal_weight", "heading_weight", "coupling_weight")
    zero = {k: 0.0 for k in keys}

    def exp(**w):
        g = unicycle_scenario("lab_floor", **{**zero, "input_weight": 1.0, **w}).game
        return np.stack(g.costs.Q), np.stack(g.costs.l), np.stack(g.costs.R)

    base = exp()
    exps = [(k.replace("_weight", ""), exp(**{k: 1.0})) for k in keys]
    names = tuple(e[0] for e in exps) + ("input",)
    return unicycle_scenario("lab_floor").game.dynamics, _stack(exps, base), names


_SCENARIO_FEATURES = {"intersection": _intersection_features, "robots": _robot_features}
_CACHE: dict = {}


def scenario_basis(name: str) -> tuple[CostBasis, str]:
    """(the scenario's feature basis, the fingerprint of its nominal dynamics) (module docstring)."""
    if name not in _SCENARIO_FEATURES:
        raise ConfigError(
            f"basis: 'scenario' is defined for {sorted(_SCENARIO_FEATURES)}, found scenario {name!r}"
        )
    if name not in _CACHE:
        dyn, feats, names = _SCENARIO_FEATURES[name]()
        lows = []
        for Q, _l, _R in feats:
            low = np.zeros(Q.shape[0])
            low[-1] = R_MIN
            lows.append(low)
        basis = CostBasis(
            "scenario",
            tuple(f[0] for f in feats),
            tuple(f[1] for f in feats),
            tuple(f[2] for f in feats),
            tuple(lows),
            tuple(names for _ in feats),
        )
        _CACHE[name] = (basis, fingerprint(dyn))
    return _CACHE[name]


def cost_basis(dataset: Dataset, kind: str = "auto") -> CostBasis:
    """The basis ``kind`` ("auto", "diagonal" or "scenario") for a dataset (module docstring)."""
    if kind not in BASES:
        raise ConfigError(f"basis: expected one of {BASES}, found {kind!r}")
    if kind in ("auto", "scenario") and dataset.scenario in _SCENARIO_FEATURES:
        basis, fp = scenario_basis(dataset.scenario)
        if fp == dataset.fingerprint:
            return basis
        if kind == "scenario":
            raise ConfigError(
                f"basis: the dataset's dynamics are not those of the default {dataset.scenario!r} "
                "scenario, so its feature basis does not apply"
            )
    elif kind == "scenario":
        raise ConfigError(
            f"basis: 'scenario' is defined for {sorted(_SCENARIO_FEATURES)}, found {dataset.scenario!r}"
        )
    return diagonal_basis(dataset.n_states, dataset.input_dims, dataset.T)
