"""``gmctl store``: verify the store, list its generations, describe its layout, clean leftovers."""

from __future__ import annotations

from pathlib import Path

import click

from gmctl.cli.common import (
    always_json_option,
    csv_option,
    emit,
    info,
    json_option,
    print_table,
    store_option,
    wait_option,
)


@click.group()
def command() -> None:
    """Verify the store, list its generations, describe its layout.

    \b
    Example:
      gmctl store verify && gmctl store log
      gmctl store log --json | jq .new_samples
    """


@command.command()
@store_option
@json_option
def verify(store_dir: Path, as_json: bool) -> None:
    """Check every file of the store; exit 0 when sound, 4 on any damage.

    Checks each file's schema version, its content_sha256 against its content, the
    expected datasets and shapes, and the lineage (parents present with the recorded
    checksum, indices contiguous from 0, consumed experience batches present). One line
    per problem on stderr; leftover .tmp-* files and stray files are warnings.

    \b
    Example:
      gmctl store verify --store ./store
      gmctl store verify --json | jq '.problems[].message'
    """
    from gmctl.errors import StoreError
    from gmctl.workflow.store import check_store

    report = check_store(store_dir)
    for problem in report.problems:
        info(problem.line())
    if as_json:
        emit(report.to_record())
    if not report.sound:
        raise StoreError(f"{store_dir} is damaged: {len(report.errors)} error(s), "
                         f"{len(report.warnings)} warning(s) (listed above)")
    info(f"{store_dir}: sound ({report.files_checked} files: {report.generations} generations, "
         f"{report.experience_batches} experience batches, {report.rstar_models} R* models, "
         f"{report.evaluations} evaluations, {report.cache_files} cache files; {len(report.warnings)} warning(s))")


@command.command()
@store_option
@json_option
@csv_option
def log(store_dir: Path, as_json: bool, as_csv: bool) -> None:
    """The generations, oldest first: a table on stdout, NDJSON with --json, CSV with --csv.

    Each line: index, created, manifold samples, consumed experiences, new samples
    |S_n|, GMM components, seed. Reads only attributes (fast on large stores).

    \b
    Example:
      gmctl store log
      gmctl store log --json | jq -c '[.generation, .samples, .new_samples]'
    """
    from gmctl.workflow.store import store_log

    records = store_log(store_dir)
    if as_json:
        for record in records:
            emit(record)
        return
    if not records:
        info(f"{store_dir}: no generations yet; run gmctl dream")
        return
    shown = lambda v: "-" if v is None else str(v)  # noqa: E731
    rows = [(str(r["generation"]), r["created"][:19].replace("T", " "), str(r["samples"]), str(r["experiences"]),
             shown(r["new_samples"]), shown(r["components"]), str(r["seed"])) for r in records]
    columns = ("gen", "created (UTC)", "samples", "experiences", "|S_n|", "components", "seed")
    print_table(f"generations in {store_dir}", columns, rows, as_csv,
                right=[c for c in columns if c != "created (UTC)"])


@command.command()
@store_option
@always_json_option
def describe(store_dir: Path) -> None:
    """The store's files, groups, datasets (dtype, shape) and attributes as one JSON document.

    The document follows schemas/gmctl.store.v1.json, the written form of the layout.

    \b
    Example:
      gmctl store describe | jq '.files[] | {path, datasets}'
    """
    from gmctl.workflow.store import describe

    emit(describe(store_dir))


@command.command()
@store_option
@wait_option
@click.option("--cache", "drop_cache", is_flag=True, help="Also delete the cache (rebuilt on demand).")
@always_json_option
def clean(store_dir: Path, wait_s: float, drop_cache: bool) -> None:
    """Delete leftovers of interrupted writes (.tmp-* files) whose writer is gone.

    Takes the writer lock (fails with exit 5 while a dream or training runs, unless
    --wait gives it time). Temporary files of live processes are kept.

    \b
    Example:
      gmctl store clean --wait 60
      gmctl store clean --cache
    """
    from gmctl.workflow.store import clean_store

    record = clean_store(store_dir, wait_s, drop_cache)
    for path in record["removed"]:
        info(f"removed {path}")
    emit(record)
