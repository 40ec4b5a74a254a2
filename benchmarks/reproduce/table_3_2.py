"""Tables 3.2-3.5 of the dissertation: episodes, env steps, epochs and seconds to a test success rate of 0.85.

    python -m benchmarks.reproduce.table_3_2 --envs FetchReach-v4,AuboReachFixed-v0 --seeds 0-9 --epochs 25

Settings (``--settings``):

- ``DDPG+HER``: :class:`sb3_aacher.presets.BaselinesDDPG` (baselines' DDPG+HER) + HER with baselines' defaults
  (``zoo_configs/ddpg_her.yml``)
- ``GA+DDPG+HER``: the same with the GA-found values of Table 3.1 for the env's column (``zoo_configs/ddpg_her_ga.yml``)
- ``DDPG``: SB3's DDPG without HER (plain replay buffer on the Dict observation, Gaussian noise 0.2, baselines'
  lr/gamma/tau/batch/network)
- ``PPO``, ``A2C``: SB3's defaults; one epoch is as many env steps as an off-policy epoch (SB3 rounds up to whole
  rollouts: PPO's are 2048 steps, so its epochs are longer; the env-step column is exact)

An off-policy epoch is baselines': ``n_cycles`` (10 for the reach tasks and, as the paper's counts show,
DoorOpening; 50 otherwise) x [2 episodes per worker, then 40 gradient steps], then 10 deterministic test episodes. A
run stops at its first epoch with a test success rate >= 0.85 (that epoch is the table's number) or after
``--epochs``. Env steps and episodes count all ``--n-envs`` workers. ``--schedule`` (``authors``, the default, or
``per-step``) is the target schedule of the two DDPG+HER settings (``DDPG`` is SB3's, per step); each schedule is a
row of its own. Results go to ``<out>/table_3_2.jsonl`` (a rerun resumes), the page to ``<out>/table_3_2.md`` with
plots beside it in ``img/repro_table_3_2_<env>.png`` (and with ``--write-docs`` to ``docs/results/``).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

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
SMOKE = {"seeds": "0", "epochs": 1, "n_cycles": 1, "n_batches": 2, "floor_episodes": 10}

SETTINGS = ("DDPG+HER", "GA+DDPG+HER", "DDPG", "PPO", "A2C")
THRESHOLD = 0.85
#: suffix of the settings run with ``--raw-goals``
RAW_GOALS = " (raw goals)"
#: suffix of the off-policy settings run with ``--mpi-batch``
MPI_BATCH = " (MPI batch)"


def base_setting(setting: str) -> str:
    """The setting's name without the target schedule and the suffixes of ``--raw-goals`` and ``--mpi-batch``."""
    return setting.split(", ")[0].removesuffix(MPI_BATCH).removesuffix(RAW_GOALS)


#: Tables 3.2-3.5 (averages of 10 runs): episodes, env steps (per worker), epochs, seconds (rounded); the paper's
#: PPO and A2C numbers (A2C's are its cap, i.e. never reached) are as printed, its counts are not always consistent
PAPER = {
    "DDPG+HER": {
        "FetchPickAndPlace-v4": (6000, 300000, 60, 3070),
        "FetchPush-v4": (2760, 138000, 27.6, 1314),
        "FetchReach-v4": (100, 5000, 5, 47),
        "FetchSlide-v4": (4380, 219000, 43.8, 2013),
        "DoorOpening-v0": (960, 48000, 47, 898),
        "AuboReach": (320, 65600, 16, 93),
    },
    "GA+DDPG+HER": {
        "FetchPickAndPlace-v4": (2270, 113000, 22.6, 1225),
        "FetchPush-v4": (1260, 63000, 12.6, 565),
        "FetchReach-v4": (60, 3000, 3, 28),
        "FetchSlide-v4": (6000, 300000, 60, 3064),
        "DoorOpening-v0": (180, 9000, 8, 168),
        "AuboReach": (228, 46000, 11.4, 67),
    },
    "PPO": {
        "FetchPickAndPlace-v4": (2900, 595968, 290, 1964),
        "FetchPush-v4": (2900, 595968, 290, 2154),
        "FetchReach-v4": (1711, 324961, 171.1, 777),
        "FetchSlide-v4": (4880, 1000000, 488, 2379),
        "DoorOpening-v0": (1500, 301056, 150, 998),
        "AuboReach": (2900, 595968, 290, 711),
    },
    "A2C": {
        "FetchPickAndPlace-v4": (119999, 600000, 1200, 2025),
        "FetchPush-v4": (119999, 600000, 1200, 2083),
        "FetchReach-v4": (119999, 600000, 1200, 2062),
        "FetchSlide-v4": (119999, 600000, 1200, 2268),
        "DoorOpening-v0": (119999, 600000, 1200, 2719),
        "AuboReach": (32512.3, 162566.5, 325.2, 214),
    },
    "DDPG": {
        "FetchPickAndPlace-v4": (10000, 500000, 1000, 5295),
        "FetchPush-v4": (2000, 100000, 100, 1001),
        "FetchReach-v4": (423, 21150, 42.3, 236),
        "FetchSlide-v4": (10000, 500000, 1000, 5347),
        "DoorOpening-v0": (706, 35300, 70.6, 439),
        "AuboReach": (1000, 200000, 100, 1722),
    },
}


