"""``ga-tune report DIR``: a table of the best evaluations and the GA progress plots of the dissertation.

The summary says where the best came from (a random chromosome of the first population, or a child of which
generation) and compares the best of the random first population with the best child: a best from the first
population means that the run so far was random search, not evolution.

The plots (Figs 3.10-3.12: quantities "vs times GA fitness function evaluated") are drawn against the evaluations
in the order they finished; chromosomes served from the journal (``cached``) are not evaluations and are left out.

* fitness: each evaluation, the best (a star), the best so far and the running median over the last ``population``
  evaluations; failed, timed-out and killed evaluations, which have no fitness, each with its own marker on a band
  below all the real points;
* epochs to target (RL targets): each evaluation (unreached ones drawn at ``max_epochs``, hollow) and the best so far;
* median success rate and median test reward over each evaluation's epochs (RL targets), with their running median.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from ga_tune.journal import Journal, atomic_write_text
from ga_tune.tuner import RunDirectory, best_record

#: marker and colour of each status that has no fitness, in the fitness panel
FAILURE_MARKERS = {"failed": ("x", "red"), "timeout": ("v", "darkorange"), "killed": ("s", "purple")}


def _running_median(values: list[float], window: int) -> list[float]:
    out = []
    for i in range(len(values)):
        recent = [v for v in values[max(0, i + 1 - window) : i + 1] if v is not None and math.isfinite(v)]
        out.append(float(np.median(recent)) if recent else math.nan)
    return out


def _mean_over_seeds(record: dict[str, Any], key: str, reduce: Any) -> float | None:
    values = [reduce([v for v in m[key] if v is not None]) for m in record["metrics"] if m.get(key)]
    return float(np.mean(values)) if values else None


def _epochs(record: dict[str, Any]) -> float | None:
    values = [m.get("epochs_to_target") for m in record["metrics"]]
    if record["status"] != "ok" or not values or any(v is None for v in values):
        return None
    return float(np.mean(values))


def progress_table(records: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per real evaluation, in finishing order, with the plotted quantities."""
    rows = []
    for record in records:
        if record["cached_from"] is not None:
            continue
        rows.append(
            {
                "eval_id": record["eval_id"],
                "status": record["status"],
                "fitness": record["fitness"],
                "epochs_to_target": _epochs(record),
                "median_success": _mean_over_seeds(record, "success", np.median) if record["status"] == "ok" else None,
                "median_reward": _mean_over_seeds(record, "reward", np.median) if record["status"] == "ok" else None,
                "wall_time": record["wall_time"],
            }
        )
    return rows


def describe_origin(record: dict[str, Any]) -> str:
    """Where a record's chromosome came from, in words."""
    if record["origin"] == "random" and record.get("generation", 0) == 0:
        return "a random chromosome of the first population"
    if record["origin"] == "child":
        return f"a child bred in generation {record['generation']}"
    return f"a random chromosome drawn in generation {record['generation']} ({record['origin']})"


def provenance(records: list[dict[str, Any]]) -> str:
    """Where the best came from, and the best of the random first population against the best of the children: a
    best from the first population means the run so far was random search, not evolution."""
    best = best_record(records)
    if best is None:
        return "No evaluation succeeded."
    first = best_record([r for r in records if r["origin"] == "random" and r.get("generation", 0) == 0])
    children = best_record([r for r in records if r["origin"] == "child"])
    return (
        f"The best (evaluation {best['eval_id']}) is {describe_origin(best)}; best of the random first population "
        f"{_format(first['fitness']) if first else '-'}, best child {_format(children['fitness']) if children else '-'}."
    )


