"""The command line: help, one clear message and exit code 2 for bad input, the lazy target registry."""

import re
import subprocess
import sys
from importlib.metadata import EntryPoint
from pathlib import Path

import pytest
import yaml

import ga_tune.targets as registry
from ga_tune.cli import main
from ga_tune.errors import ConfigError


def run(argv, capsys):
    code = main(argv)
    captured = capsys.readouterr()
    return code, captured.err.strip()


@pytest.fixture
def space_file(tmp_path):
    path = tmp_path / "space.yaml"
    path.write_text("b0: {type: int, low: 0, high: 1}\nb1: {type: int, low: 0, high: 1}\n")
    return str(path)


def python_args(space_file, tmp_path, *extra):
    return [
        "--target",
        "python",
        "--function",
        "ga_tune.benchmark_functions:onemax",
        "--space",
        space_file,
        "--out",
        str(tmp_path / "run"),
        "--no-progress",
        "--no-report",
        *extra,
    ]


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--population", "1"], "population=1 must be an integer >= 2"),
        (["--pressure", "3"], "pressure=3.0 must be a number in [1, 2]"),
        (["--mutation-rate", "-0.1"], "mutation_rate=-0.1 must be a number in [0, 1]"),
        (["--elitism", "30", "--mode", "generational"], "elitism=30 must be an integer in [0, population)"),
        (["--dask-address", "tcp://x:1"], "needs executor='dask'"),
        (["--bits", "0"], "bits=0 must be an integer in [1, 62]"),
    ],
)
def test_out_of_range_values_exit_2_with_one_message(extra, message, space_file, tmp_path, capsys):
    code, err = run(python_args(space_file, tmp_path, *extra), capsys)
    assert code == 2 and message in err and len(err.splitlines()) == 1


def test_unknown_target_and_target_errors(tmp_path, capsys, space_file):
    code, err = run(["--target", "nope", "--out", str(tmp_path / "x")], capsys)
    assert code == 2 and "unknown target 'nope'; known targets:" in err and "ddpg_her" in err
    code, err = run(["--target", "ddpg_her", "--out", str(tmp_path / "x")], capsys)
    assert code == 2 and "needs --env" in err
    code, err = run(["--target", "python", "--space", space_file, "--out", str(tmp_path / "x")], capsys)
    assert code == 2 and "needs --function" in err
    code, err = run(
        ["--target", "python", "--function", "nosuchmodule:f", "--space", space_file, "--out", str(tmp_path / "x")], capsys
    )
    assert code == 2 and "cannot load --function 'nosuchmodule:f'" in err
    code, err = run(
        ["--target", "python", "--function", "ga_tune.benchmark_functions:onemax", "--out", str(tmp_path / "x")], capsys
    )
    assert code == 2 and "no default search space; give one with --space FILE" in err
    assert not (tmp_path / "x").exists()


def test_config_file_keys_are_checked_and_flags_override_it(tmp_path, capsys, space_file):
    bad = tmp_path / "bad.yaml"
    bad.write_text("target: python\npopulaton: 10\n")
    code, err = run(["--config", str(bad), "--out", str(tmp_path / "x")], capsys)
    assert code == 2 and "unknown keys ['populaton']" in err and "allowed keys:" in err
    options = tmp_path / "options.yaml"
    options.write_text("target: python\ntarget_options: {function: 'a:b', colour: red}\n")
    code, err = run(["--config", str(options), "--space", space_file, "--out", str(tmp_path / "x")], capsys)
    assert code == 2 and "unknown options ['colour'] for target 'python'" in err

    good = tmp_path / "good.yaml"
    good.write_text(
        yaml.safe_dump(
            {
                "target": "python",
                "population": 6,
                "generations": 9,
                "executor": "serial",
                "target_options": {"function": "ga_tune.benchmark_functions:onemax"},
            }
        )
    )
    assert (
        main(
            [
                "--config",
                str(good),
                "--generations",
                "1",
                "--space",
                space_file,
                "--out",
                str(tmp_path / "ok"),
                "--no-progress",
                "--no-report",
            ]
        )
        == 0
    )
    resolved = yaml.safe_load((tmp_path / "ok" / "config.yaml").read_text())
    assert (resolved["population"], resolved["generations"], resolved["executor"]) == (6, 1, "serial")
    assert list(resolved["space"]) == ["b0", "b1"]
    code, err = run(["--config", str(good), "--space", space_file, "--out", str(tmp_path / "ok")], capsys)
    assert code == 2 and "already holds a run; continue it with `ga-tune resume" in err


