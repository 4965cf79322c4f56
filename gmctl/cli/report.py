"""``gmctl report``: the generations and the evidence of the paper's properties."""

from __future__ import annotations

from pathlib import Path

import click
from click.core import ParameterSource

from gmctl.cli.common import (
    csv_option,
    emit,
    info,
    json_option,
    print_table,
    progress,
    seed_option,
    store_option,
    table_console,
)
from gmctl.cli.plan import planner_options
from gmctl.report.evaluate import DEFAULT_GRASPS

#: Options that only mean something with --evaluate.
EVALUATION_OPTIONS = ("objects", "grasps", "generations", "iterations", "attempts", "seed")


def _mm(value):
    return "-" if value is None else f"{1000 * value:.2f}"


def _verdict(value):
    return "not enough numbers" if value is None else ("yes" if value else "no")


@click.command("report")
@store_option
@click.option("--plot", "plot_dir", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="Also write PNG plots (|S_n|, held-out error, manifold PCA; with --evaluate "
                   "epsilon_per_object.png, with --rstar rstar_vs_r.png) into this folder.")
@click.option("--evaluate", is_flag=True,
              help="Also evaluate the heuristics by planning grasps per object and generation (P.2-P.4).")
@click.option("--objects", default=None, metavar="A,B,...",
              help="Objects to plan on (default rivella,box,pen,jug,ball,key and every built-in object "
                   "the store has experiences on).")
@click.option("--grasps", type=click.IntRange(min=1), default=DEFAULT_GRASPS, show_default=True,
              help="Grasps per object, heuristic and generation.")
@click.option("--generations", default="all", show_default=True, metavar="all|last|0,5,10|0-100:10",
              help="Generations to evaluate.")
@click.option("--rstar", is_flag=True,
              help="Also compare R with the newest R* at the last evaluated generation (Fig. 9); "
                   "implies --evaluate. Exit 6 when the store has no R*.")
@click.option("--paper", "paper_dir", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="Write the paper's figures (Fig. 4, 6, 7, 8, 9, P.5; PNG, SVG, CSV) and paper.md into "
                   "this folder, from the stores of gmctl evolve (see --stores).")
@click.option("--stores", "stores_root", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="With --paper: a folder of stores, one per preset (balanced, balanced-random, "
                   "aggressive, conservative; default: --store alone, as balanced).")
@planner_options
@seed_option
@json_option
@csv_option
@click.pass_context
def command(ctx, store_dir, plot_dir, evaluate, objects, grasps, generations, rstar, paper_dir, stores_root,
            iterations, attempts, seed, as_json, as_csv):
    """One line per generation: samples, experiences consumed, |S_n|, GMM components,
    and the held-out positioning error of R beside the kd-tree baseline's.

    P.1 is shown when |S_n| falls over the evolved generations, P.2 when R's error on
    the fixed held-out set (generation 0's) falls: a one-sided Mann-Kendall test at
    alpha 0.05 and a last/first window ratio whose bootstrap CI lies below 1. With
    --json: a list of gmctl.report/1 records on stdout.

    With --evaluate, each selected generation's R (and the kd-tree baseline) plans
    --grasps grasps on every object with the same seed, and the report shows the
    positioning error epsilon before post-optimisation per object and generation
    (Fig. 7, 8: P.2, P.3) and, with --rstar, R against R* (Fig. 9: P.4). Results are
    cached in the store, so a second report does not plan again. With --json it prints
    one gmctl.report_full/1 object instead of the list.

    \b
    Examples:
      gmctl report
      gmctl report --json | jq '.[-1].holdout_error_m'
      gmctl report --plot report-out/
      gmctl report --evaluate --generations 0-100:10 --grasps 10 --plot report-out/
      gmctl report --evaluate --rstar --generations last --json | jq .properties.p4
      gmctl report --paper paper-out/ --stores paper-store/
    """
    from gmctl.report.metrics import generation_rows, properties
    from gmctl.store import Store

    if stores_root is not None and paper_dir is None:
        raise click.UsageError("--stores only applies with --paper DIR", ctx=ctx)
    if paper_dir is not None:
        _paper(ctx, paper_dir, stores_root if stores_root is not None else store_dir, as_json)
        return

    evaluate = evaluate or rstar
    if not evaluate:
        given = [name for name in EVALUATION_OPTIONS
                 if ctx.get_parameter_source(name) not in (ParameterSource.DEFAULT, None)]
        if given:
            raise click.UsageError(f"--{given[0]} only applies with --evaluate (or --rstar)", ctx=ctx)
    if seed < 0:
        raise click.BadParameter(f"the seed must be >= 0, got {seed}", ctx=ctx, param_hint="'--seed'")

    store = Store(store_dir)
    rows = generation_rows(store)
    if not rows:
        info(f"gmctl report: {store_dir} has no generation yet; run 'gmctl dream' or 'gmctl plan' first")
    evidence = properties(rows)
    full = _evaluate(store, rows, evidence, objects, grasps, generations, rstar, iterations, attempts, seed) \
        if evaluate else None

    if as_json:
        emit(full if full is not None else rows)
    else:
        _print_generations(store_dir, rows, evidence, as_csv)
        if full is not None and full["evaluation"] and not as_csv:
            _print_evaluation(full)
    if plot_dir is not None and rows:
        from gmctl.report.plots import plot_evaluation, plot_report

        written = plot_report(store, rows, plot_dir)
        if full is not None and full["evaluation"]:
            written += plot_evaluation(full["evaluation"], full["properties"]["p3"], plot_dir)
        for path in written:
            info(f"gmctl report: wrote {path}")


