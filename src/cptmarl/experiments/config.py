"""Deprecated alias of :mod:`cptmarl.training.config`."""

from cptmarl.training.config import *  # noqa: F403
