"""The reproduction machinery end to end on a tiny FetchReach schedule: JSONL, page, plot, exact env steps, resume."""

from __future__ import annotations

import argparse
import json
from dataclasses import replace
from pathlib import Path

import pytest
import yaml

pytest.importorskip("gymnasium_robotics")

from benchmarks.reproduce import table_3_2  # noqa: E402
from benchmarks.reproduce.common import (  # noqa: E402
    COMMITTED_OUT,
    DOCS_RESULTS,
    UsageError,
    load_records,
    main_guard,
    resolve_outputs,
    run_all,
    schedule_label,
)
from sb3_aacher.experiment import RunSpec  # noqa: E402

REPRODUCE = Path(__file__).resolve().parents[1] / "benchmarks" / "reproduce"


def test_table_3_2_tiny_run_counts_steps_and_resumes(tmp_path: Path) -> None:
    epochs, n_cycles, n_envs = 2, 1, 2
    argv = [
        "--envs", "FetchReach-v4", "--settings", "DDPG+HER", "--seeds", "1", "--epochs", str(epochs),
        "--n-cycles", str(n_cycles), "--n-batches", "1", "--n-envs", str(n_envs), "--executor", "serial",
        "--out", str(tmp_path), "--floor-episodes", "5",
    ]  # fmt: skip
    committed_page = (DOCS_RESULTS / "table_3_2.md").read_bytes()
    assert main_guard(table_3_2.main, argv) == 0
    assert (DOCS_RESULTS / "table_3_2.md").read_bytes() == committed_page  # a trial run never rewrites the docs

    lines = (tmp_path / "table_3_2.jsonl").read_text().splitlines()
    assert len(lines) == 1
    record = json.loads(lines[0])
    assert record["status"] == "ok", record["error"]
    steps_per_cycle = 2 * 50  # 2 episodes of FetchReach's 50 steps, per env
    per_epoch = n_cycles * steps_per_cycle * n_envs
    runs = record["metrics"]["epochs_run"]
    assert record["metrics"]["env_steps"] == [per_epoch * (e + 1) for e in range(runs)]
    assert runs == epochs or record["metrics"]["epochs_to_target"] == runs
    page = (tmp_path / "table_3_2.md").read_text()
    assert "| DDPG+HER, authors' targets |" in page and "zero-action floor" in page
    assert (tmp_path / "img" / "repro_table_3_2_FetchReach-v4.png").stat().st_size > 0

    assert main_guard(table_3_2.main, argv) == 0  # resume: the finished (setting, seed) is not run again
    assert len((tmp_path / "table_3_2.jsonl").read_text().splitlines()) == 1
    assert main_guard(table_3_2.main, [*argv[:4], "--seeds", "a-b"]) == 2


def test_only_write_docs_from_the_committed_journal_writes_the_docs_page(tmp_path: Path) -> None:
    def args(**flags) -> argparse.Namespace:
        return argparse.Namespace(**{"out": None, "smoke": False, "write_docs": False, "seeds": "0-9", "epochs": 50, **flags})

    out, pages = resolve_outputs(args(), "table_3_2", {})
    assert (out, pages) == (Path("runs/reproduce"), [Path("runs/reproduce/table_3_2.md")])
    smoke = args(smoke=True)
    out, pages = resolve_outputs(smoke, "table_3_2", {"seeds": "0", "epochs": 1})
    assert (out, pages, smoke.seeds, smoke.epochs) == (Path("runs/reproduce-smoke"), [out / "table_3_2.md"], "0", 1)
    out, pages = resolve_outputs(args(out=str(COMMITTED_OUT), write_docs=True), "table_3_2", {})
    assert pages == [DOCS_RESULTS / "table_3_2.md"]  # the committed journal's page is the docs page
    assert resolve_outputs(args(out=str(COMMITTED_OUT)), "table_3_2", {})[1] == []
    with pytest.raises(UsageError, match=r"from the committed journal only, and --out is .*append the lines of"):
        resolve_outputs(args(out=str(tmp_path), write_docs=True), "table_3_2", {})
    with pytest.raises(UsageError, match="--smoke never writes docs/results/"):
        resolve_outputs(args(smoke=True, write_docs=True), "table_3_2", {})
    assert main_guard(table_3_2.main, ["--out", str(tmp_path), "--report-only", "--write-docs"]) == 2


