"""cptmarl.cpt: Cumulative Prospect Theory math (pure, batched, differentiable torch).

Public API:

- :class:`CPTParams`, :data:`PRESETS`, :func:`get_preset`, :func:`stack_params`
- :func:`utility`, :func:`inverse_utility`
- :func:`weight_gain`, :func:`weight_loss` (and the families :func:`tk_weight`,
  :func:`prelec_weight`, :func:`pwl_weight`, and the two-parameter :func:`llo_weight`,
  :func:`prelec2_weight`)
- :func:`cpt_value`, :func:`decision_weights`, :func:`certainty_equivalent` (exact, float64),
  :func:`cpt_value_batched` (exact, many lotteries at once)
- :func:`cpt_estimate`, :func:`cpt_estimate_parts` (batch estimator from samples)

See docs/cpt.md for the formulas and conventions.
"""

from cptmarl.cpt.estimator import CPTEstimate, cpt_estimate, cpt_estimate_parts
from cptmarl.cpt.lottery import (
    DecisionWeights,
    certainty_equivalent,
    cpt_value,
    cpt_value_batched,
    cpt_value_tensor,
    decision_weights,
)
from cptmarl.cpt.params import (
    NUMERIC_FIELDS,
    PRESETS,
    TK_MIN_GAMMA,
    TWO_PARAMETER,
    WEIGHTINGS,
    CPTParams,
    get_preset,
    stack_params,
)
from cptmarl.cpt.utility import UTILITY_EPS, inverse_utility, utility
from cptmarl.cpt.weighting import (
    identity_weight,
    llo_weight,
    prelec2_weight,
    prelec_weight,
    pwl_weight,
    tk_weight,
    weight_gain,
    weight_loss,
)

__all__ = [
    "NUMERIC_FIELDS",
    "PRESETS",
    "TK_MIN_GAMMA",
    "TWO_PARAMETER",
    "UTILITY_EPS",
    "WEIGHTINGS",
    "CPTEstimate",
    "CPTParams",
    "DecisionWeights",
    "certainty_equivalent",
    "cpt_estimate",
    "cpt_estimate_parts",
    "cpt_value",
    "cpt_value_batched",
    "cpt_value_tensor",
    "decision_weights",
    "get_preset",
    "identity_weight",
    "inverse_utility",
    "llo_weight",
    "prelec2_weight",
    "prelec_weight",
    "pwl_weight",
    "stack_params",
    "tk_weight",
    "utility",
    "weight_gain",
    "weight_loss",
]
