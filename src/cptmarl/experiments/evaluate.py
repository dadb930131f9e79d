"""Deprecated alias of :mod:`cptmarl.training.evaluate`."""

from cptmarl.training.evaluate import *  # noqa: F403
