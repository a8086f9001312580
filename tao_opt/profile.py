"""Analysis profiles: tao-opt's defaults, or the paper's settings, behind one switch.

``analyze(..., profile="paper")`` (and every caller that takes ``profile=``)
reads its settings from :func:`settings_for`; an argument given explicitly
still overrides the profile. ``"default"`` is tao-opt's choice (the
normalised ERM rule, provably convergent); ``"paper"`` is the rule as
printed (directed ``N + 1`` nearest neighbours, raw inverse-distance
weights), run to its fixed point, with the paper's close-pair noise level.
What the paper leaves open (its beta, the iteration cap, the tie tolerance)
is fixed here and recorded in ``docs/method.md`` with the reasons.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

__all__ = ["Profile", "AnalysisSettings", "settings_for", "PROFILES"]


class Profile(str, Enum):
    """Which settings the analysis uses."""

    DEFAULT = "default"
    PAPER = "paper"


#: The profile names, as accepted by ``profile=``.
PROFILES = tuple(p.value for p in Profile)


@dataclass(frozen=True)
class AnalysisSettings:
    """The settings a profile fixes (see :func:`settings_for`).

    Attributes:
        profile: the profile these settings belong to.
        erm_step: ERM step rule, ``"normalized"`` or ``"paper"``.
        erm_solver: ``"active-set"`` or ``"iterate"``.
        erm_alpha: ERM step parameter; None for the rule's own default.
        erm_beta_factor: the ERM stopping threshold is ``beta = erm_beta_factor
            * (max y - min y) * sqrt(M)`` (objective units), see :meth:`erm_beta`.
        erm_max_iter: cap on ERM iteration steps per level.
        noise_estimator: ``"close-pairs"`` (the paper's N_L) or ``"corrected"``.
        noise_scope: where the decision level is measured: ``"local"`` (near the
            best point when the data gives it) or ``"global"`` (all the data: the paper's).
        tie_tol: a neighbour within ``tie_tol * (max y - min y)`` is not lower.
        maximality: ``"strict"``: a neighbour must be lower (by more than the
            tie tolerance) for Property 1. The paper writes ``<=``; no profile
            uses it (with ``<=`` every point of a plateau would be a maximum,
            and the ERM's fixed points have plateaus).
    """

    profile: Profile
    erm_step: str
    erm_solver: str
    erm_alpha: float | None
    erm_beta_factor: float
    erm_max_iter: int
    noise_estimator: str
    tie_tol: float
    noise_scope: str = "local"
    maximality: str = "strict"

    def erm_beta(self, value_range: float, n_points: int) -> float:
        """The ERM's beta for data of this range (objective units) and size: ``factor * range * sqrt(M)``."""
        return self.erm_beta_factor * float(value_range) * math.sqrt(int(n_points))


_SETTINGS = {
    Profile.DEFAULT: AnalysisSettings(
        profile=Profile.DEFAULT,
        erm_step="normalized",
        erm_solver="active-set",
        erm_alpha=None,
        erm_beta_factor=1e-5,
        erm_max_iter=5000,
        noise_estimator="corrected",
        tie_tol=1e-9,
        noise_scope="local",
    ),
    Profile.PAPER: AnalysisSettings(
        profile=Profile.PAPER,
        erm_step="paper",
        erm_solver="iterate",
        erm_alpha=None,
        erm_beta_factor=1e-6,
        erm_max_iter=100_000,
        noise_estimator="close-pairs",
        tie_tol=1e-9,
        noise_scope="global",
    ),
}


def settings_for(profile: Profile | str = Profile.DEFAULT) -> AnalysisSettings:
    """The :class:`AnalysisSettings` of ``profile`` (a :class:`Profile` or its name).

    Raises:
        ValueError: ``profile`` is not one of :data:`PROFILES`; the message names it.
    """
    try:
        key = Profile(profile)
    except ValueError:
        raise ValueError(f"profile must be one of {PROFILES}, got {profile!r}") from None
    return _SETTINGS[key]