def test_a_damaged_journal_line_is_named_and_a_torn_last_line_skipped(tmp_path: Path, capsys) -> None:
    good = json.loads((REPRODUCE / "runs" / "table_3_2.jsonl").read_text().splitlines()[0])
    journal = tmp_path / "table_3_2.jsonl"
    journal.write_text(json.dumps(good) + '\n{"key": "torn')
    assert [r["key"] for r in load_records(journal)] == [good["key"]]
    journal.write_text(json.dumps(good) + "\n" + json.dumps({**good, "seed": "one"}) + "\n")
    assert main_guard(table_3_2.main, ["--envs", "FetchReach-v4", "--out", str(tmp_path), "--report-only"]) == 2
    assert "table_3_2.jsonl line 2 is a record whose seed is 'one', not an integer" in capsys.readouterr().err


def test_a_killed_run_resumes_from_its_checkpoint_which_goes_once_its_line_is_written(tmp_path: Path) -> None:
    spec = RunSpec(
        setting="DDPG+HER",
        algo="baselines_ddpg",
        env_id="FetchReach-v4",
        schedule={"n_epochs": 2, "n_cycles": 1, "n_batches": 1, "n_test_episodes": 1},
        hyperparams={"buffer_size": 10_000, "batch_size": 32},
        checkpoint_dir=str(tmp_path / "checkpoints"),
        checkpoint_interval=0,
    )
    _, trained = spec({}, 0)  # both epochs, checkpointed after each; then the process "dies" before the JSONL line
    folder = spec.checkpoint_path(0)
    assert json.loads((folder / "state.json").read_text())["records"][-1]["env_steps"] == 200
    [record] = run_all([spec], [0], tmp_path / "runs.jsonl", executor="serial")
    assert record["metrics"] == trained  # resumed after epoch 2: nothing trained again, wall times included
    assert not folder.exists() and "checkpoint_dir" not in record["spec"]
    assert record["key"] == RunSpec(**{**record["spec"], "checkpoint_dir": "elsewhere"}).key(0)  # not part of the key


