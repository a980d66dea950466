"""``dmloco`` refuses bad input with one line naming it and exit status 2, before any work.

Every case here ended in a traceback (exit 1), ran without the option it silently ignored, or
failed only after the whole run, before these checks existed. Budgets are tiny so that, even
where a check were missing, the command would stop soon.
"""

import argparse
import shutil
from pathlib import Path

import pytest

from dmloco_algos.cli import build_parser, main
from dmloco_algos.common.arguments import VIDEO_SUFFIXES, check_live_outputs, check_output
from dmloco_algos.data.minari_io import SAMPLE_DATASET
from dmloco_gym import __version__

CHECKOUT_DATASETS = Path(__file__).resolve().parents[1] / "datasets"
TINY_EXPERT = ["--timesteps", "32", "--num-envs", "2", "--n-steps", "8", "--batch-size", "16", "--no-progress"]
TINY_FINETUNE = ["--timesteps", "4", "--num-envs", "2", "--n-steps", "2", "--eval-every", "0", "--no-progress"]


def run_cli(argv: list[str], capsys) -> tuple[int, str, str]:
    """``main(argv)``'s exit status (argparse's own errors included), stdout and stderr."""
    try:
        status = main(argv)
    except SystemExit as exit:  # argparse refuses a bad value while parsing
        status = exit.code
    captured = capsys.readouterr()
    return status, captured.out, captured.err


def assert_refused(argv: list[str], capsys, *named: str) -> str:
    """The command exits 2 with an ``error:`` line naming each of ``named``, no traceback, nothing run."""
    status, out, err = run_cli(argv, capsys)
    assert status == 2, f"{argv} exited {status}: {err[-500:]}"
    assert "error:" in err and "Traceback" not in err
    for text in named:
        assert text in err, f"{text!r} not in {err!r}"
    assert "episode ended" not in out and "| trot |" not in out  # no run happened
    return err


@pytest.mark.parametrize(
    "argv, named",
    [
        (["evaluate", "--seed", "-1"], ["--seed", "-1"]),
        (["demo", "--seed", "-1"], ["--seed", "-1"]),
        (["run", "--seed", "-1"], ["--seed", "-1"]),
        (["corpus", "--seed", "-1"], ["--seed", "-1"]),
        (["collect", "--seed", "-1"], ["--seed", "-1"]),
        (["pretrain", "--seed", "-1"], ["seed=-1"]),
        (["train-expert", "--gait", "trot", "--seed", "-1", *TINY_EXPERT], ["seed=-1"]),
        (["finetune", "--seed", "-1", *TINY_FINETUNE], ["seed=-1"]),
        (["demo", "--seconds", "inf"], ["--seconds", "inf"]),
        (["demo", "--seconds", "nan"], ["--seconds", "nan"]),
        (["demo", "--seconds", "0"], ["--seconds", "0"]),
        (["run", "--seconds", "-1"], ["--seconds", "-1"]),
        (["evaluate", "--episodes", "0"], ["--episodes", "0"]),
        (
            ["train-expert", "--gait", "trot", "--reward-scale", "fall=abc", *TINY_EXPERT],
            ["--reward-scale", "fall=abc"],
        ),
    ],
    ids=lambda value: " ".join(value) if isinstance(value, list) else None,
)
def test_bad_numbers_are_refused_naming_them(argv, named, capsys):
    assert_refused(argv, capsys, *named)


@pytest.mark.parametrize(
    "flags, named",
    [
        (["--n-steps", "0"], "n_steps=0"),
        (["--batch-size", "0"], "batch_size=0"),
        (["--gamma", "2"], "gamma=2.0"),
        (["--residual-scale", "-5"], "residual_scale=-5.0"),
        (["--learning-rate", "nan"], "learning_rate=nan"),
    ],
)
def test_train_expert_refuses_bad_hyperparameters(flags, named, tmp_path, capsys):
    assert_refused(["train-expert", "--gait", "trot", "--run-dir", str(tmp_path), *TINY_EXPERT, *flags], capsys, named)
    assert not any(tmp_path.iterdir())  # refused before the run wrote anything


@pytest.mark.parametrize("flag", ["--n-steps", "--batch-size"])
def test_finetune_and_pretrain_refuse_zero_sizes(flag, tmp_path, capsys):
    name = flag[2:].replace("-", "_")
    argv = ["finetune", "--run-dir", str(tmp_path / "ft"), *TINY_FINETUNE, flag, "0"]
    assert_refused(argv, capsys, f"{name}=0")
    if flag == "--batch-size":  # pretrain has no --n-steps
        assert_refused(["pretrain", "--run-dir", str(tmp_path / "pt"), "--batch-size", "0"], capsys, "batch_size=0")