def plot_progress(rows: list[dict[str, Any]], path: Path, *, window: int, max_epochs: int | None, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rl = any(r["median_success"] is not None for r in rows)
    x = np.arange(1, len(rows) + 1)
    fitness = [r["fitness"] if r["status"] == "ok" else None for r in rows]
    finite = [f if f is not None else -math.inf for f in fitness]
    best = np.maximum.accumulate(finite) if finite else []
    panels = 4 if rl else 1
    figure, axes = plt.subplots(1, panels, figsize=(max(6.0, 4.5 * panels), 3.8), squeeze=False)
    axes = axes[0]

    ok = [i for i, f in enumerate(fitness) if f is not None]
    axes[0].scatter(x[ok], [fitness[i] for i in ok], s=12, alpha=0.5, label="evaluation")
    if ok:
        best_at = max(ok, key=lambda i: (fitness[i], -i))
        axes[0].scatter([x[best_at]], [fitness[best_at]], marker="*", s=120, color="gold", edgecolors="black", label="best")
    # Evaluations without a fitness go on a band below every real point, one marker per way of failing.
    values = [fitness[i] for i in ok] or [0.0]
    span = (max(values) - min(values)) or 1.0
    band = min(values) - 0.12 * span
    failures = [(r["status"], i) for i, r in enumerate(rows) if r["status"] != "ok"]
    if failures:
        axes[0].axhline(min(values) - 0.06 * span, color="gray", linewidth=0.6, linestyle=":")
    for status in sorted({status for status, _ in failures}):
        at = [i for s, i in failures if s == status]
        marker, colour = FAILURE_MARKERS.get(status, ("D", "gray"))
        axes[0].scatter(x[at], [band] * len(at), marker=marker, color=colour, s=24, label=f"{status} ({len(at)}, no fitness)")
    axes[0].plot(x, np.where(np.isfinite(best), best, np.nan), color="black", label="best so far")
    axes[0].plot(x, _running_median(fitness, window), color="tab:orange", label=f"median (last {window})")
    axes[0].set(xlabel="fitness evaluations", ylabel="fitness", title="fitness")
    axes[0].legend(fontsize=7)

    if rl:
        epochs = [r["epochs_to_target"] for r in rows]
        reached = [i for i, e in enumerate(epochs) if e is not None]
        axes[1].scatter(x[reached], [epochs[i] for i in reached], s=12, alpha=0.6, label="reached")
        if max_epochs:
            unreached = [i for i, r in enumerate(rows) if r["status"] == "ok" and epochs[i] is None]
            axes[1].scatter(
                x[unreached], [max_epochs] * len(unreached), s=12, facecolors="none", edgecolors="gray", label="unreached"
            )
        best_epochs = np.minimum.accumulate([e if e is not None else math.inf for e in epochs])
        axes[1].plot(x, np.where(np.isfinite(best_epochs), best_epochs, np.nan), color="black", label="best so far")
        axes[1].set(xlabel="fitness evaluations", ylabel="epochs to target", title="epochs to target")
        axes[1].legend(fontsize=7)
        for axis, key, label in (
            (axes[2], "median_success", "median success rate"),
            (axes[3], "median_reward", "median test reward"),
        ):
            values = [r[key] for r in rows]
            shown = [i for i, v in enumerate(values) if v is not None]
            axis.scatter(x[shown], [values[i] for i in shown], s=12, alpha=0.5, label="evaluation")
            axis.plot(x, _running_median(values, window), color="tab:orange", label=f"median (last {window})")
            axis.set(xlabel="fitness evaluations", ylabel=label, title=label)
            axis.legend(fontsize=7)
    figure.suptitle(title, fontsize=10)
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)


def _format(value: Any) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)


def _format_param(value: Any) -> str:
    """A gene's value; a categorical ``null`` choice is a value, not a missing one ('-')."""
    return "null" if value is None else _format(value)


def report(run_dir: str | Path, *, top: int = 10, console: Any = None) -> Path:
    """Print the summary and the ``top`` evaluations; write ``report/ga_progress.png`` and ``report/summary.md``."""
    from rich.console import Console
    from rich.table import Table

    run = RunDirectory(run_dir)
    config = run.read_config()
    records = Journal(run.journal).records()  # reads only: a live run's half-written last line is skipped
    rows = progress_table(records)
    run.report.mkdir(exist_ok=True)
    max_epochs = config.target_options.get("max_epochs")
    plot_progress(
        rows,
        run.report / "ga_progress.png",
        window=config.population,
        max_epochs=max_epochs,
        title=f"ga-tune {config.target}: {run.path}",
    )

    ranked = sorted((r for r in records if r["status"] == "ok" and r["cached_from"] is None), key=lambda r: -r["fitness"])[
        :top
    ]
    names = list(ranked[0]["params"]) if ranked else []
    columns = ["rank", "eval", "fitness", "epochs", "seconds", *names]
    lines = [
        [
            str(i + 1),
            str(r["eval_id"]),
            _format(r["fitness"]),
            _format(_epochs(r)),
            f"{r['wall_time']:.1f}",
            *[_format_param(r["params"][n]) for n in names],
        ]
        for i, r in enumerate(ranked)
    ]
    statuses = {s: sum(r["status"] == s for r in records) for s in sorted({r["status"] for r in records})}
    best = best_record(records)
    summary = (
        f"{len(rows)} evaluations ({sum(r['cached_from'] is not None for r in records)} more served from the journal); "
        f"status {statuses}; total evaluation time {sum(r['wall_time'] for r in rows):.0f} s; "
        f"best fitness {_format(best['fitness']) if best else '-'}. {provenance(records)}"
    )
    console = console or Console()
    table = Table(*columns, title=f"ga-tune {config.target}: top {len(ranked)} of {run.path}")
    for line in lines:
        table.add_row(*line)
    console.print(table)
    console.print(summary)
    markdown = "\n".join(
        [f"# ga-tune report: {run.path}", "", summary, "", "| " + " | ".join(columns) + " |", "|" + " --- |" * len(columns)]
        + ["| " + " | ".join(line) + " |" for line in lines]
        + ["", "![GA progress](ga_progress.png)", ""]
    )
    atomic_write_text(run.report / "summary.md", markdown)
    return run.report
