"""The per-generation diagnostics row as a typed object (stored as JSON in the archive, as before)."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, Iterator

__all__ = ["GenerationDiagnostics", "as_diagnostics"]


@dataclass(frozen=True)
class GenerationDiagnostics(Mapping):
    """One completed generation's diagnostics: the GA's bookkeeping and the monitor's topology figures.

    Read the fields as attributes (``row.noise_level``); the object is also a
    read-only mapping of the keys it was made from (``row["noise_level"]``,
    ``row.get("noise_level")``, ``dict(row)``), so readers of the older dict
    rows keep working. Units: values in objective units (the user's sign),
    distances in normalised coordinates; None when unknown. The monitor's
    fields are described in :meth:`tao_opt.monitor.TopologyMonitor.diagnose`;
    keys this version does not know (from an older or newer row) are kept in
    :attr:`extra`, so :meth:`to_dict` gives back what :meth:`from_dict` read.
    """

    generation: int | None = None
    n_evaluations: int | None = None
    n_points: int | None = None
    n_failed: int | None = None
    min_points: int | None = None
    verdict: str | None = None
    best_value: float | None = None
    noise_level: float | None = None
    noise_source: str | None = None
    noise_method: str | None = None
    noise_pairs: int | None = None
    noise_multiple: float | None = None
    eps: float | None = None
    curve: str | None = None
    persistent_exact: int | None = None
    persistent_erm: int | None = None
    persistent_one_sided_exact: int | None = None
    erm_converged: bool | None = None
    best_location: str | None = None
    best_is_interior: bool | None = None
    best_on_bounds: bool | None = None
    best_is_persistent_maximum: bool | None = None
    depth: int | None = None
    L: int | None = None
    eps_single_maximum: float | None = None
    box_distance: float | None = None
    spacing: float | None = None
    interior_prominences: tuple[float, ...] | list[float] | None = None
    elite_mean: float | None = None
    elite_size: int | None = None
    recommendation: str | None = None
    analysis_seconds: float | None = None
    noise_global: float | None = None
    noise_global_method: str | None = None
    noise_local: float | None = None
    noise_local_method: str | None = None
    noise_local_dof: int | None = None
    deterministic: bool | None = None
    n_repeats: int | None = None
    basin_fits: bool | None = None
    basin_smooth: bool | None = None
    basin_sloped: bool | None = None
    basin_ratio: float | None = None
    basin_model: str | None = None
    basin_points: int | None = None
    basin_flat: int | None = None
    metric_prominences: tuple[float, ...] | list[float] | None = None
    persistent_metric: int | None = None
    metric_points: int | None = None
    replicate_x: list[list[float]] | None = None
    best_x: list[float] | None = None
    extra: Mapping[str, Any] = field(default_factory=dict)
    _keys: tuple[str, ...] = field(default=(), repr=False, compare=False)

    @classmethod
    def from_dict(cls, row: Mapping[str, Any]) -> "GenerationDiagnostics":
        """The typed row of a mapping (a stored JSON row, a monitor's dict); unknown keys go to ``extra``.

        Raises:
            TypeError: ``row`` is not a mapping.
        """
        if isinstance(row, GenerationDiagnostics):
            return row
        if not isinstance(row, Mapping):
            raise TypeError(f"row must be a mapping, got {type(row).__name__}")
        known = {k: v for k, v in row.items() if k in _FIELDS}
        extra = {k: v for k, v in row.items() if k not in _FIELDS}
        return cls(**known, extra=MappingProxyType(extra), _keys=tuple(row.keys()))

    def to_dict(self) -> dict[str, Any]:
        """The JSON-serialisable dict (the keys it was made from, in their order; every field when made directly)."""
        return {k: self[k] for k in self}

    def replace(self, **changes: Any) -> "GenerationDiagnostics":
        """A copy with some fields (or extra keys) changed."""
        row = self.to_dict()
        row.update(changes)
        return GenerationDiagnostics.from_dict(row)

    # ------------------------------------------------------------------ the read-only mapping

    def __getitem__(self, key: str) -> Any:
        if key in _FIELDS:
            if self._keys and key not in self._keys:
                raise KeyError(key)
            return getattr(self, key)
        return self.extra[key]

    def __iter__(self) -> Iterator[str]:
        if self._keys:
            return iter(self._keys)
        return iter([*(_FIELDS), *self.extra])

    def __len__(self) -> int:
        return len(self._keys) if self._keys else len(_FIELDS) + len(self.extra)

    def __eq__(self, other: object) -> bool:
        if isinstance(other, Mapping):
            return self.to_dict() == dict(other)
        return NotImplemented

    __hash__ = None  # type: ignore[assignment]  # a mapping: not hashable


_FIELDS = tuple(f.name for f in dataclasses.fields(GenerationDiagnostics) if f.name not in ("extra", "_keys"))


def as_diagnostics(row: Any) -> GenerationDiagnostics | None:
    """``row`` as a :class:`GenerationDiagnostics` (None stays None)."""
    return None if row is None else GenerationDiagnostics.from_dict(row)