def test_collect_refuses_an_empty_dataset_and_a_versionless_id(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path))
    small = ["collect", "--policy", "reference", "--gait", "trot", "--dataset-id", "dmloco/tiny-v0"]
    for count in ("0", "-2"):
        assert_refused([*small, "--episodes-per-gait", count], capsys, f"--episodes-per-gait {count}")
    assert not any(tmp_path.iterdir())  # no dataset written
    err = assert_refused(["collect", "--sample", "--dataset-id", "dmloco/noversion"], capsys, "dmloco/noversion")
    assert "-vN" in err and "dmloco/aliengo-multigait-v0" in err  # how an id looks


def test_a_corrupt_dataset_is_one_line_with_the_rebuild_command(tmp_path, monkeypatch, capsys):
    shutil.copytree(CHECKOUT_DATASETS / SAMPLE_DATASET, tmp_path / SAMPLE_DATASET)
    next((tmp_path / SAMPLE_DATASET).rglob("main_data.hdf5")).write_bytes(b"not hdf5")
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path))
    argv = ["pretrain", "--dataset", SAMPLE_DATASET, "--run-dir", str(tmp_path / "run"), "--steps", "1"]
    err = assert_refused(argv, capsys, "dmloco: error:", SAMPLE_DATASET, "is corrupt", "main_data.hdf5")
    assert "rebuild it with `dmloco collect --sample --policy reference`" in err


@pytest.mark.parametrize(
    "argv, named",
    [
        (["demo", "--task", "transition", "--command", "0.5", "0", "0", "--seconds", "0.1"], ["--command"]),
        (["evaluate", "--task", "transition", "--gait", "trot", "--episodes", "1"], ["--gait trot", "transition"]),
        (["evaluate", "--task", "language", "--gait", "trot", "--episodes", "1"], ["--gait trot", "language"]),
        (["evaluate", "--split", "val", "--gait", "trot", "--episodes", "1"], ["--split val", "velocity"]),
    ],
    ids=["demo-transition-command", "evaluate-transition-gait", "evaluate-language-gait", "evaluate-velocity-split"],
)
def test_options_the_task_would_ignore_are_refused(argv, named, capsys):
    assert_refused(argv, capsys, "dmloco: error:", *named)


def test_unwritable_outputs_are_refused_before_the_run(tmp_path, capsys):
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    evaluate = ["evaluate", "--policy", "reference", "--gait", "trot", "--episodes", "1"]
    assert_refused([*evaluate, "--json", str(blocker / "eval.json")], capsys, "--json", "is not a directory")
    assert_refused([*evaluate, "--json", str(tmp_path)], capsys, "--json", "is a directory")
    demo = ["demo", "--seconds", "0.1"]
    assert_refused([*demo, "--video", str(tmp_path / "x.txt")], capsys, "--video", ".txt", ".mp4", ".gif")
    assert_refused([*demo, "--gait-diagram", str(tmp_path / "x.nope")], capsys, "--gait-diagram", ".nope", ".png")
    assert not (tmp_path / "x.txt").exists()


def test_writable_outputs_pass_the_check(tmp_path):
    for name in ("new/folders/eval.json", "clip.MP4", "clip.gif", "plain"):
        check_output(tmp_path / name, "--out", VIDEO_SUFFIXES if "." in name and "json" not in name else None)
    check_live_outputs(tmp_path / "run.mp4", tmp_path / "gait.pdf")
    assert sorted(p.name for p in tmp_path.iterdir()) == []  # checking writes nothing


def test_debug_shows_the_traceback(tmp_path, capsys):
    empty = tmp_path / "empty.pt"
    empty.write_bytes(b"")
    for argv in (["--debug", "evaluate", "--policy", str(empty)], ["evaluate", "--policy", str(empty), "--debug"]):
        with pytest.raises(ValueError, match="empty.pt"):
            main(argv)
    assert_refused(["evaluate", "--policy", str(empty)], capsys, "dmloco: error:", "empty.pt")


def test_version(capsys):
    assert run_cli(["--version"], capsys)[:2] == (0, f"dmloco {__version__}\n")


def _subparsers() -> dict[str, argparse.ArgumentParser]:
    parser = build_parser()
    action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(action.choices)


@pytest.mark.parametrize("command", sorted(_subparsers()))
def test_help_shows_every_default(command, monkeypatch):
    monkeypatch.setenv("COLUMNS", "10000")  # one line per option
    subparser = _subparsers()[command]
    text = " ".join(subparser.format_help().split())
    for action in subparser._actions:
        if not action.option_strings or action.help == argparse.SUPPRESS or isinstance(action, argparse._HelpAction):
            continue
        assert action.help, f"{command} {action.option_strings[0]} has no help text"
        default = action.default
        if default is None or default is False or default == [] or default == argparse.SUPPRESS:
            continue
        shown = " ".join(map(str, default)) if isinstance(default, (list, tuple)) else str(default)
        line = " ".join(action.help.split())
        assert f"(default: {shown})" in text or "(default" in line, f"{command} {action.option_strings[0]}: {line}"