def test_beyond_fetchpush_specs_and_tiny_run(tmp_path: Path) -> None:
    from benchmarks.reproduce import beyond_fetchpush as beyond

    args = argparse.Namespace(epoch_steps=2000, max_steps=100_000, test_episodes=50, final_episodes=100, schedule="per-step")
    spec = beyond.build_spec("AACHER A10C10 UTD0.15", args)
    assert (spec.algo, spec.schedule["n_batches"], spec.schedule["n_cycles"], spec.schedule["n_epochs"]) == (
        "aacher",
        15,
        20,
        50,
    )
    assert (spec.hyperparams["n_actors"], spec.hyperparams["n_critics"], spec.threshold) == (10, 10, 0.85)
    ga = beyond.build_spec("AACHER A1C1 GA B1024 UTD0.4", args)  # Table 3.1's Fetch values, from ddpg_her_ga.yml
    assert (ga.algo, ga.schedule["n_batches"], ga.hyperparams["batch_size"]) == ("aacher", 40, 1024)
    assert (ga.hyperparams["n_actors"], ga.hyperparams["n_critics"], ga.hyperparams["gamma"], ga.hyperparams["tau"]) == (
        1,
        1,
        0.928,
        0.516,
    )
    tqc = beyond.build_spec("TQC+HER (rl-zoo)", args)
    assert (tqc.algo, tqc.normalize, tqc.schedule["n_batches"]) == ("tqc", False, 100)
    assert tqc.hyperparams["policy_kwargs"] == {"net_arch": [512, 512, 512], "n_critics": 2}
    assert "n_critics" not in beyond.RL_ZOO_FETCH["policy_kwargs"]  # the DDPG reference shares the dict: not mutated
    # Fields added later (normalize) leave the keys of the committed results as they were, unless they are set.
    committed = json.loads((REPRODUCE / "runs" / "table_3_2.jsonl").read_text().splitlines()[-1])
    spec_fields = {k: tuple(v) if isinstance(v, list) and k == "norm_obs_keys" else v for k, v in committed["spec"].items()}
    assert RunSpec(**spec_fields).key(committed["seed"]) == committed["key"]
    assert RunSpec(**{**spec_fields, "normalize": False}).key(committed["seed"]) != committed["key"]
    # Under its schedule every committed candidate and reference keeps its key (so its run is not repeated); a
    # retired one, whose code is gone, is refused by name with the commit that has it.
    authors = argparse.Namespace(**{**vars(args), "schedule": "authors"})
    for line in (REPRODUCE / "runs" / "beyond_fetchpush.jsonl").read_text().splitlines():
        done = json.loads(line)
        if done["setting"] in beyond.RETIRED:
            with pytest.raises(UsageError, match=f"git checkout {beyond.RETIRED[done['setting']]}"):
                beyond.main(["--settings", done["setting"], "--out", str(tmp_path)])
            continue
        schedule = authors if schedule_label(done) == "authors'" else args
        assert beyond.build_spec(done["setting"], schedule, done["env"]).key(done["seed"]) == done["key"], done["setting"]
    # The authors' schedule: one target update per cycle of 40 gradient steps, Xavier init kept beside layer norm.
    ln = beyond.build_spec("AACHER A1C1 GA B2048 UTD0.4 LN", authors)
    assert (ln.hyperparams["target_update_interval"], ln.normalize_kwargs["raw_clip_obs"]) == (40, 200.0)
    xavier_and_ln = {"net_arch": [256, 256, 256], "layer_norm": True, "weight_init": "xavier_uniform"}
    assert ln.hyperparams["policy_kwargs"] == xavier_and_ln
    redq = beyond.build_spec("AACHER A1C10 M2 GA B256 UTD0.4", authors).hyperparams
    assert (redq["n_critics"], redq["target_reduction"], redq["n_target_critics"]) == (10, "min_subset", 2)
    # The same compute as the best setting: its batch, network and gradient steps, rl-zoo3's values for the rest.
    best = beyond.build_spec(beyond.BEST, authors)
    for setting, algo in [("DDPG+HER (same compute)", "ddpg"), ("TQC+HER (same compute)", "tqc")]:
        same = beyond.build_spec(setting, authors)
        assert (same.algo, same.schedule, same.hyperparams["gamma"], same.normalize) == (algo, best.schedule, 0.95, False)
        assert same.hyperparams["batch_size"] == best.hyperparams["batch_size"] == 2048
        assert same.hyperparams["policy_kwargs"]["net_arch"] == best.hyperparams["policy_kwargs"]["net_arch"]
    assert beyond.build_spec("TQC+HER (same compute)", authors).hyperparams["policy_kwargs"]["n_critics"] == 2
    aubo = beyond.build_spec(beyond.BEST, authors, "AuboReach-v0")  # the other tasks get FetchPush's values unchanged
    assert aubo == replace(best, env_id="AuboReach-v0") and aubo.key(0) != best.key(0)
    with pytest.raises(UsageError, match="one actor and one critic already"):
        beyond.build_spec("AACHER A1C1 (same compute)", authors)  # while the best is A1C1, it is its own reference
    assert beyond.steps_to_threshold({"metrics": {"epochs_to_target": 2, "env_steps": [2000, 4000, 6000]}}) == 4000
    assert beyond.steps_to_threshold({"metrics": {"epochs_to_target": None, "env_steps": [2000]}}) is None

    argv = [
        "--settings", "AACHER A10C10 UTD0.15", "--seeds", "0", "--max-steps", "200", "--epoch-steps", "100",
        "--test-episodes", "2", "--final-episodes", "3", "--executor", "serial", "--out", str(tmp_path),
        "--floor-episodes", "3",
    ]  # fmt: skip
    assert main_guard(beyond.main, argv) == 0
    record = json.loads((tmp_path / "beyond_fetchpush.jsonl").read_text())
    assert record["status"] == "ok", record["error"]
    assert record["metrics"]["env_steps"][: record["metrics"]["epochs_run"]] == [100, 200][: record["metrics"]["epochs_run"]]
    assert record["metrics"]["final"]["episodes"] == 3
    page = (tmp_path / "beyond_fetchpush.md").read_text()
    assert "| AACHER A10C10 UTD0.15 | authors' | 1 |" in page and "Do-nothing floor on FetchPush-v4" in page
    best, final = max(record["metrics"]["success"]), record["metrics"]["final"]
    # the best test and the final success side by side, the latter with the floor on its own episodes
    assert f"| {best:.2f} | {final['success']:.2f} (floor {final['floor_success']:.2f}) |" in page
    assert main_guard(beyond.main, [*argv, "--epoch-steps", "150"]) == 2
    assert main_guard(beyond.main, ["--settings", "SAC", "--out", str(tmp_path)]) == 2