def _evaluate(store, rows, evidence, objects, grasps, generations, rstar, iterations, attempts, seed) -> dict:
    """Plan (or read from the cache) the evaluation records; the gmctl.report_full/1 object."""
    from gmctl.objects import builtin_names
    from gmctl.report.evaluate import (
        DEFAULT_OBJECTS,
        Evaluator,
        evaluate_generation,
        parse_generations,
    )
    from gmctl.report.properties import evaluation_properties, experienced_objects

    chosen = parse_generations(generations, [r["generation"] for r in rows])
    experienced = experienced_objects(store) if rows else {}
    if objects is None:
        builtin = set(builtin_names())
        extra = sorted({o for objs in experienced.values() for o in objs if o in builtin} - set(DEFAULT_OBJECTS))
        names = list(DEFAULT_OBJECTS) + extra
    else:
        names = list(dict.fromkeys(n.strip() for n in objects.split(",") if n.strip()))
        if not names:
            raise click.BadParameter("name at least one object, e.g. --objects rivella,box",
                                     param_hint="'--objects'")
    evaluator = Evaluator(store, grasps, seed, iterations, attempts)
    loaded = [evaluator.grasp_object(n) for n in names]  # a bad name fails before any planning
    if rstar and chosen:
        evaluator.rstar()  # no R*: exit 6 before any planning
    records = []
    total = len(chosen) * len(loaded) * 2 + (len(loaded) if rstar and chosen else 0)
    with progress("evaluating heuristics by planning", total) as advance:
        for g in chosen:
            kinds = ("forest", "kdtree", "rstar") if rstar and g == chosen[-1] else ("forest", "kdtree")
            records += evaluate_generation(store, g, loaded, grasps, seed, kinds, evaluator=evaluator,
                                           progress=advance)
    if chosen:
        info(f"gmctl report: {evaluator.planned + evaluator.cached} evaluations "
             f"({evaluator.cached} from the cache, {evaluator.planned} planned, {grasps} grasps each)")
    verdicts = evaluation_properties(records, experienced)
    return {"schema": "gmctl.report_full/1", "generations": rows, "evaluation": records,
            "properties": {"holdout": evidence, **verdicts},
            "settings": {"objects": names, "grasps": grasps, "seed": seed, "generations": chosen, "rstar": rstar,
                         "rstar_generation": chosen[-1] if rstar and chosen else None,
                         "iterations": iterations, "attempts": attempts}}


def _paper(ctx, paper_dir, root, as_json):
    """``--paper DIR``: the paper's figures and paper.md (evaluations are read, never planned here)."""
    from gmctl.report.paper import write_paper

    if ctx.get_parameter_source("evaluate") not in (ParameterSource.DEFAULT, None) or \
            ctx.get_parameter_source("rstar") not in (ParameterSource.DEFAULT, None):
        raise click.UsageError("--paper reads the evaluations gmctl evolve stored; drop --evaluate / --rstar",
                               ctx=ctx)
    with progress("drawing the paper's figures", None):
        result = write_paper(root, paper_dir)
    if as_json:
        emit(result)
    for key, verdict in result["verdicts"].items():
        info(f"{key.upper().replace('P', 'P.')}: {_verdict(verdict['holds'])} ({verdict['ours']})")
    info(f"gmctl report: {len(result['files'])} files in {paper_dir} (paper.md lists the verdicts)")


def _print_generations(store_dir, rows, evidence, as_csv=False):
    columns = ("gen", "samples", "experiences", "|S_n|", "GMM m", "R error (mm)", "kd-tree error (mm)")
    cells = [(str(r["generation"]), str(r["samples"]), str(r["experiences"]), str(r["new_samples"]),
              str(r["components"]), _mm(r["holdout_error_m"]), _mm(r["kdtree_holdout_error_m"])) for r in rows]
    notes = [f"GMM m per generation: {' '.join(str(m) for m in evidence['components_sequence'])}",
             f"P.1 {evidence['p1']['sentence']}", f"P.2 {evidence['p2']['sentence']}"]
    print_table(f"generations in {store_dir}", columns, cells, as_csv, notes=notes, right=columns)