def test_bad_space_file_exits_2(tmp_path, capsys):
    path = tmp_path / "space.yaml"
    path.write_text("x: {type: float, low: 0, high: 1, step: 0.3}\n")
    code, err = run(
        [
            "--target",
            "python",
            "--function",
            "ga_tune.benchmark_functions:onemax",
            "--space",
            str(path),
            "--out",
            str(tmp_path / "x"),
        ],
        capsys,
    )
    assert code == 2 and "gene 'x': high - low = 1.0 is not a whole number of steps of 0.3" in err


@pytest.mark.parametrize(
    ("target", "space", "extra", "message"),
    [
        ("ddpg_her", "polyakk: {type: float, low: 0, high: 1, step: 0.1}", [], "genes ['polyakk'] are not hyperparameters of"),
        ("ddpg_her", "n_actors: {type: int, low: 1, high: 4}", [], "genes ['n_actors'] are not hyperparameters of"),
        ("aacher", "batch_size: {type: int, low: 0, high: 256}", [], "gene 'batch_size' (int, 0 to 256) must be an int gene"),
        ("aacher", "layer_norm: {type: int, low: 0, high: 2}", [], "whose values are 0 or 1"),
        ("aacher", "n_batches: {type: float, low: 0, high: 1, step: 0.5}", [], "gene 'n_batches' (float, 0.0 to 1.0)"),
        ("aacher", "gamma: {type: float, low: 0.9, high: 1, step: 0.01}", ["--n-critics", "1:5"], "has no n_critics gene"),
        ("sb3", "learnin_rate: {type: log, low: 0.0001, high: 0.01}", ["--algo", "td3"], "of target 'sb3 --algo td3'"),
        ("sb3", "random_eps: {type: float, low: 0, high: 1, step: 0.1}", ["--algo", "ppo"], "genes ['random_eps'] are not"),
    ],
)
def test_a_space_the_rl_target_cannot_use_exits_2_before_any_evaluation(target, space, extra, message, tmp_path, capsys):
    path = tmp_path / "space.yaml"
    path.write_text(space + "\n")
    out = tmp_path / "run"
    argv = ["--target", target, "--env", "FetchReach-v4", "--space", str(path), "--out", str(out), "--no-progress", *extra]
    code, err = run(argv, capsys)
    assert code == 2 and message in err and len(err.splitlines()) == 1
    assert not (out / "journal.jsonl").exists()


def test_the_documented_beyond_search_space_is_one_the_aacher_target_accepts():
    from pathlib import Path

    from ga_tune.space import SearchSpace

    text = (Path(__file__).parents[2] / "docs" / "ga_tune.md").read_text()
    space = SearchSpace.from_dict(yaml.safe_load(text.split("# beyond_space.yaml\n", 1)[1].split("```", 1)[0]))
    assert {"n_actors", "n_critics", "n_batches", "batch_size", "layer_norm", "clip_return"} <= set(space.names)
    spec = registry.get_target("aacher")
    spec.check_space(space, **{**spec.option_defaults(), "env": "FetchPush-v4"})  # raises if the docs drift


def test_argparse_errors_exit_2(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["--target", "python", "--executor", "gpu-cloud"])
    assert exit_info.value.code == 2 and "invalid choice: 'gpu-cloud'" in capsys.readouterr().err


def test_help_explains_every_flag(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["--target", "ddpg_her", "--help"])
    out = capsys.readouterr().out
    assert exit_info.value.code == 0
    for flag in [
        "--env",
        "--max-epochs",
        "--threshold",
        "--consecutive",
        "--unreached-fitness",
        "--population",
        "--generations",
        "--mode",
        "--pairs",
        "--pressure",
        "--mutation-rate",
        "--bits",
        "--encoding",
        "--preset",
        "--workers",
        "--executor",
        "--dask-address",
        "--timeout",
        "--seeds-per-eval",
        "--reevaluate",
        "--out",
        "resume",
        "report",
    ]:
        assert flag in out
    from ga_tune.cli import build_parser

    for action in build_parser(registry.get_target("ddpg_her"))._actions:
        assert action.help, f"{action.option_strings} has no help"


