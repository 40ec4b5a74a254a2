"""Table 4.1 of the dissertation: success rate, reward and average Q at epoch 25 for DDPG+HER, A10C10 and A20C20.

    python -m benchmarks.reproduce.table_4_1 --envs FetchReach-v4,AuboReach-v0 --seeds 0-2 --n-envs 1,6

Every setting is :class:`sb3_aacher.AACHER` with the dissertation's setup (``zoo_configs/aacher.yml``: lr 1e-3,
gamma 0.98, tau 0.05, action_l2 1, clipped returns, noise_eps 0.2, random_eps 0.3, 3 x 256, HER future k=4,
observations normalised); ``DDPG+HER`` is its A1C1 (one actor, one critic), i.e. baselines' DDPG+HER. With
``--schedule authors`` (the default) the targets are updated once per cycle, with the authors' gradient order,
initialisation and normaliser (the config's keys); ``--schedule per-step`` is SB3's update after every gradient step,
the schedule of the rows run before 2026-12-17. The page gives each schedule its own rows (column ``targets``).

An epoch is 15 cycles x [2 episodes of 50 steps per worker, then 15 gradient steps], then 10 test episodes; after
``--epochs`` (25) the numbers in the table come from ``--test-episodes`` (100) more deterministic test episodes.
``--n-envs 1`` is 25 x 15 x 100 = 37,500 env steps; ``--n-envs 6`` (the authors' ``num_cpu``) 225,000, with the same
number of gradient steps. The authors' MPI workers each sampled a batch of 256 and averaged their gradients, so each of
their gradient steps saw 256 x workers samples; ``--mpi-batch`` does the same here (batch 1536 at 6 workers). Results go
to ``<out>/table_4_1.jsonl`` (a rerun resumes), the page to ``<out>/table_4_1.md`` (and with ``--write-docs`` to
``docs/results/table_4_1.md``).
"""

from __future__ import annotations

import argparse
import itertools
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from benchmarks.reproduce.common import (
    UsageError,
    add_common_arguments,
    check_positive,
    command_line,
    floors,
    latest_groups,
    load_records,
    machine_line,
    main_guard,
    markdown_table,
    mean_range,
    parse_envs,
    parse_seeds,
    plot_curves,
    resolve_outputs,
    run_all,
    schedule_label,
    write_page,
    zoo_gradient_steps,
    zoo_model_and_normalize,
)
from sb3_aacher.experiment import RunSpec

#: ``--smoke``: the flags it overrides
SMOKE = {"seeds": "0", "epochs": 1, "n_cycles": 1, "test_episodes": 10, "floor_episodes": 10}

#: setting -> (actors, critics)
SETTINGS = {"DDPG+HER": (1, 1), "A10C10": (10, 10), "A20C20": (20, 20)}
#: the test success rate whose first epoch the paired table compares
THRESHOLD = 0.85

#: Table 4.1 (epoch 25, 20 runs, 6 workers): success / reward / average Q
PAPER = {
    "DDPG+HER": {
        "AuboReach": (1, -69.3, -5.8),
        "FetchReach-v4": (1, -2.5, -0.04),
        "FetchPush-v4": (0.13, -89.6, -12.84),
        "FetchSlide-v4": (0.016, -90.81, -14.16),
        "FetchPickAndPlace-v4": (0.08, -96.9, -12.9),
    },
    "A10C10": {
        "AuboReach": (1, -63.0, -5.49),
        "FetchReach-v4": (1, -2.5, -0.02),
        "FetchPush-v4": (0.652, -45.0, -5.016),
        "FetchSlide-v4": (0.023, -90.7, -12.74),
        "FetchPickAndPlace-v4": (0.309, -83.4, -9.19),
    },
    "A20C20": {
        "AuboReach": (1, -64.6, -5.66),
        "FetchReach-v4": (1, -2.5, -0.01),
        "FetchPush-v4": (0.647, -51.83, -5.19),
        "FetchSlide-v4": (0.013, -90.8, -13.06),
        "FetchPickAndPlace-v4": (0.339, -81.04, -8.808),
    },
}


def build_spec(setting: str, env_id: str, n_envs: int, args: argparse.Namespace) -> RunSpec:
    """The :class:`RunSpec` of ``setting`` on ``env_id`` with ``n_envs`` workers."""
    n_actors, n_critics = SETTINGS[setting]
    n_batches = zoo_gradient_steps("aacher.yml", env_id)
    hyperparams, normalize_kwargs = zoo_model_and_normalize("aacher.yml", env_id, args.schedule, n_batches)
    hyperparams.update(n_actors=n_actors, n_critics=n_critics)
    if args.mpi_batch:  # one gradient step over every worker's batch, as MPI gradient averaging
        hyperparams["batch_size"] *= n_envs
    schedule = {
        "n_epochs": args.epochs,
        "n_cycles": args.n_cycles,
        "episodes_per_cycle": 2,
        "n_batches": n_batches,
        "n_test_episodes": 10,
    }
    return RunSpec(
        setting=setting,
        algo="aacher",
        env_id=env_id,
        schedule=schedule,
        hyperparams=hyperparams,
        n_envs=n_envs,
        final_test_episodes=args.test_episodes,
        normalize_kwargs=normalize_kwargs,
    )


