"""Moved to :mod:`tao_opt.topology.regression` (pure numerics); this re-export goes once every import is updated."""

from tao_opt.topology.regression import *  # noqa: F401,F403
from tao_opt.topology.regression import __all__  # noqa: F401
