"""Beyond the paper: total env steps to a test success rate of 0.85 on FetchPush-v4 (median of seeds).

    python -m benchmarks.reproduce.beyond_fetchpush --settings "AACHER A2C5 UTD1" --seeds 0-2

Every setting runs with one env and is tested every ``--epoch-steps`` env steps on ``--test-episodes`` deterministic
episodes; a run stops at its first test with success >= 0.85 (that test's env-step count is its number) or after
``--max-steps``. Env steps count every env. Settings (``--settings``):

- ``AACHER ...``: :class:`sb3_aacher.AACHER` candidates (``CANDIDATES``): the paper's setup (``zoo_configs/aacher.yml``)
  or, for ``AACHER A1C1 GA ...``, baselines' DDPG+HER with Table 3.1's GA values (``ddpg_her_ga.yml``), with the
  ensemble size, update-to-data ratio (gradient steps per env step), batch and layer norm changed; ``M2``: REDQ's
  target, the minimum over 2 target critics drawn at each gradient step. ``--schedule`` (default ``authors``: one
  target update per cycle, and the configs' other authors' options) applies to them; the rows measured before
  2026-12-18 ran ``per-step``, and keep their keys under it
- ``DDPG+HER (rl-zoo)``: SB3 DDPG + HER with rl-zoo3's FetchPush hyperparameters (``tqc.yml``: rl-zoo3 has no DDPG
  entry for Fetch) and its usual Gaussian noise 0.1
- ``TQC+HER (rl-zoo)``: sb3-contrib TQC + HER with rl-zoo3's FetchPush hyperparameters, unnormalised as there
- ``... (same compute)``: the same at the compute of ``BEST`` (its batch, network and gradient steps per env step;
  rl-zoo3's values for the rest), and AACHER ``BEST`` with one actor and one critic

``--envs`` (default FetchPush-v4) may add FetchPickAndPlace-v4 and AuboReach-v0: every setting runs there with
FetchPush-v4's hyperparameters unchanged, to check they are not tuned to one task; the page has a section per env.

rl-zoo3 updates after every env step (``train_freq 1``); here every setting collects 2 episodes (100 steps) and then
takes ``UTD x 100`` gradient steps, the same number. Results go to ``<out>/beyond_fetchpush.jsonl`` (a rerun skips
the finished runs, and resumes a killed one from its checkpoint), the page to ``<out>/beyond_fetchpush.md`` (and with
``--write-docs`` to ``docs/results/``).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from dataclasses import replace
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
    parse_seeds,
    plot_curves,
    resolve_outputs,
    run_all,
    schedule_label,
    write_page,
    zoo_model_and_normalize,
)
from sb3_aacher.experiment import RunSpec

#: ``--smoke``: the flags it overrides
SMOKE = {"seeds": "0", "max_steps": 2000, "epoch_steps": 2000, "test_episodes": 5, "final_episodes": 5, "floor_episodes": 5}

DEFAULT_ENV = "FetchPush-v4"
#: the task the settings were chosen on, then the two that check they were not tuned to it (same settings, unchanged)
ENVS = (DEFAULT_ENV, "FetchPickAndPlace-v4", "AuboReach-v0")
THRESHOLD = 0.85
STEPS_PER_CYCLE = 100  # 2 episodes of 50 steps, one env

#: rl-zoo3 2.x ``hyperparams/tqc.yml``, FetchPush-v1 (the her-defaults anchor), without the schedule keys
RL_ZOO_FETCH = {
    "buffer_size": 1_000_000,
    "batch_size": 2048,
    "gamma": 0.95,
    "learning_rate": 1e-3,
    "tau": 0.05,
    "replay_buffer_kwargs": {"goal_selection_strategy": "future", "n_sampled_goal": 4},
    "policy_kwargs": {"net_arch": [512, 512, 512]},
}

#: one actor and one critic: with ``ddpg_her_ga.yml``'s terms, AACHER is baselines' DDPG+HER with Table 3.1's GA values
A1C1 = {"n_actors": 1, "n_critics": 1}
MIN_OF_2 = {"target_reduction": "min_subset", "n_target_critics": 2}

#: AACHER candidates: (zoo_configs file whose FetchPush entry is the base, changes to it, update-to-data ratio)
CANDIDATES: dict[str, tuple[str, dict, float]] = {
    "AACHER A2C5 UTD1": ("aacher.yml", {"n_actors": 2, "n_critics": 5}, 1.0),
    "AACHER A1C5 UTD1 LN": ("aacher.yml", {"n_actors": 1, "n_critics": 5, "policy_kwargs": {"layer_norm": True}}, 1.0),
    "AACHER A10C10 UTD0.15": ("aacher.yml", {}, 0.15),  # the paper's schedule: 15 gradient steps per 100 env steps
    # Table 3.1's GA values; B1024 is the batch of the authors' 4 MPI workers (4 x 256)
    "AACHER A1C1 GA B1024 UTD0.4": ("ddpg_her_ga.yml", {**A1C1, "batch_size": 1024}, 0.4),
    "AACHER A1C1 GA B1024 UTD1": ("ddpg_her_ga.yml", {**A1C1, "batch_size": 1024}, 1.0),
    "AACHER A1C1 GA B256 UTD1": ("ddpg_her_ga.yml", A1C1, 1.0),
    "AACHER A1C1 GA B2048 UTD0.4": ("ddpg_her_ga.yml", {**A1C1, "batch_size": 2048}, 0.4),
    "AACHER A1C1 GA B4096 UTD0.4": ("ddpg_her_ga.yml", {**A1C1, "batch_size": 4096}, 0.4),
    "AACHER A1C1 GA B4096 UTD0.2": ("ddpg_her_ga.yml", {**A1C1, "batch_size": 4096}, 0.2),  # B2048 UTD0.4's samples
    "AACHER A1C1 GA B2048 UTD0.4 LN": (
        "ddpg_her_ga.yml",
        {**A1C1, "batch_size": 2048, "policy_kwargs": {"net_arch": [256, 256, 256], "layer_norm": True}},
        0.4,
    ),
    # the GA's tau 0.516 (polyak 0.484) makes the target follow the critic closely; baselines' 0.05 is slower
    "AACHER A1C1 GA B2048 UTD0.4 tau0.05": ("ddpg_her_ga.yml", {**A1C1, "batch_size": 2048, "tau": 0.05}, 0.4),
    "AACHER A1C2 GA B2048 UTD0.4": ("ddpg_her_ga.yml", {"n_actors": 1, "n_critics": 2, "batch_size": 2048}, 0.4),
    # batch 2048 is 8 x baselines' 256; a larger batch's less noisy gradient may take a larger step
    "AACHER A1C1 GA B2048 UTD0.4 lr2e-3": (
        "ddpg_her_ga.yml",
        {**A1C1, "batch_size": 2048, "learning_rate": 2e-3, "actor_learning_rate": 2e-3, "critic_learning_rate": 2e-3},
        0.4,
    ),
    # REDQ's target (Chen et al. 2021; with HER, Hiraoka 2023): the minimum over M of the target critics, drawn per step
    "AACHER A1C2 M2 GA B2048 UTD0.4": ("ddpg_her_ga.yml", {**A1C1, "n_critics": 2, "batch_size": 2048, **MIN_OF_2}, 0.4),
    "AACHER A1C5 M2 GA B512 UTD0.4": ("ddpg_her_ga.yml", {**A1C1, "n_critics": 5, "batch_size": 512, **MIN_OF_2}, 0.4),
    "AACHER A1C10 M2 GA B256 UTD0.4": ("ddpg_her_ga.yml", {**A1C1, "n_critics": 10, "batch_size": 256, **MIN_OF_2}, 0.4),
}
#: the candidate whose compute (batch, network, gradient steps per env step) the "same compute" references get
BEST = "AACHER A1C1 GA B2048 UTD0.4"
REFERENCES = ("DDPG+HER (rl-zoo)", "TQC+HER (rl-zoo)")
SAME_COMPUTE = ("AACHER A1C1 (same compute)", "DDPG+HER (same compute)", "TQC+HER (same compute)")
SETTINGS = (*CANDIDATES, *REFERENCES, *SAME_COMPUTE)
#: candidates measured with code that was then removed because they did not help: name -> the commit that has it.
#: Their rows stay in the results and on the page; ``git checkout`` the commit to run them again.
RETIRED = {
    # Energy-Based Prioritization (Zhao and Tresp 2018): episodes replayed in proportion to the block's trajectory
    # energy, ``EnergyHerReplayBuffer``; stayed at the floor (best 0.16) where the same setting without it reached 0.76
    "AACHER A1C1 GA B2048 UTD0.4 EBP": "e071bd0",
    # 3-step returns under the relabelled goals, ``FastHerReplayBuffer(n_steps=3)``; best 0.26 where one-step reached 0.76
    "AACHER A1C1 GA B2048 UTD0.4 N3": "46cb6da",
}


def build_spec(setting: str, args: argparse.Namespace, env_id: str = DEFAULT_ENV) -> RunSpec:
    """The :class:`RunSpec` of ``setting`` on ``env_id``: tested every ``--epoch-steps``, stopped at 0.85 or
    ``--max-steps``. Every env gets FetchPush-v4's hyperparameters unchanged, so that none is tuned to its task."""
    if env_id != DEFAULT_ENV:
        return replace(build_spec(setting, args), env_id=env_id)
    cycles = args.epoch_steps // STEPS_PER_CYCLE
    schedule = {
        "n_epochs": args.max_steps // args.epoch_steps,
        "n_cycles": cycles,
        "episodes_per_cycle": 2,
        "n_test_episodes": args.test_episodes,
    }
    common = {"setting": setting, "env_id": DEFAULT_ENV, "threshold": THRESHOLD, "final_test_episodes": args.final_episodes}
    if setting in CANDIDATES:
        config_file, changes, utd = CANDIDATES[setting]
        schedule["n_batches"] = round(utd * STEPS_PER_CYCLE)
        base, normalize_kwargs = zoo_model_and_normalize(config_file, DEFAULT_ENV, args.schedule, schedule["n_batches"])
        hyperparams = {**base, **changes}
        if args.schedule == "authors" and "policy_kwargs" in changes:  # keep the config's Xavier init beside the change
            hyperparams["policy_kwargs"] = {**base.get("policy_kwargs", {}), **changes["policy_kwargs"]}
        return RunSpec(algo="aacher", schedule=schedule, hyperparams=hyperparams, normalize_kwargs=normalize_kwargs, **common)
    if setting in SAME_COMPUTE:
        best = build_spec(BEST, args)
        if setting.startswith("AACHER"):  # the best setting without its ensemble: one actor, one mean critic
            if (best.hyperparams["n_actors"], best.hyperparams["n_critics"]) == (1, 1):
                raise UsageError(f"{setting!r}: the best setting {BEST!r} is one actor and one critic already; run it")
            hyperparams = {k: v for k, v in best.hyperparams.items() if k not in ("target_reduction", "n_target_critics")}
            return replace(best, setting=setting, hyperparams={**hyperparams, **A1C1})
        # rl-zoo3's values, but the best setting's batch, network and gradient steps per env step
        reference = build_spec(setting.replace("same compute", "rl-zoo"), args)
        net_arch = best.hyperparams["policy_kwargs"]["net_arch"]
        hyperparams = {**reference.hyperparams, "batch_size": best.hyperparams["batch_size"]}
        hyperparams["policy_kwargs"] = {**reference.hyperparams["policy_kwargs"], "net_arch": net_arch}
        return replace(reference, setting=setting, schedule=best.schedule, hyperparams=hyperparams)
    schedule["n_batches"] = STEPS_PER_CYCLE
    if setting == "DDPG+HER (rl-zoo)":
        return RunSpec(algo="ddpg", schedule=schedule, hyperparams=RL_ZOO_FETCH, action_noise=0.1, normalize=False, **common)
    tqc = {**RL_ZOO_FETCH, "policy_kwargs": {**RL_ZOO_FETCH["policy_kwargs"], "n_critics": 2}}
    return RunSpec(algo="tqc", schedule=schedule, hyperparams=tqc, normalize=False, **common)