def _paired_values(record: dict) -> dict:
    """The final test numbers of a run, and the first epoch whose 10-episode test reached ``THRESHOLD`` (``None``: never)."""
    from sb3_aacher.epochs import first_epoch_reaching

    return {**record["metrics"]["final"], "first_epoch": first_epoch_reaching(record["metrics"]["success"], THRESHOLD)}


def _paired_cell(diff: np.ndarray, n_seeds: int) -> str:
    """Mean, sd, paired t and sign count of the per-seed differences ``diff`` (of ``n_seeds`` shared seeds)."""
    if len(diff) < 2:
        return "-"
    sd = float(diff.std(ddof=1))
    t = f"{diff.mean() / (sd / np.sqrt(len(diff))):.2f}" if sd > 0 else "-"
    n = f" of {len(diff)}" if len(diff) < n_seeds else ""
    return f"{diff.mean():+.3f} (sd {sd:.3f}, t {t}, higher in {int((diff > 0).sum())}{n})"


def paired_rows(
    groups: dict[tuple, list[dict]], envs: Sequence[str], budgets: Sequence[tuple[int, int, str]]
) -> list[list[str]]:
    """Each ensemble against DDPG+HER on the seeds both ran: a seed gives both the same test episodes, so the
    per-seed differences (ensemble minus DDPG+HER) test the paper's claims that ensembles learn faster and reach a
    higher Q. A budget is (workers, batch, target schedule): runs are paired within one."""
    rows = []
    for budget, env_id in itertools.product(budgets, envs):
        base = {r["seed"]: _paired_values(r) for r in groups.get(("DDPG+HER", env_id, *budget), [])}
        for setting in (s for s in SETTINGS if s != "DDPG+HER"):
            runs = {r["seed"]: _paired_values(r) for r in groups.get((setting, env_id, *budget), [])}
            seeds = sorted(set(base) & set(runs))
            if len(seeds) < 2:
                continue
            cells = [setting, env_id, *map(str, budget), str(len(seeds))]
            for metric in ("success", "reward", "test_q_mean", "first_epoch"):
                # a seed where either never reached 0.85 has no first epoch to compare
                pairs = [(runs[s][metric], base[s][metric]) for s in seeds]
                diff = np.array([a - b for a, b in pairs if a is not None and b is not None], dtype=float)
                cells.append(_paired_cell(diff, len(seeds)))
            rows.append(cells)
    return rows


def _own_floor(finals: list[dict]) -> str:
    """The do-nothing success rate on the runs' own final test episodes, and in how many runs the policy beat it."""
    measured = [f for f in finals if "floor_success" in f]
    if not measured:
        return ""
    floor = mean_range([f["floor_success"] for f in measured], 2)
    beaten = sum(f["success"] > f["floor_success"] for f in measured)
    return f"; zero-action {floor} on the same episodes, beaten in {beaten} of {len(measured)}"