def test_registry_loads_entry_points_lazily(monkeypatch):
    fake = [
        EntryPoint("broken", "no_such_package.ga_target:TARGET", registry.ENTRY_POINT_GROUP),
        EntryPoint("python", "no_such_package:TARGET", registry.ENTRY_POINT_GROUP),
        EntryPoint("onemax_plugin", "ga_fitness_helpers:PLUGIN", registry.ENTRY_POINT_GROUP),
        EntryPoint("renamed", "ga_fitness_helpers:PLUGIN", registry.ENTRY_POINT_GROUP),
    ]
    monkeypatch.setattr(registry, "entry_points", lambda group: fake if group == registry.ENTRY_POINT_GROUP else [])
    assert list(registry.available_targets()) == ["python", "broken", "onemax_plugin", "renamed"]
    assert registry.available_targets()["python"] == "ga_tune.targets.python:TARGET"  # built-ins win
    assert registry.get_target("python").name == "python"  # a broken plug-in does not break the others
    with pytest.raises(ConfigError, match="target 'broken' .* could not be loaded"):
        registry.get_target("broken")
    with pytest.raises(ConfigError, match="registered as 'renamed' but its TargetSpec says 'onemax_plugin'"):
        registry.get_target("renamed")
    assert registry.get_target("onemax_plugin").option_defaults() == {"bonus": 0.0}


def test_a_plugin_target_runs_through_the_cli_with_its_own_flag(monkeypatch, tmp_path):
    fake = [EntryPoint("onemax_plugin", "ga_fitness_helpers:PLUGIN", registry.ENTRY_POINT_GROUP)]
    monkeypatch.setattr(registry, "entry_points", lambda group: fake)
    argv = [
        "--target",
        "onemax_plugin",
        "--bonus",
        "10",
        "--population",
        "4",
        "--generations",
        "8",
        "--executor",
        "serial",
        "--out",
        str(tmp_path / "run"),
        "--no-progress",
        "--no-report",
    ]
    assert main(argv) == 0
    resolved = yaml.safe_load((tmp_path / "run" / "config.yaml").read_text())
    assert resolved["target_options"] == {"bonus": 10.0} and list(resolved["space"]) == ["b0", "b1", "b2", "b3"]
    best = yaml.safe_load((tmp_path / "run" / "best.yaml").read_text())
    assert best == {"onemax_plugin": {"b0": 1, "b1": 1, "b2": 1, "b3": 1}}  # 16 chromosomes, 36 candidates: found


def test_the_packages_targets_are_entry_points():
    """ga_tune knows the RL and LIMO targets only through the entry points their packages declare."""
    found = registry.available_targets()
    assert {name: found[name] for name in ("ddpg_her", "aacher", "sb3", "limo")} == {
        "ddpg_her": "sb3_aacher.ga_targets.ddpg_her:TARGET",
        "aacher": "sb3_aacher.ga_targets.aacher:TARGET",
        "sb3": "sb3_aacher.ga_targets.sb3:TARGET",
        "limo": "limo_py.ga_target:TARGET",
    }
    assert registry.BUILTIN_TARGETS == {"python": "ga_tune.targets.python:TARGET"}


def test_ga_tune_imports_nothing_it_tunes():
    """No module of ga_tune names sb3_aacher, limo_py or aubo_envs: the dependency points one way."""
    import ga_tune

    root = Path(ga_tune.__file__).parent
    offenders = [
        f"{path.relative_to(root)}: {package}"
        for path in root.rglob("*.py")
        for package in ("sb3_aacher", "limo_py", "aubo_envs")
        if re.search(rf"^\s*(from|import) {package}\b", path.read_text(), re.MULTILINE)
    ]
    assert offenders == []


def test_targets_load_without_torch_sb3_limo_or_zoo():
    """ga-tune starts fast: loading the CLI and the RL targets' specs imports no torch, SB3, env, LIMO or zoo."""
    code = (
        "import sys; import ga_tune.cli, ga_tune.tuner, ga_tune.report; from ga_tune.targets import get_target; "
        "[get_target(name) for name in ('python', 'ddpg_her', 'aacher', 'sb3')]; "
        "bad = [m for m in ('torch', 'stable_baselines3', 'gymnasium', 'limo_py', 'rl_zoo3', 'optuna', 'sb3_aacher.aacher') "
        "if m in sys.modules]; print(bad); sys.exit(1 if bad else 0)"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr


def test_without_out_a_fresh_run_folder_is_made(tmp_path, monkeypatch, capsys, space_file):
    monkeypatch.chdir(tmp_path)
    argv = python_args(space_file, tmp_path, "--population", "4", "--generations", "1", "--executor", "serial")
    i = argv.index("--out")
    del argv[i : i + 2]
    assert main(argv) == 0
    assert "choose with --out DIR" in capsys.readouterr().out
    (run_dir,) = (tmp_path / "runs").iterdir()
    assert run_dir.name.startswith("ga-python-") and (run_dir / "journal.jsonl").is_file()
