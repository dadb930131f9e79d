"""cptmarl.fit: CPT fitted to people's certainty equivalents and choices.

Public API:

- data: :func:`load_data`, :func:`tk92_table3`, :func:`read_ce_csv`, :func:`read_choice_csv`,
  :func:`read_choices13k`, :func:`split_by_problem`, :class:`FitData`
- models: :class:`ModelSpec` (cpt / eu / ev, any weighting, fixed parameters), :func:`predict`
- fitting: :func:`fit` (Levenberg-Marquardt, bootstrap CIs, identifiability), :func:`recover`
- profiles: :func:`load_fit_params` (a ``params.json`` as :class:`~cptmarl.cpt.CPTParams`)

See docs/fit.md. This package imports only :mod:`cptmarl.cpt` (and :mod:`cptmarl.errors`).
"""

from cptmarl.fit.data import (
    FitData,
    Lotteries,
    load_data,
    read_ce_csv,
    read_choice_csv,
    read_choices13k,
    split_by_problem,
    tk92_table3,
)
from cptmarl.fit.fitting import FitResult, fit
from cptmarl.fit.models import ModelSpec, predict
from cptmarl.fit.profile import load_fit_params
from cptmarl.fit.recovery import RecoveryResult, recover

__all__ = [
    "FitData",
    "FitResult",
    "Lotteries",
    "ModelSpec",
    "RecoveryResult",
    "fit",
    "load_data",
    "load_fit_params",
    "predict",
    "read_ce_csv",
    "read_choice_csv",
    "read_choices13k",
    "recover",
    "split_by_problem",
    "tk92_table3",
]
