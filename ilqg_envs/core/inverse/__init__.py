"""Inverse LQG games: cost parameters (and the shared dual) that explain an observed equilibrium.

The paper's Algorithm 1, Proposition 1 and eqs. (11) and (12), derived again from the players'
first-order conditions in our convention (eq. (2) with no 1/2: x'Qx + l'x + u'Ru; full zeta;
``Q[i][k]``, ``l[i][k]`` weight x_{k+1}, ``R[i][k]`` weights u_k).  The derivations are in
docs/derivations.md ("The identifier's matrices M_t^i", "Identification", "The dual step").
One module per job:

* :mod:`.options`: :class:`IdentifyOptions`, every option validated.
* :mod:`.stage_matrix`: the equations M_t^i theta = 0 of a stage, theta_t^i =
  [vec Q_t, lbar_t, vec R_{t-1}, 1]; M_t^i is (m (n+1), n^2 + n + m^2 + 1).
* :mod:`.stage_problems`: the stage problems of eq. (11) (the smallest exact explanation first,
  else the paper's QP with a tie-break); :mod:`.backward`: the backward pass over t = T..1.
* :mod:`.newton_psd`, :mod:`.newton_pass`: the exact PSD stage problems by a semismooth Newton
  method on their dual, and the backward pass that uses it (the default with the PSD set,
  ``stage_solver="newton"``); the conic solver (:mod:`.direct_psd`, cvxpy) only for the players
  it leaves unsolved, or everywhere with ``stage_solver="conic"``.
* :mod:`.polish`: the symmetric clean-up and the least-squares polish of a stage's solution.
* :mod:`.joint`: the fallback that identifies all stages of a player at once.
* :mod:`.dual`: lbar = l + C'lambda separated into lambda >= 0 and l (ours, or eq. (12)).
* :mod:`.identification`: :class:`Identification` and :func:`identify`.
* :mod:`.reproduction`: :func:`reproduction_errors`, the re-solved identified game against the
  observation.

Constraint sets (``constraint_set=``): ``"box"`` -- the paper's: diag(Q), diag(R) >= tau and
|off-diagonals| <= tau_bar <= tau / (dim - 1), so Q, R are diagonally dominant, hence Q >= 0,
R > 0 (Gershgorin); a QP, right when the expert's costs are diagonally dominant (Section IV.A).
``"psd"`` -- Q >= 0 and R >= tau I (an SDP), right for coupled games.  ``"auto"`` (default) --
the box first and, at the first stage it does not explain, the whole identification redone with
the SDP; ``constraint_set`` of the result says which set was used.

Normalisation: the last entry of theta is fixed to 1, which pins each stage's scale to the later
stages'; at t = T the scale is set by the lower bound tau on R (and on diag Q for the box), so
``tau`` only sets the overall scale of each player's identified costs (default 1).

**Identifiability.**  Each player's costs are identified only up to a positive scale and the null
space of every M_t^i (dimension n(n+1)/2 + n + m(m+1)/2 - m(n+1) over symmetric parameters;
6 in Section IV.A), and the choice at one stage feeds the earlier ones.  The identified costs can
therefore differ a lot from the expert's and still reproduce the policy exactly; judge them by
what they reproduce (:func:`reproduction_errors`), not by equality with the expert's.  Likewise
the dual: any lambda >= 0 on the active set, with l = lbar - C'lambda, is consistent.

**Determinism.**  The compiled stage problems are cached per shape, but every solve starts from
scratch (no warm start, no solver state kept between calls), so a result does not depend on what
was identified before.  The Newton pass starts each stage from the multipliers of the stages
after it in the same call only; its answers are the stage problems' unique minimisers.
"""

from .identification import REPRODUCE_TOL, Identification, identify
from .options import CONSTRAINT_SETS, DUAL_METHODS, IdentifyOptions
from .reproduction import reproduction_errors
from .stage_matrix import stage_matrix

__all__ = [
    "IdentifyOptions",
    "Identification",
    "identify",
    "stage_matrix",
    "reproduction_errors",
    "CONSTRAINT_SETS",
    "DUAL_METHODS",
    "REPRODUCE_TOL",
]
