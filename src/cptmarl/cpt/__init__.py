"""cptmarl.cpt: Cumulative Prospect Theory math (pure, batched, differentiable torch).

Public API:

- [`CPTParams`][cptmarl.cpt.CPTParams], ``PRESETS``,
[`get_preset`][cptmarl.cpt.get_preset], [`stack_params`][cptmarl.cpt.stack_params]
- ``utility``, [`inverse_utility`][cptmarl.cpt.inverse_utility]
- [`weight_gain`][cptmarl.cpt.weight_gain], [`weight_loss`][cptmarl.cpt.weight_loss] (and the
families [`tk_weight`][cptmarl.cpt.tk_weight],
  [`prelec_weight`][cptmarl.cpt.prelec_weight], [`pwl_weight`][cptmarl.cpt.pwl_weight], and the
  two-parameter [`llo_weight`][cptmarl.cpt.llo_weight],
  [`prelec2_weight`][cptmarl.cpt.prelec2_weight])
- [`cpt_value`][cptmarl.cpt.cpt_value], [`decision_weights`][cptmarl.cpt.decision_weights],
[`certainty_equivalent`][cptmarl.cpt.certainty_equivalent] (exact, float64),
  [`cpt_value_batched`][cptmarl.cpt.cpt_value_batched] (exact, many lotteries at once)
- [`cpt_estimate`][cptmarl.cpt.cpt_estimate],
[`cpt_estimate_parts`][cptmarl.cpt.cpt_estimate_parts] (batch estimator from samples)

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
