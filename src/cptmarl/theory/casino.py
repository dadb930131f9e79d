"""The casino (after Barberis 2012) solved for a CPT gambler: sophisticated and pre-committed.

Setting (the ``casino`` env, ``cptmarl.envs.casino``): an episode starts at gain ``G_0`` and
has ``T = rounds`` rounds ``t = 0 .. T-1``. In round ``t`` with accumulated gain ``G`` the agent
picks an exposure ``theta`` in [0, 1]; with probability ``p_win`` its gain becomes
``G + odds * theta * stake``, otherwise ``G - theta * stake``. It ranks outcomes by the CPT value
([`cptmarl.cpt.cpt_value_batched`][], relative to ``params.ref``) of the **final** gain
``G_T``. From a state ``(t, G)`` the final gain under a fixed continuation is a discrete
lottery with ``2^(T-t)`` equally ordered leaves (win/loss histories; the leaf probabilities
``p_win^wins (1 - p_win)^losses`` do not depend on the exposures), so every value is exact.

CPT is not time-consistent, so there are two answers (DESIGN.md §5):

* **Sophisticated** ([`SophisticatedCasino`][cptmarl.theory.SophisticatedCasino],
  [`casino_sophisticated_policy`][cptmarl.theory.casino_sophisticated_policy],
  [`casino_sophisticated_theta`][cptmarl.theory.casino_sophisticated_theta]): by backward induction,
  the self at ``(t, G)`` picks the ``theta`` that maximises the CPT value of ``G_T`` given that its
  later selves follow the sophisticated policy. This is the fixed point of a learner whose actor
  maximises ``CPT(G_t + Z(o_t, a))``.
* **Pre-committed** ([`casino_precommitted_plan`][cptmarl.theory.casino_precommitted_plan]): the
  contingent plan (one ``theta`` per node of the win/loss tree, ``2^T - 1`` nodes) that maximises
  the CPT value of ``G_T`` as seen from round 0. Its later selves would not all want to follow it.

**How the sophisticated policy is computed.** The later selves' exposures depend on the
continuous gain, and an exact nested search (a grid of ``theta`` at every node of every
candidate's subtree) costs ``(2K)^(T-1) K`` lottery values per state: for ``T = 4`` and
``K = 100`` grid points 1.6e9 per state, too many. Instead the policy of each round
``s = T-1, ..., 1`` is tabulated over every gain reachable from ``gain_range``, from the last
round backwards:

* Each table entry is a global maximisation at its exact gain: a ``grid``-point search over
  [0, 1], then ``zoom_rounds`` 21-point zooms around the ``candidates`` best local maxima (and
  around ``theta = 0``), each shrinking the bracket 10-fold, so theta to about ``1e-8``. The
  continuation lottery of a candidate ``theta`` follows the later selves' tables.
* The table is a uniform grid of step ``gain_step``, refined ``refine_levels`` times around
  kinks and jumps: a cell next to a point that lies more than ``kink_tol`` off the line through
  its neighbours is split into ``refine`` (solved exactly too). This matters: the value of an
  earlier self has kinks where a later self's policy does, so its optimum often *targets* them
  (e.g. it bets so that a win lands where the next self's bet reaches 1), and a coarse table
  smears those kinks by a whole cell.
* Between table points a later self's exposure is interpolated linearly, except in a cell where
  it jumps by more than ``jump_tol`` (a branch switch): there the later self takes whichever of
  its two neighbours' exposures (or their interpolation) it values most at the exact gain.

Queries ([`SophisticatedCasino.theta`][cptmarl.theory.SophisticatedCasino.theta]) are solved at the
exact gain asked for, so only the later selves' exposures come from tables. With the defaults the
policy over the ``-40 .. 40`` grid moves by at most ~2e-5 in theta when the refinement goes one
level deeper, and the last round (no table involved) is exact (docs/theory.md). Where a self is
indifferent (values within ``1e-12`` relative), it takes the smallest exposure, e.g. 0 for a fair
bet under identity parameters.

**How the pre-committed plan is computed.** A plan is a vector of ``2^T - 1`` exposures in
breadth-first node order (see [`casino_plan_lottery`][cptmarl.theory.casino_plan_lottery]), and its
CPT value is exact and differentiable. The value is neither concave nor smooth in the plan (kinks
where an outcome crosses the reference point or two outcomes swap rank), so
[`casino_precommitted_plan`][cptmarl.theory.casino_precommitted_plan] searches globally without a
certificate: many starting plans (random ones, no bet, full bets, the best all-or-nothing plans by
exhaustive search, and the sophisticated plan when given) climb together by projected gradient
ascent (Adam); the best few are finished by coordinate ascent (one node's exposure at a time, by the
grid-and-zoom search). The result is a lower bound of the pre-committed optimum; for ``T = 2`` a
test compares it with an exhaustive grid.

This layer imports only [`cptmarl.cpt`][]. All tensors are float64.

The code lives in one module per job: the rules and a plan's lottery in
[`casino_lottery`][cptmarl.theory.casino_lottery], the sophisticated solver in
[`casino_sophisticated`][cptmarl.theory.casino_sophisticated], the pre-committed search in
[`casino_precommitted`][cptmarl.theory.casino_precommitted]; this module gathers their public
names.
"""

from cptmarl.theory.casino_lottery import (
    TIE_RTOL,
    CasinoRules,
    casino_plan_lottery,
    casino_plan_value,
    casino_rules,
    leaf_probs,
    node_gains,
)
from cptmarl.theory.casino_precommitted import (
    MAX_BINARY_NODES,
    PrecommittedPlan,
    casino_precommitted_plan,
)
from cptmarl.theory.casino_sophisticated import (
    CasinoPolicy,
    SophisticatedCasino,
    casino_sophisticated_policy,
    casino_sophisticated_theta,
)

__all__ = [
    "MAX_BINARY_NODES",
    "TIE_RTOL",
    "CasinoPolicy",
    "CasinoRules",
    "PrecommittedPlan",
    "SophisticatedCasino",
    "casino_plan_lottery",
    "casino_plan_value",
    "casino_precommitted_plan",
    "casino_rules",
    "casino_sophisticated_policy",
    "casino_sophisticated_theta",
    "leaf_probs",
    "node_gains",
]