def _print_evaluation(full):
    from rich import box
    from rich.table import Table

    records, verdicts = full["evaluation"], full["properties"]
    names = full["settings"]["objects"]
    out = table_console()
    p2 = {o["object"]: o for o in verdicts["p2"]["objects"]}
    experienced = {e["generation"]: e["objects"] for e in verdicts["p3"]["experienced"]}
    by_key = {(r["generation"], r["object"]["name"], r["heuristic"]): r for r in records}

    grasps = full["settings"]["grasps"]
    table = Table(title=f"epsilon before post-optimisation (mm) of R, mean of {grasps} planned grasps "
                        "(Fig. 7, 8; * = experienced object)", box=box.SIMPLE_HEAD, padding=(0, 1),
                  pad_edge=False)
    table.add_column("gen", justify="right", no_wrap=True)
    for name in names:
        table.add_column(name + ("*" if p2.get(name, {}).get("trained") else ""), justify="right", no_wrap=True)
    table.add_column("valid", justify="right", no_wrap=True)
    for g in full["settings"]["generations"]:
        cells = [by_key.get((g, n, "forest")) for n in names]
        valid = sum(c["valid"] for c in cells if c) / max(1, sum(c["grasps"] for c in cells if c))
        table.add_row(str(g), *[_mm(c["error_before_m"]["mean"]) if c else "-" for c in cells], f"{100 * valid:.0f}%")
    table.add_row("kd-tree", *[_mm(p2[n]["kdtree_m"]) if n in p2 else "-" for n in names], "", style="dim",
                  end_section=False)
    table.add_row("slope/gen", *[("-" if p2.get(n, {}).get("slope_m_per_generation") is None
                                  else f"{1000 * p2[n]['slope_m_per_generation']:+.2f}") for n in names], "",
                  style="bold")
    out.print(table)
    out.print("experienced (from the consumed batches): " + _runs(experienced))
    v2 = verdicts["p2"]
    out.print(f"P.2 R's epsilon falls (Mann-Kendall, alpha 0.05, last/first window CI below 1): on the "
              f"experienced objects {_verdict(v2['training_objects_hold'])}, on the others "
              f"{_verdict(v2['other_objects_hold'])}")
    v3 = verdicts["p3"]
    if not v3["introductions"]:
        out.print("P.3 no new object was introduced after the first experiences: nothing to check")
    for intro in v3["introductions"]:
        earlier = ", ".join(f"{e['object']} " + ("-" if e["rise_m"] is None else f"{1000 * e['rise_m']:+.2f} mm")
                            for e in intro["earlier"]) or "none evaluated"
        out.print(f"P.3 {', '.join(intro['objects'])} introduced at generation {intro['generation']}: "
                  f"change of the earlier objects' mean epsilon since then: {earlier}; no significant rise "
                  f"(Mann-Whitney, alpha 0.05) and its CI <= {1000 * v3['rise_tolerance_m']:.1f} mm: "
                  f"{_verdict(intro['holds'])}")
        for e in intro["earlier"]:
            out.print(f"    {e['test']['sentence']}", markup=False)
    if verdicts["p4"] is not None:
        _print_rstar(full, by_key, out)


def _runs(experienced: dict) -> str:
    """``gen 1-4: box, rivella; gen 5-6: ...``: the experienced objects, generations with the same set joined."""
    runs = []
    for g in sorted(experienced):
        objects = ", ".join(experienced[g]) or "none"
        if runs and runs[-1][2] == objects and runs[-1][1] == g - 1:
            runs[-1][1] = g
        else:
            runs.append([g, g, objects])
    return "; ".join(f"gen {a}{'' if a == b else f'-{b}'}: {o}" for a, b, o in runs) or "none"


def _print_rstar(full, by_key, out):
    from rich.table import Table

    g = full["settings"]["rstar_generation"]
    table = Table(title=f"R vs R* at generation {g} (Fig. 9; mean ± std of {full['settings']['grasps']} grasps)")
    for name, justify in (("object", "left"), ("heuristic", "left"), ("Err (cm)", "right"), ("Q", "right"),
                          ("Time (s)", "right"), ("valid", "right")):
        table.add_column(name, justify=justify, no_wrap=name == "heuristic")

    def pm(stat, scale=1.0, digits=2):
        if stat.get("mean") is None:
            return "-"
        return f"{scale * stat['mean']:.{digits}f} ± {scale * stat['std']:.{digits}f}"

    for row in full["properties"]["p4"]["objects"]:
        for kind in ("forest", "rstar"):
            r = by_key.get((g, row["object"], kind))
            if r is None:
                continue
            label = "R" if kind == "forest" else ("R* -> R" if r["fallback"] else "R*")
            table.add_row(row["object"] if kind == "forest" else "", label, pm(r["error_before_m"], 100),
                          pm(r["quality"]), pm(r["time_s"]), f"{r['valid']}/{r['grasps']}",
                          style=None if kind == "forest" else "bold")
    out.print(table)
    p4 = full["properties"]["p4"]
    unknown = [o["object"] for o in p4["objects"] if not o["known"]]
    note = f" (R* -> R: R* does not cover {', '.join(unknown)}, so R planned)" if unknown else ""
    out.print(f"P.4 R* plans as well (TOST: Err within +-{1000 * p4['error_margin_m']:.0f} mm, Q within "
              f"+-{100 * p4['quality_tolerance']:.0f}% of R's) and faster (mean-time ratio CI below 1): "
              f"{_verdict(p4['holds'])}{note}")
    for row in p4["objects"]:
        for test in row["tests"].values():
            if test is not None:
                out.print(f"    {test['sentence']}", markup=False)
