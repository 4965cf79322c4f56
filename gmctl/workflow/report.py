"""``gmctl report`` as a library call: the generations, the held-out evidence (P.1, P.2) and, when
asked, the evaluation by planning (P.2-P.4) and the plots.

:func:`report` reads one row per generation and the verdicts on them; with
``ReportSettings.evaluate`` it plans (or reads from the store's cache) the evaluation records
of the chosen generations and objects (:func:`evaluate_report`), the ``gmctl.report_full/1``
object; with ``plot_dir`` it writes the PNG plots.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from gmctl import defaults
from gmctl.errors import InputError
from gmctl.lazy import LazyModule
from gmctl.report.metrics import generation_rows, properties
from gmctl.report.properties import evaluation_properties, experienced_objects
from gmctl.store import Store
from gmctl.workflow.hooks import SILENT, Hooks

# A report of the generations needs neither the planner nor the meshes nor matplotlib: they are
# imported when it evaluates by planning or plots (a gmctl report process: 2.2 s -> 0.95 s).
_evaluate = LazyModule("gmctl.report.evaluate")
_objects = LazyModule("gmctl.objects")
_plots = LazyModule("gmctl.report.plots")

REPORT_FULL_SCHEMA = "gmctl.report_full/1"
#: The defaults of report.evaluate and of the planner, from gmctl.defaults (which imports nothing).
DEFAULT_OBJECTS = defaults.EVALUATION_OBJECTS
DEFAULT_GRASPS = defaults.EVALUATION_GRASPS
DEFAULT_ITERATIONS = defaults.PLANNER_ITERATIONS
DEFAULT_ATTEMPTS = defaults.PLANNER_ATTEMPTS


@dataclass(frozen=True)
class ReportSettings:
    """What a report shows beyond the generations.

    Attributes
    ----------
    evaluate : bool
        Evaluate the heuristics by planning (P.2-P.4); implied by ``rstar``.
    objects : tuple of str or None
        Objects to plan on; None: ``DEFAULT_OBJECTS`` and every built-in object the store has
        experiences on.
    grasps : int
        Grasps per object, heuristic and generation.
    generations : str
        ``all``, ``last``, ``0,5,10`` or ``0-100:10``.
    rstar : bool
        Also R against the newest R* at the last evaluated generation (Fig. 9).
    iterations, attempts, seed : int
        The planner's settings and seed.
    plot_dir : Path or None
        Write the PNG plots there.
    """

    evaluate: bool = False
    objects: tuple[str, ...] | None = None
    grasps: int = DEFAULT_GRASPS
    generations: str = "all"
    rstar: bool = False
    iterations: int = DEFAULT_ITERATIONS
    attempts: int = DEFAULT_ATTEMPTS
    seed: int = 0
    plot_dir: Path | None = None


@dataclass(frozen=True)
class Report:
    """The generation rows (``gmctl.report/1``), their verdicts, the full evaluation (or None) and
    the plots written."""

    rows: list[dict]
    evidence: dict
    full: dict | None = None
    written: list[Path] = field(default_factory=list)


def evaluation_objects(store: Store, rows: list[dict], objects: tuple[str, ...] | None) -> list[str]:
    """The objects to evaluate on: the given ones, or the defaults and the experienced built-in ones."""
    if objects is not None:
        names = list(dict.fromkeys(objects))
        if not names:
            raise InputError("name at least one object to evaluate on, e.g. rivella,box")
        return names
    experienced = experienced_objects(store) if rows else {}
    builtin = set(_objects.builtin_names())
    extra = sorted({o for objs in experienced.values() for o in objs if o in builtin} - set(DEFAULT_OBJECTS))
    return list(DEFAULT_OBJECTS) + extra


def evaluate_report(store: Store, rows: list[dict], evidence: dict, settings: ReportSettings,
                    hooks: Hooks = SILENT) -> dict:
    """Plan (or read from the cache) the evaluation records; the ``gmctl.report_full/1`` object."""
    chosen = _evaluate.parse_generations(settings.generations, [r["generation"] for r in rows])
    experienced = experienced_objects(store) if rows else {}
    names = evaluation_objects(store, rows, settings.objects)
    grasps, seed, rstar = settings.grasps, settings.seed, settings.rstar
    evaluator = _evaluate.Evaluator(store, grasps, seed, settings.iterations, settings.attempts)
    loaded = [evaluator.grasp_object(n) for n in names]  # a bad name fails before any planning
    if rstar and chosen:
        evaluator.rstar()  # no R*: exit 6 before any planning
    records = []
    total = len(chosen) * len(loaded) * 2 + (len(loaded) if rstar and chosen else 0)
    with hooks.progress("evaluating heuristics by planning", total) as advance:
        for g in chosen:
            kinds = ("forest", "kdtree", "rstar") if rstar and g == chosen[-1] else ("forest", "kdtree")
            records += _evaluate.evaluate_generation(store, g, loaded, grasps, seed, kinds, evaluator=evaluator,
                                                     progress=advance)
    if chosen:
        hooks.info(f"{evaluator.planned + evaluator.cached} evaluations ({evaluator.cached} from the cache, "
                   f"{evaluator.planned} planned, {grasps} grasps each)")
    verdicts = evaluation_properties(records, experienced)
    return {"schema": REPORT_FULL_SCHEMA, "generations": rows, "evaluation": records,
            "properties": {"holdout": evidence, **verdicts},
            "settings": {"objects": names, "grasps": grasps, "seed": seed, "generations": chosen, "rstar": rstar,
                         "rstar_generation": chosen[-1] if rstar and chosen else None,
                         "iterations": settings.iterations, "attempts": settings.attempts}}


def report(store_dir: str | Path, settings: ReportSettings = ReportSettings(), hooks: Hooks = SILENT) -> Report:
    """The store's report: generations and verdicts, the evaluation when asked, the plots when asked.

    Parameters
    ----------
    store_dir : path
    settings : ReportSettings
    hooks : Hooks
        A note on an empty store and on the evaluations' cache, a progress bar while planning,
        a note per plot written.

    Raises
    ------
    InputError
        A bad generation selection or object name (before any planning).
    InsufficientDataError
        ``rstar`` and no R* in the store.
    """
    store = Store(store_dir)
    rows = generation_rows(store)
    if not rows:
        hooks.info(f"{store_dir} has no generation yet; run 'gmctl dream' or 'gmctl plan' first")
    evidence = properties(rows)
    full = evaluate_report(store, rows, evidence, settings, hooks) if settings.evaluate or settings.rstar else None
    written: list[Path] = []
    if settings.plot_dir is not None and rows:
        written = _plots.plot_report(store, rows, settings.plot_dir)
        if full is not None and full["evaluation"]:
            written += _plots.plot_evaluation(full["evaluation"], full["properties"]["p3"], settings.plot_dir)
        for path in written:
            hooks.info(f"wrote {path}")
    return Report(rows, evidence, full, written)


__all__ = ["REPORT_FULL_SCHEMA", "Report", "ReportSettings", "evaluate_report", "evaluation_objects", "report"]
