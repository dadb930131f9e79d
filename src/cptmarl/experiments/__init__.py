"""Deprecated: the 0.1 location of the training modules, now :mod:`cptmarl.training`.

``cptmarl.experiments.{config,runner,evaluate}`` still import (with a DeprecationWarning) so
that code written against 0.1 keeps running; new code imports ``cptmarl.train`` etc.
"""

import warnings

warnings.warn(
    "cptmarl.experiments moved to cptmarl.training (and cptmarl.reproduction); "
    "import cptmarl.train / cptmarl.evaluate / cptmarl.load_config instead",
    DeprecationWarning,
    stacklevel=2,
)