def steps_to_threshold(record: dict) -> int | None:
    """Env steps (all envs) at the first test with success >= 0.85; ``None`` if the run never got there."""
    metrics = record["metrics"]
    epoch = metrics["epochs_to_target"]
    return None if epoch is None else int(metrics["env_steps"][epoch - 1])


def render(records: list[dict], env_floors: dict, page: Path, command: str, max_steps: int, final_episodes: int) -> None:
    """Write, per env, the table (median, per-seed steps) and the learning-curve plot of every finished setting."""
    records = [{**r, "schedule": schedule_label(r)} for r in records]
    groups = latest_groups(records, "env", "setting", "schedule")
    parts = [f"Machine: {machine_line()}.", "", f"Command: `{command}`"]
    for env_id in ENVS:
        env_groups = {(setting, targets): runs for (env, setting, targets), runs in groups.items() if env == env_id}
        if not env_groups:
            continue
        rows = []
        order = (*SETTINGS, *RETIRED)
        for (setting, targets), runs in sorted(env_groups.items(), key=lambda item: (order.index(item[0][0]), item[0][1])):
            steps = [steps_to_threshold(r) for r in runs]
            # A run that never reached 0.85 counts as more than its budget: the median is then a lower bound.
            median = float(np.median([s if s is not None else np.inf for s in steps]))
            median_text = f"{median:,.0f}" if np.isfinite(median) else f"> {max_steps:,}"
            finals = [r["metrics"].get("final", {}) for r in runs]
            # where a run measured it, the do-nothing success on its own final test episodes follows in brackets
            final_text = ", ".join(
                f"{f['success']:.2f}" + (f" (floor {f['floor_success']:.2f})" if "floor_success" in f else "")
                for f in finals
                if "success" in f
            )
            final_text = final_text or "-"
            per_seed = ", ".join(f"{s:,}" if s is not None else "not reached" for s in steps)
            best = ", ".join(f"{max(r['metrics']['success']):.2f}" for r in runs)
            # A resumed run's record times its last process only; its curves count on from the checkpointed epochs.
            hours = np.mean([max(r["wall_time"], r["metrics"]["wall_time"][-1]) for r in runs]) / 3600.0
            rows.append([setting, targets, len(runs), median_text, per_seed, best, final_text, f"{hours:.2f}"])
        headers = ["setting", "targets", "seeds", "median env steps to 0.85", "per seed", "best test success"]
        headers += [f"final success ({final_episodes} ep.)", "hours per run"]
        # FetchPush keeps the plot's first name, which the hand-written text links
        suffix = "" if env_id == DEFAULT_ENV else f"_{env_id}"
        image = page.parent / "img" / f"beyond_fetchpush{suffix}.png"
        floor = env_floors.get(env_id, {})
        plot_curves(
            {f"{setting}, {targets}": runs for (setting, targets), runs in env_groups.items()},
            image,
            title=f"{env_id}: test success against env steps",
            floor=floor.get("success"),
            hold_note=True,
        )
        parts += ["", f"### {env_id}", ""]
        parts += [
            f"Do-nothing floor on {env_id}: success {floor.get('success', float('nan')):.2f} over the first "
            f"{floor.get('episodes', 0)} episodes of seed 0's test env.",
            "",
            markdown_table(headers, rows),
            "",
            f"![learning curves on {env_id}](img/{image.name})",
        ]
    generated = "\n".join(parts)
    write_page(page, "Beyond the paper: FetchPush-v4 in at most 100k env steps", generated)


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawTextHelpFormatter)
    add_common_arguments(parser, default_envs=DEFAULT_ENV, default_epochs=1)
    parser.add_argument("--settings", default=SETTINGS[0], help=f"comma-separated, of {', '.join(SETTINGS)}")
    parser.add_argument("--max-steps", type=int, default=100_000, help="env steps per run at most (default 100000)")
    parser.add_argument("--epoch-steps", type=int, default=2_000, help="env steps between tests (default 2000)")
    parser.add_argument("--test-episodes", type=int, default=50, help="test episodes per test (default 50)")
    parser.add_argument("--final-episodes", type=int, default=100, help="test episodes after the run (default 100)")
    args = parser.parse_args(argv)
    out, pages = resolve_outputs(args, "beyond_fetchpush", SMOKE)
    seeds = parse_seeds(args.seeds)
    settings = [s.strip() for s in args.settings.split(",") if s.strip()]
    retired = [setting for setting in settings if setting in RETIRED]
    if retired:
        raise UsageError(
            f"--settings {retired[0]!r} ran with code that was removed because it did not help; "
            f"`git checkout {RETIRED[retired[0]]}` to run it again"
        )
    if not settings or set(settings) - set(SETTINGS):
        raise UsageError(f"--settings {args.settings!r}: choose from {', '.join(SETTINGS)}")
    envs = [e.strip() for e in args.envs.split(",") if e.strip()]
    if not envs or set(envs) - set(ENVS):
        raise UsageError(f"--envs {args.envs!r}: choose from {', '.join(ENVS)}")
    check_positive(max_steps=args.max_steps, epoch_steps=args.epoch_steps, test_episodes=args.test_episodes)
    check_positive(final_episodes=args.final_episodes, workers=args.workers, floor_episodes=args.floor_episodes)
    if args.epoch_steps % STEPS_PER_CYCLE or args.max_steps % args.epoch_steps:
        raise UsageError(
            f"--epoch-steps {args.epoch_steps} must be a multiple of {STEPS_PER_CYCLE}, and --max-steps {args.max_steps} "
            "a multiple of --epoch-steps"
        )

    results = out / "beyond_fetchpush.jsonl"
    if not args.report_only:
        specs = [build_spec(s, args, env_id) for env_id in envs for s in settings]
        run_all(
            specs,
            seeds,
            results,
            executor=args.executor,
            workers=args.workers,
            dask_address=args.dask_address,
            timeout=args.timeout,
        )
    command = command_line("beyond_fetchpush", argv)
    records = load_records(results)
    measured = sorted({r["env"] for r in records if r["status"] == "ok"} | set(envs))
    env_floors = floors(measured, out / "floors.json", args.floor_episodes) if pages else {}
    for page in pages:
        render(records, env_floors, page, command, args.max_steps, args.final_episodes)


if __name__ == "__main__":
    sys.exit(main_guard(main))
