"""cptmarl.fit: CPT fitted to people's certainty equivalents and choices.

Public API:

- data: [`load_data`][cptmarl.fit.load_data], [`tk92_table3`][cptmarl.fit.tk92_table3],
  [`read_ce_csv`][cptmarl.fit.read_ce_csv], [`read_choice_csv`][cptmarl.fit.read_choice_csv],
  [`read_choices13k`][cptmarl.fit.read_choices13k],
  [`read_bruhin2010`][cptmarl.fit.read_bruhin2010] (Bruhin et al. 2010's files),
  [`select_where`][cptmarl.fit.select_where], [`split_by_problem`][cptmarl.fit.split_by_problem],
  [`FitData`][cptmarl.fit.FitData]
- models: [`ModelSpec`][cptmarl.fit.ModelSpec] (cpt / eu / ev, any weighting, fixed
  parameters), [`predict`][cptmarl.fit.predict]
- fitting: [`fit`][cptmarl.fit.fit] (Levenberg-Marquardt, bootstrap CIs, identifiability),
  [`recover`][cptmarl.fit.recover]
- populations (CEs normal with one sd per subject and domain, Bruhin et al. 2010):
  [`fit_likelihood`][cptmarl.fit.fit_likelihood] (one set for everyone),
  [`fit_subjects`][cptmarl.fit.fit_subjects] (one per subject),
  [`fit_mixture`][cptmarl.fit.fit_mixture] (C types by EM)
- profiles: [`load_fit_params`][cptmarl.fit.load_fit_params] (a ``params.json`` as
  [`CPTParams`][cptmarl.cpt.CPTParams]), [`load_population`][cptmarl.fit.load_population] (a
  mixture's types and shares)

See docs/fit.md. This package imports only [`cptmarl.cpt`][cptmarl.cpt] (and
``cptmarl.errors``).
"""

from cptmarl.fit.bruhin import read_bruhin2010
from cptmarl.fit.data import (
    FitData,
    Lotteries,
    read_ce_csv,
    read_choice_csv,
    read_choices13k,
    split_by_problem,
    tk92_table3,
)
from cptmarl.fit.fitting import FitResult, fit
from cptmarl.fit.likelihood_fit import fit_likelihood
from cptmarl.fit.loading import load_data
from cptmarl.fit.mixture import MixtureResult, fit_mixture
from cptmarl.fit.models import ModelSpec, predict
from cptmarl.fit.profile import load_fit_params, load_population
from cptmarl.fit.recovery import RecoveryResult, recover
from cptmarl.fit.subjects import SubjectFits, fit_subjects
from cptmarl.fit.where import select_where

__all__ = [
    "FitData",
    "FitResult",
    "Lotteries",
    "MixtureResult",
    "ModelSpec",
    "RecoveryResult",
    "SubjectFits",
    "fit",
    "fit_likelihood",
    "fit_mixture",
    "fit_subjects",
    "load_data",
    "load_fit_params",
    "load_population",
    "predict",
    "read_bruhin2010",
    "read_ce_csv",
    "read_choice_csv",
    "read_choices13k",
    "recover",
    "select_where",
    "split_by_problem",
    "tk92_table3",
]