def test_the_beyond_page_has_a_section_per_env_with_its_own_floor_and_plot(tmp_path: Path) -> None:
    from benchmarks.reproduce import beyond_fetchpush as beyond

    def record(env: str, seed: int, curve: list[float], reached: int | None) -> dict:
        final = {"episodes": 100, "success": curve[-1], "floor_success": 0.01}
        metrics = {"env_steps": [2000, 4000], "success": curve, "epochs_to_target": reached, "wall_time": [60.0, 120.0]}
        return {"key": f"{beyond.BEST}|{env}|cfg|{seed}", "status": "ok", "setting": beyond.BEST, "env": env, "seed": seed,
                "spec": {"hyperparams": {}}, "wall_time": 130.0, "metrics": {**metrics, "final": final}}  # fmt: skip

    records = [record("AuboReach-v0", s, [0.5, 0.9], 2) for s in range(3)] + [record("FetchPush-v4", 0, [0.1, 0.2], None)]
    floors = {"FetchPush-v4": {"success": 0.05, "episodes": 100}, "AuboReach-v0": {"success": 0.0, "episodes": 40}}
    page = tmp_path / "beyond_fetchpush.md"
    beyond.render(records, floors, page, "cmd", 4000, 100)
    text = page.read_text()
    push, aubo = text.index("### FetchPush-v4"), text.index("### AuboReach-v0")
    assert push < aubo and "### FetchPickAndPlace-v4" not in text  # the page's order, only envs that ran
    assert "| AACHER A1C1 GA B2048 UTD0.4 | per-step | 1 | > 4,000 | not reached |" in text[push:aubo]
    assert "| AACHER A1C1 GA B2048 UTD0.4 | per-step | 3 | 4,000 | 4,000, 4,000, 4,000 | 0.90, 0.90, 0.90 |" in text[aubo:]
    assert "success 0.00 over the first 40 episodes" in text[aubo:]
    assert (tmp_path / "img" / "beyond_fetchpush.png").exists()
    assert (tmp_path / "img" / "beyond_fetchpush_AuboReach-v0.png").exists()


def test_the_tuned_fetchpush_config_is_the_beyond_page_candidate_it_cites() -> None:
    """zoo_configs/aacher_tuned.yml's FetchPush-v4 trains what the results page measured, schedule included."""
    from benchmarks.reproduce import beyond_fetchpush as beyond
    from benchmarks.reproduce.common import ZOO_CONFIGS, zoo_gradient_steps, zoo_hyperparams

    args = argparse.Namespace(epoch_steps=2000, max_steps=100_000, test_episodes=50, final_episodes=100, schedule="per-step")
    candidate = "AACHER A1C1 GA B2048 UTD0.4"
    measured = beyond.build_spec(candidate, args)
    assert zoo_hyperparams("aacher_tuned.yml", beyond.DEFAULT_ENV) == measured.hyperparams
    assert zoo_gradient_steps("aacher_tuned.yml", beyond.DEFAULT_ENV) == measured.schedule["n_batches"]
    tuned = (ZOO_CONFIGS / "aacher_tuned.yml").read_text()
    assert yaml.safe_load(tuned)[beyond.DEFAULT_ENV]["train_freq"] == [beyond.STEPS_PER_CYCLE, "step"]
    assert f'"{candidate}"' in tuned  # the comment cites the page's row it comes from


def test_table_4_1_mpi_batch_scales_the_batch_by_the_workers_and_gets_its_own_row(tmp_path: Path) -> None:
    from benchmarks.reproduce import table_4_1

    args = argparse.Namespace(epochs=25, n_cycles=15, test_episodes=100, mpi_batch=False, schedule="per-step")
    plain = table_4_1.build_spec("A10C10", "FetchPush-v4", 6, args)
    mpi = table_4_1.build_spec("A10C10", "FetchPush-v4", 6, argparse.Namespace(**{**vars(args), "mpi_batch": True}))
    assert (plain.hyperparams["batch_size"], mpi.hyperparams["batch_size"]) == (256, 1536)
    assert plain.key(0) != mpi.key(0)  # a different run, resumed separately
    # The committed 6-worker runs (SB3's per-step schedule) keep their keys: the flag changes nothing unless given.
    committed = {json.loads(line)["key"] for line in (REPRODUCE / "runs" / "table_4_1.jsonl").read_text().splitlines()}
    assert plain.key(0) in committed

    def record(spec, success: float, **floor: float) -> dict:
        metrics = {"env_steps": [9000, 18000], "success": [0.0, success], "reward": [-50.0, -40.0], "epochs_run": 2}
        metrics["final"] = {"episodes": 100, "success": success, "reward": -40.0, "test_q_mean": -30.0, **floor}
        return {"key": spec.key(0), "status": "ok", "setting": spec.setting, "env": spec.env_id, "seed": 0,
                "n_envs": 6, "spec": {"hyperparams": spec.hyperparams}, "metrics": metrics}  # fmt: skip

    page = tmp_path / "table_4_1.md"
    table_4_1.render([record(plain, 0.06), record(mpi, 0.5, floor_success=0.12, floor_reward=-44.0)], {}, page, "cmd")
    text = page.read_text()
    assert "| A10C10 | 6 | 256 | per-step | 0.06 / -40.0" in text and "| A10C10 | 6 | 1536 | per-step | 0.50 / -40.0" in text
    assert "/ -30.00 (1 seed, 2 epochs, 18,000 steps) |" in text  # a run from before runs measured their own floor
    assert "/ -30.00 (1 seed, 2 epochs, 18,000 steps; zero-action 0.12 on the same episodes, beaten in 1 of 1) |" in text


