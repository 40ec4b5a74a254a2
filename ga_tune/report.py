"""``ga-tune report DIR``: a table of the best evaluations and the GA progress plots of the dissertation.

The plots (Figs 3.10-3.12: quantities "vs times GA fitness function evaluated") are drawn against the evaluations
in the order they finished; chromosomes served from the journal (``cached``) are not evaluations and are left out.

* fitness: each evaluation, the best so far and the running median over the last ``population`` evaluations;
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
    failed = [i for i, f in enumerate(fitness) if f is None]
    if failed and ok:
        axes[0].scatter(x[failed], [min(fitness[i] for i in ok)] * len(failed), marker="x", color="red", label="failed")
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


def report(run_dir: str | Path, *, top: int = 10, console: Any = None) -> Path:
    """Print the summary and the ``top`` evaluations; write ``report/ga_progress.png`` and ``report/summary.md``."""
    from rich.console import Console
    from rich.table import Table

    run = RunDirectory(run_dir)
    config = run.read_config()
    records = Journal(run.journal).records() if run.journal.exists() else []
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
            *[_format(r["params"][n]) for n in names],
        ]
        for i, r in enumerate(ranked)
    ]
    statuses = {s: sum(r["status"] == s for r in records) for s in sorted({r["status"] for r in records})}
    best = best_record(records)
    summary = (
        f"{len(rows)} evaluations ({sum(r['cached_from'] is not None for r in records)} more served from the journal); "
        f"status {statuses}; total evaluation time {sum(r['wall_time'] for r in rows):.0f} s; "
        f"best fitness {_format(best['fitness']) if best else '-'}"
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