def render(records: list[dict], env_floors: dict[str, dict], page: Path, command: str) -> None:
    """Write the table and plots of every finished (setting, env, workers, batch, target schedule) in ``records`` to
    ``page``."""
    records = [{**r, "batch": r["spec"]["hyperparams"]["batch_size"], "schedule": schedule_label(r)} for r in records]
    groups = latest_groups(records, "setting", "env", "n_envs", "batch", "schedule")
    envs = sorted({key[1] for key in groups}, key=lambda e: (e.startswith("Fetch"), e))
    budgets = sorted({key[2:] for key in groups})
    rows = []
    for budget in budgets:
        for setting in SETTINGS:
            row = [setting, *map(str, budget)]
            for env_id in envs:
                members = groups.get((setting, env_id, *budget), [])
                if not members:
                    row.append("not run")
                    continue
                finals = [r["metrics"]["final"] for r in members]
                steps = members[0]["metrics"]["env_steps"][-1]
                epochs = members[0]["metrics"]["epochs_run"]
                seeds = f"{len(members)} seed{'s' * (len(members) > 1)}"
                row.append(
                    f"{mean_range([f['success'] for f in finals], 2)} / {mean_range([f['reward'] for f in finals], 1)} / "
                    f"{mean_range([f['test_q_mean'] for f in finals], 2)} ({seeds}, {epochs} epochs, {steps:,} steps"
                    f"{_own_floor(finals)})"
                )
            rows.append(row)
    paper_rows = []
    for setting in SETTINGS:
        cells = []
        for env_id in envs:
            values = PAPER[setting].get("AuboReach" if env_id.startswith("AuboReach") else env_id)
            cells.append(" / ".join(str(v) for v in values) if values else "-")
        paper_rows.append([setting, "6 (225,000 steps)", "256 per worker, MPI-averaged", "authors'", *cells])

    sections = [
        f"- machine: {machine_line()}",
        f"- command (last run): `{command}`",
        "- cells: success rate / episode reward / mean test Q over the final test episodes, each as mean [min, max] "
        "over seeds; steps count all workers.",
        "- zero-action floor (the first 100 episodes of seed 0's test env; a cell gives the floor on its runs' own "
        "final test episodes where they measured it): "
        + "; ".join(
            f"{env_id} success {env_floors[env_id]['success']:.2f}, reward {env_floors[env_id]['reward']:.1f}"
            for env_id in envs
            if env_id in env_floors
        ),
        "\n### Ours\n",
        markdown_table(["setting", "workers", "batch", "targets", *envs], rows),
        "\n### Paper (Table 4.1, 20 runs)\n",
        markdown_table(["setting", "workers", "batch", "targets", *envs], paper_rows),
    ]
    paired = paired_rows(groups, envs, budgets)
    if paired:
        sections += [
            "\n### Ensembles against DDPG+HER, seed by seed\n",
            "Mean of the per-seed difference (ensemble minus DDPG+HER; the same seed gives both the same test "
            "episodes), its standard deviation, the paired t statistic, and in how many seeds the ensemble is higher. "
            "For the first epoch whose test reached 0.85, negative is faster, and only seeds where both reached it count.\n",
            markdown_table(
                ["setting", "env", "workers", "batch", "targets", "seeds", "success", "reward", "mean test Q"]
                + ["first epoch at 0.85"],
                paired,
            ),
        ]
    for env_id in envs:
        runs = {
            f"{s}, {n} worker(s)" + (f", batch {b}" if b != 256 else "") + f", {sch} targets": groups[(s, env_id, n, b, sch)]
            for n, b, sch in budgets
            for s in SETTINGS
            if (s, env_id, n, b, sch) in groups
        }
        for metric in ("success", "reward"):
            image = page.parent / "img" / f"repro_table_4_1_{env_id}_{metric}.png"
            plot_curves(
                runs,
                image,
                title=f"{env_id}: test {metric} (10 episodes per epoch)",
                metric=metric,
                floor=env_floors.get(env_id, {}).get(metric),
            )
            sections.append(f"\n![{env_id} {metric}](img/{image.name})")
    write_page(page, "Table 4.1 reproduced: AACHER at epoch 25", "\n".join(sections))


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawTextHelpFormatter)
    add_common_arguments(parser, default_envs="FetchReach-v4,AuboReach-v0", default_epochs=25)
    parser.add_argument("--settings", default=",".join(SETTINGS), help=f"comma-separated, of {', '.join(SETTINGS)}")
    parser.add_argument("--n-envs", default="1", help="comma-separated worker counts (budgets), e.g. '1,6' (default 1)")
    parser.add_argument("--n-cycles", type=int, default=15, help="cycles per epoch (default 15)")
    parser.add_argument("--test-episodes", type=int, default=100, help="final test episodes (default 100)")
    parser.add_argument(
        "--mpi-batch", action="store_true", help="batch size x workers, as the authors' MPI gradient averaging"
    )
    args = parser.parse_args(argv)
    out, pages = resolve_outputs(args, "table_4_1", SMOKE)
    seeds, envs = parse_seeds(args.seeds), parse_envs(args.envs)
    settings = [s.strip() for s in args.settings.split(",") if s.strip()]
    if not settings or set(settings) - set(SETTINGS):
        raise UsageError(f"--settings {args.settings!r}: choose from {', '.join(SETTINGS)}")
    try:
        budgets = [int(n) for n in args.n_envs.split(",")]
    except ValueError:
        raise UsageError(f"--n-envs {args.n_envs!r}: use worker counts such as '1,6'") from None
    check_positive(epochs=args.epochs, workers=args.workers, n_cycles=args.n_cycles, test_episodes=args.test_episodes)
    check_positive(floor_episodes=args.floor_episodes, **{f"n_envs {n}": n for n in budgets})

    results = out / "table_4_1.jsonl"
    specs = [build_spec(s, env_id, n, args) for n in budgets for env_id in envs for s in settings]
    if not args.report_only:
        run_all(
            specs,
            seeds,
            results,
            executor=args.executor,
            workers=args.workers,
            dask_address=args.dask_address,
            timeout=args.timeout,
        )
    command = command_line("table_4_1", argv)
    records = load_records(results)
    env_floors = floors(envs, out / "floors.json", args.floor_episodes) if pages else {}
    for page in pages:
        render(records, env_floors, page, command)


if __name__ == "__main__":
    sys.exit(main_guard(main))
