"""``gmctl report``: the generations and the evidence of the paper's properties."""

from __future__ import annotations

from pathlib import Path

import click

from gmctl.cli.common import console, emit, info, json_option, store_option


def _mm(value):
    return "-" if value is None else f"{1000 * value:.2f}"


@click.command("report")
@store_option
@click.option("--plot", "plot_dir", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="Also write PNG plots (|S_n|, held-out error, manifold PCA) into this folder.")
@json_option
def command(store_dir, plot_dir, as_json):
    """One line per generation: samples, experiences consumed, |S_n|, GMM components,
    and the held-out positioning error of R beside the kd-tree baseline's.

    P.1 holds when |S_n| falls over the evolved generations; P.2 when R's
    error falls. With --json: a list of gmctl.report/1 records on stdout.

    \b
    Example:
      gmctl report
      gmctl report --json | jq '.[-1].holdout_error_m'
      gmctl report --plot report-out/
    """
    from gmctl.report.metrics import generation_rows, properties
    from gmctl.store import Store

    store = Store(store_dir)
    rows = generation_rows(store)
    if not rows:
        info(f"gmctl report: {store_dir} has no generation yet; run 'gmctl dream' or 'gmctl plan' first")
    evidence = properties(rows)
    if as_json:
        emit(rows)
    else:
        from rich.table import Table

        table = Table(title=f"generations in {store_dir}")
        for name in ("gen", "samples", "experiences", "|S_n|", "GMM m", "R error (mm)", "kd-tree error (mm)"):
            table.add_column(name, justify="right")
        for r in rows:
            table.add_row(str(r["generation"]), str(r["samples"]), str(r["experiences"]),
                          str(r["new_samples"]), str(r["components"]), _mm(r["holdout_error_m"]),
                          _mm(r["kdtree_holdout_error_m"]))
        out = console()
        out.print(table)
        for key, label in (("p1_holds", "P.1 |S_n| falls"), ("p2_holds", "P.2 R's error falls")):
            verdict = evidence[key]
            out.print(f"{label}: {'not enough generations' if verdict is None else ('yes' if verdict else 'no')}")
    if plot_dir is not None and rows:
        from gmctl.report.plots import plot_report

        for path in plot_report(store, rows, plot_dir):
            info(f"gmctl report: wrote {path}")