def test_the_final_tests_floor_is_the_do_nothing_policy_on_those_very_episodes() -> None:
    import torch
    from stable_baselines3 import DDPG
    from stable_baselines3.common.env_util import make_vec_env

    from sb3_aacher.epochs import evaluate
    from sb3_aacher.experiment import final_test, zero_action_episodes

    # Seed 3's test env of FetchPush-v4 often starts the block at the goal, so the episode sets tell apart.
    env = make_vec_env("FetchPush-v4", n_envs=1, seed=10_003)
    model = DDPG("MultiInputPolicy", env, seed=0, device="cpu")
    evaluate(model, env, 5)  # the per-epoch tests draw from the same env before the final one
    output = model.actor.mu[-2]  # the last linear layer before the tanh: zeroed, the policy does nothing
    torch.nn.init.zeros_(output.weight)
    torch.nn.init.zeros_(output.bias)
    final = final_test(model, env, 20)
    assert (final["floor_success"], final["floor_reward"]) == (final["success"], final["reward"])
    # the episodes after them are others, with another floor: the equality above is not one of any two floors
    assert zero_action_episodes(env, 20) != (final["floor_success"], final["floor_reward"])


def test_table_4_1_pairs_each_ensemble_with_ddpg_her_seed_by_seed(tmp_path: Path) -> None:
    from benchmarks.reproduce import table_4_1

    def record(setting: str, seed: int, q: float, curve: list[float]) -> dict:
        final = {"episodes": 100, "success": 1.0, "reward": -2.0, "test_q_mean": q}
        metrics = {"env_steps": [1500, 3000, 4500], "success": curve, "reward": [-2.0] * 3, "epochs_run": 3, "final": final}
        return {"key": f"{setting}|FetchReach-v4|cfg|{seed}", "status": "ok", "setting": setting, "env": "FetchReach-v4",
                "seed": seed, "n_envs": 1, "spec": {"hyperparams": {"batch_size": 256}}, "metrics": metrics}  # fmt: skip

    # A10C10 minus DDPG+HER: +0.01, +0.02, +0.03 on seeds 0-2 (mean 0.02, sd 0.01, t = 0.02 / (0.01 / sqrt 3));
    # seed 3 has only DDPG+HER and is left out; A20C20 has a single shared seed, too few to pair. DDPG+HER first
    # reaches 0.85 in epoch 3, A10C10 in epoch 2 on seeds 0-1 and never on seed 2, so 2 seeds pair for that column.
    records = [record("DDPG+HER", s, -0.05, [0.0, 0.5, 0.9]) for s in range(4)]
    curves = [[0.0, 0.85, 1.0], [0.1, 1.0, 1.0], [0.0, 0.0, 0.8]]
    records += [record("A10C10", s, -0.05 + 0.01 * (s + 1), curves[s]) for s in range(3)]
    records += [record("A20C20", 0, -0.01, [1.0] * 3)]
    page = tmp_path / "table_4_1.md"
    table_4_1.render(records, {}, page, "cmd")
    text = page.read_text()
    same = "+0.000 (sd 0.000, t -, higher in 0)"  # success and reward are equal in every seed
    row = f"| A10C10 | FetchReach-v4 | 1 | 256 | per-step | 3 | {same} | {same} | +0.020 (sd 0.010, t 3.46, higher in 3) |"
    assert f"{row} -1.000 (sd 0.000, t -, higher in 0 of 2) |" in text
    assert "| A20C20 | FetchReach-v4 |" not in text
    assert "(4 seeds, 3 epochs, 4,500 steps)" in text  # DDPG+HER's cell in the main table


