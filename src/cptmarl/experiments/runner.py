"""Deprecated alias of :mod:`cptmarl.training.runner`."""

from cptmarl.training.runner import *  # noqa: F403
