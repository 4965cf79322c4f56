"""``gmctl experience add`` as a library call: experiences made elsewhere checked and written as a batch."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable

from gmctl.errors import EmptyInputError
from gmctl.records.importing import experience_records, records_to_batch, summarise
from gmctl.store import Store

IMPORT_SCHEMA = "gmctl.import/1"


@dataclass(frozen=True)
class ImportResult:
    """An import: the ``gmctl.import/1`` record, and how many input records were no experience."""

    record: dict
    skipped: int

    @property
    def count(self) -> int:
        return int(self.record["count"])


def import_experiences(records: Iterable[tuple[int, Any]], store_dir: str | Path, dry_run: bool = False,
                       where: str = "the input") -> ImportResult:
    """Check every record (a bad one rejects all, naming its line), then write them as one batch.

    Parameters
    ----------
    records : iterable of (line, record)
        Experience records (``gmctl.experience/1``), or gmctl's grasp and outcome records (those
        that are no experience, invalid plans and failed executions, are skipped).
    store_dir : path
    dry_run : bool
        Check only; write nothing.
    where : str
        The input's name in messages (``stdin``, a file).

    Raises
    ------
    InputError
        ``line N: ...`` for the first bad record (nothing written).
    EmptyInputError
        No record at all (a broken upstream stage of a pipeline must not pass unnoticed).
    """
    kept, skipped = experience_records(records)
    if not kept and not skipped:
        raise EmptyInputError(f"no records in {where}; pipe the output of gmctl execute (or gmctl plan), or "
                              "give a FILE of experience records")
    batch = records_to_batch(kept)
    name = None
    if not dry_run:
        name = Store(store_dir).add_experiences(batch, source="import")
    record = {"schema": IMPORT_SCHEMA, "store": str(store_dir), "batch": name, "count": len(batch),
              **summarise(batch)}
    return ImportResult(record, skipped)


__all__ = ["IMPORT_SCHEMA", "ImportResult", "import_experiences"]