def test_table_3_2_ddpg_her_is_baselines_and_mpi_batch_is_its_own_setting() -> None:
    args = argparse.Namespace(
        epochs=40, n_cycles=None, n_batches=None, n_envs=4, raw_goals=False, mpi_batch=False, schedule="authors"
    )
    plain = table_3_2.build_specs("GA+DDPG+HER", "FetchPush-v4", args)
    mpi = table_3_2.build_specs("GA+DDPG+HER", "FetchPush-v4", argparse.Namespace(**{**vars(args), "mpi_batch": True}))
    # Baselines' action penalty and clipped target: without them DDPG+HER never learned FetchPush.
    assert (plain.algo, plain.hyperparams["action_l2"], plain.hyperparams["clip_return"]) == ("baselines_ddpg", 1.0, True)
    assert (plain.hyperparams["batch_size"], mpi.hyperparams["batch_size"]) == (256, 1024)
    assert (plain.setting, mpi.setting) == ("GA+DDPG+HER", "GA+DDPG+HER (MPI batch)") and plain.key(0) != mpi.key(0)
    assert table_3_2.base_setting("DDPG+HER (raw goals) (MPI batch)") == "DDPG+HER"
    assert table_3_2.epoch_shape(vars(mpi), {}) == "4 x 50 cycles x 40 grad of 1,024"
    ddpg = table_3_2.build_specs("DDPG", "FetchPush-v4", argparse.Namespace(**{**vars(args), "mpi_batch": True}))
    assert (ddpg.algo, ddpg.her, ddpg.hyperparams["batch_size"]) == ("ddpg", False, 1024)
    # The paper's door epochs were 20 episodes (10 cycles), not baselines' 50 cycles of a non-reach task.
    door = table_3_2.build_specs("DDPG+HER", "DoorOpening-v0", args)
    assert (door.schedule["n_cycles"], plain.schedule["n_cycles"]) == (10, 50)


def test_replaying_an_old_runs_test_stream_gives_the_floor_its_final_test_measured(tmp_path: Path) -> None:
    from benchmarks.reproduce import replay_floors

    spec = RunSpec(
        setting="DDPG+HER",
        algo="aacher",
        env_id="FetchPush-v4",
        schedule={"n_epochs": 2, "n_cycles": 1, "n_batches": 1, "n_test_episodes": 3},
        hyperparams={"buffer_size": 10_000, "batch_size": 32},
        final_test_episodes=20,
    )
    # On seed 5's test env the 20 episodes after 2 tests of 3 have a floor of 0, those after fewer tests 0.1.
    [record] = run_all([spec], [5], tmp_path / "runs.jsonl", executor="serial")
    measured = {k: record["metrics"]["final"].pop(k) for k in ("floor_success", "floor_reward")}
    restarted = json.loads(json.dumps(record))
    restarted["key"], restarted["wall_time"] = "resumed", 0.0  # as a run that resumed: its process ran for less time
    old = tmp_path / "old.jsonl"
    old.write_text(f"{json.dumps(record)}\n{json.dumps(restarted)}\n")
    assert main_guard(replay_floors.main, [str(old)]) == 0
    replayed, resumed = (json.loads(line)["metrics"]["final"] for line in old.read_text().splitlines())
    assert {k: replayed[k] for k in measured} == measured  # the same episodes, replayed after the fact
    assert "floor_success" not in resumed
    assert main_guard(replay_floors.main, [str(tmp_path / "none.jsonl")]) == 2


def test_smoke_runs_one_seed_of_one_short_epoch_into_its_own_folder(tmp_path: Path) -> None:
    from benchmarks.reproduce import table_4_1

    argv = ["--smoke", "--envs", "FetchReach-v4", "--settings", "DDPG+HER", "--executor", "serial", "--out", str(tmp_path)]
    assert main_guard(table_4_1.main, argv) == 0
    [record] = load_records(tmp_path / "table_4_1.jsonl")
    assert (record["seed"], record["metrics"]["epochs_run"], record["metrics"]["env_steps"]) == (0, 1, [100])
    assert record["metrics"]["final"]["episodes"] == table_4_1.SMOKE["test_episodes"]
    assert "(1 seed, 1 epochs, 100 steps" in (tmp_path / "table_4_1.md").read_text()
    assert main_guard(table_4_1.main, [*argv, "--write-docs"]) == 2
