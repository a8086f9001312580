"""Stop-rule lists for the tests."""

from __future__ import annotations

from tao_opt.stopping import OneBasinTest, default_stop_rules


def without_one_basin_test():
    """The default rules without the noise-free test for one basin (0041): a noise-free run without a verdict
    goes to the budget, whose end (model steps, polish) a test then sees."""
    return [r for r in default_stop_rules() if not isinstance(r, OneBasinTest)]
