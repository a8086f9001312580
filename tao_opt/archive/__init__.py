"""The evaluation archive: every candidate asked and every result told.

In memory (``Archive()``) or in a SQLite file (``Archive("run.sqlite")``),
with the paper's data cleaning (repeated points merged) in :meth:`Archive.points`.
"""

from tao_opt.archive.core import Archive
from tao_opt.archive.locking import ArchiveLockedError, is_archive_file
from tao_opt.archive.record import Record

__all__ = ["Archive", "ArchiveLockedError", "Record", "is_archive_file"]