#: cycles per epoch where the paper's counts differ from baselines' default (10 for reach tasks, 50 otherwise): its
#: DoorOpening epochs were 960 episodes / 47 epochs, about 20 episodes, i.e. 10 cycles of 2
PAPER_N_CYCLES = {"DoorOpening-v0": 10}


def paper_row(setting: str, env_id: str) -> tuple | None:
    """The paper's numbers for ``setting`` on ``env_id`` (both Aubo variants against the one AuboReach column)."""
    column = "AuboReach" if env_id.startswith("AuboReach") else env_id
    return PAPER.get(setting, {}).get(column)


def build_specs(setting: str, env_id: str, args: argparse.Namespace) -> RunSpec:
    """The :class:`RunSpec` of ``setting`` on ``env_id`` with the command line's schedule."""
    from sb3_aacher.epochs import default_n_cycles

    schedule = {
        "n_epochs": args.epochs,
        "n_cycles": args.n_cycles or PAPER_N_CYCLES.get(env_id) or default_n_cycles(env_id),
        "episodes_per_cycle": 2,
        "n_batches": args.n_batches if args.n_batches is not None else zoo_gradient_steps("ddpg_her.yml", env_id),
        "n_test_episodes": 10,
    }
    common = {
        "setting": setting + (RAW_GOALS if args.raw_goals else ""),
        "env_id": env_id,
        "schedule": schedule,
        "n_envs": args.n_envs,
        "threshold": THRESHOLD,
        "norm_obs_keys": ("observation",) if args.raw_goals else None,
    }
    if setting in ("PPO", "A2C"):
        return RunSpec(algo=setting.lower(), her=False, **common)
    if setting == "DDPG":
        # SB3's DDPG has none of the authors' options: the per-step keywords are the baselines values it takes
        baselines, _ = zoo_model_and_normalize("ddpg_her.yml", env_id, "per-step", schedule["n_batches"])
        keep = ("learning_rate", "buffer_size", "batch_size", "gamma", "tau", "learning_starts", "policy_kwargs")
        hyperparams, algo, extra = {key: baselines[key] for key in keep}, "ddpg", {"her": False, "action_noise": 0.2}
    else:
        config = "ddpg_her.yml" if setting == "DDPG+HER" else "ddpg_her_ga.yml"
        hyperparams, normalize_kwargs = zoo_model_and_normalize(config, env_id, args.schedule, schedule["n_batches"])
        algo, extra = "baselines_ddpg", {"normalize_kwargs": normalize_kwargs}
    if args.mpi_batch:  # one gradient step over every worker's batch, as the authors' MPI gradient averaging
        hyperparams["batch_size"] *= args.n_envs
        common["setting"] += MPI_BATCH
    return RunSpec(algo=algo, hyperparams=hyperparams, **extra, **common)


def on_policy(record: dict) -> bool:
    return record["spec"]["algo"] in ("ppo", "a2c")


def epoch_shape(spec: dict, metrics: dict) -> str:
    """Workers and what one epoch is: cycles and gradient steps, or (on-policy) the env steps of the first epoch."""
    if spec["algo"] in ("ppo", "a2c"):
        return f"{spec['n_envs']} x {metrics['env_steps'][0]:,} steps"
    shape = f"{spec['n_envs']} x {spec['schedule']['n_cycles']} cycles x {spec['schedule']['n_batches']} grad"
    return shape + f" of {spec['hyperparams']['batch_size']:,}"


def summarise(records: list[dict]) -> dict:
    """Per-run numbers at the first epoch reaching the target, over the runs that reached it."""
    reached = [r["metrics"] for r in records if r["metrics"]["epochs_to_target"] is not None]
    at = [(m, m["epochs_to_target"] - 1) for m in reached]
    return {
        "runs": len(records),
        "reached": len(reached),
        "episodes": [m["episodes"][i] for m, i in at],
        "env_steps": [m["env_steps"][i] for m, i in at],
        "epochs": [m["epochs_to_target"] for m, _ in at],
        "seconds": [m["wall_time"][i] for m, i in at],
        "best": [max(r["metrics"]["success"]) for r in records],
    }


