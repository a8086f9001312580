"""Moved to :mod:`tao_opt.topology.ridge` (pure numerics); this re-export goes once every import is updated."""

from tao_opt.topology.ridge import *  # noqa: F401,F403
from tao_opt.topology.ridge import __all__  # noqa: F401