def render(records: list[dict], env_floors: dict[str, dict], page: Path, command: str) -> None:
    """Write the tables and plots of every finished (setting, env) in ``records`` to ``page``."""
    records = [{**r, "schedule": schedule_label(r)} for r in records]
    # an off-policy setting under each target schedule is a row of its own (on-policy ones have no targets)
    groups = {
        (setting if on_policy(members[0]) else f"{setting}, {schedule} targets", env): members
        for (setting, env, schedule), members in latest_groups(records, "setting", "env", "schedule").items()
    }
    envs = sorted({env for _, env in groups}, key=lambda e: (not e.startswith("Fetch"), e))
    sections = [
        f"- machine: {machine_line()}",
        f"- command (last run): `{command}`",
        "- numbers: mean [min, max] over the runs that reached 0.85; `k/n` runs reached it within the epoch cap. "
        "Env steps and episodes count all workers; the paper's count one worker's (its section 3.6.5). "
        "Seconds are wall time on this machine with other runs sharing its cores.",
    ]
    for env_id in envs:
        settings = sorted((s for s, env in groups if env == env_id), key=lambda s: (SETTINGS.index(base_setting(s)), s))
        rows = []
        for setting in settings:
            members = groups[(setting, env_id)]
            spec = members[0]["spec"]
            s = summarise(members)
            cap = spec["schedule"]["n_epochs"]
            status = f"{s['reached']}/{s['runs']}" + ("" if s["reached"] else f" (not reached within {cap} epochs)")
            paper = paper_row(base_setting(setting), env_id)
            rows.append(
                [
                    setting,
                    epoch_shape(spec, members[0]["metrics"]),
                    status,
                    mean_range(s["episodes"]),
                    mean_range(s["env_steps"]),
                    mean_range(s["epochs"], 1),
                    mean_range(s["seconds"]),
                    mean_range(s["best"], 2),
                    " / ".join(f"{x:,}" for x in paper) if paper else "-",
                ]
            )
        floor = env_floors.get(env_id)
        image = page.parent / "img" / f"repro_table_3_2_{env_id}.png"
        plot_curves(
            {s: groups[(s, env_id)] for s in settings},
            image,
            title=f"{env_id}: test success (10 episodes per epoch)",
            floor=floor["success"] if floor else None,
            hold_note=True,
        )
        floor_text = (
            f"zero-action floor: success {floor['success']:.2f}, reward {floor['reward']:.1f} over {floor['episodes']} "
            "test episodes"
            if floor
            else "zero-action floor: not measured"
        )
        seeds = sorted({r["seed"] for m in (groups[(s, env_id)] for s in settings) for r in m})
        sections += [
            f"\n### {env_id}\n",
            f"Seeds run: {', '.join(map(str, seeds))}; {floor_text}.\n",
            markdown_table(
                [
                    "setting",
                    "workers x epoch",
                    "reached",
                    "episodes",
                    "env steps",
                    "epochs",
                    "seconds",
                    "best success",
                    "paper: episodes / steps / epochs / s",
                ],
                rows,
            ),
            f"\n![{env_id}](img/{image.name})",
        ]
    write_page(page, "Tables 3.2-3.5 reproduced: time to a test success rate of 0.85", "\n".join(sections))


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawTextHelpFormatter)
    add_common_arguments(parser, default_envs="FetchReach-v4,AuboReachFixed-v0", default_epochs=50)
    parser.add_argument("--settings", default="DDPG+HER,GA+DDPG+HER", help=f"comma-separated, of {', '.join(SETTINGS)}")
    parser.add_argument("--n-envs", type=int, default=1, help="training workers per run (default 1)")
    parser.add_argument(
        "--n-cycles", type=int, default=None, help="cycles per epoch (default: 10 for reach tasks and DoorOpening, else 50)"
    )
    parser.add_argument("--n-batches", type=int, default=None, help="gradient steps per cycle (default: the yml's, 40)")
    parser.add_argument(
        "--raw-goals",
        action="store_true",
        help="normalise only 'observation', not the goals (settings get the suffix ' (raw goals)')",
    )
    parser.add_argument(
        "--mpi-batch",
        action="store_true",
        help="off-policy batch x --n-envs, as the authors' MPI gradient averaging (settings get the suffix ' (MPI batch)')",
    )
    args = parser.parse_args(argv)
    out, pages = resolve_outputs(args, "table_3_2", SMOKE)
    seeds, envs = parse_seeds(args.seeds), parse_envs(args.envs)
    settings = [s.strip() for s in args.settings.split(",") if s.strip()]
    if not settings or set(settings) - set(SETTINGS):
        raise UsageError(f"--settings {args.settings!r}: choose from {', '.join(SETTINGS)}")
    check_positive(epochs=args.epochs, workers=args.workers, n_envs=args.n_envs, n_cycles=args.n_cycles or 1)
    check_positive(floor_episodes=args.floor_episodes)
    if args.n_batches is not None and args.n_batches < 0:
        raise UsageError(f"--n-batches {args.n_batches}: must be >= 0")

    results = out / "table_3_2.jsonl"
    specs = [build_specs(setting, env_id, args) for env_id in envs for setting in settings]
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
    command = command_line("table_3_2", argv)
    records = load_records(results)
    env_floors = floors(envs, out / "floors.json", args.floor_episodes) if pages else {}
    for page in pages:
        render(records, env_floors, page, command)


if __name__ == "__main__":
    sys.exit(main_guard(main))
