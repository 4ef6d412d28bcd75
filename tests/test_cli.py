"""The ``miscgrasp`` command as a user reads it: help text and defaults on every option,
``-q``/``-v`` on both sides of every subcommand, ``--no-progress`` on the long commands, no
developer notes or missing files in the help, and the benchmark's readable refusals."""

from __future__ import annotations

import argparse
import re
from pathlib import Path

import pytest

from miscgrasp_drake import cli

REPO = Path(__file__).resolve().parents[1]
#: The commands that show a progress bar.
LONG_COMMANDS = [("train",), ("generate-data",), ("dataset", "rebuild"), ("evaluate",),
                 ("egad-classes",), ("objects", "import")]


def _parsers():
    return list(cli.subparsers_of(cli.build_parser()))


def _options(parser):
    return [a for a in parser._actions
            if not isinstance(a, argparse._HelpAction | argparse._VersionAction)]


def _expanded_help(parser, action) -> str:
    formatter = parser._get_formatter()
    return formatter._expand_help(action) if action.help else ""


@pytest.mark.parametrize("path,parser", _parsers(), ids=lambda x: " ".join(x) if
                         isinstance(x, tuple) else "")
def test_every_option_has_help_and_shows_its_default(path, parser):
    for action in _options(parser):
        name = "/".join(action.option_strings) or action.dest
        assert action.help, f"miscgrasp {' '.join(path)}: {name} has no help text"
        if (action.option_strings and action.nargs != 0 and not action.required
                and action.default not in (None, "", argparse.SUPPRESS)):
            text = _expanded_help(parser, action).lower()
            assert "default" in text, f"miscgrasp {' '.join(path)}: {name} hides its default"
    parser.format_help()  # formats (no stray % in a help text)


def test_filled_help_names_train_configs_defaults():
    from miscgrasp_drake.learning.train import TrainConfig

    defaults = TrainConfig()
    for dest in ("seed", "val_every", "checkpoint_every"):
        assert f"(default: {getattr(defaults, dest)})" in cli._HELP_FILL[("train",)][dest]
    assert defaults.num_threads is None and defaults.amp and defaults.progress


def test_help_holds_no_developer_notes_and_names_files_that_exist():
    for path, parser in _parsers():
        texts = [parser.description or "", parser.epilog or ""] + [
            a.help or "" for a in _options(parser)]
        for text in texts:
            for note in ("wired in", "top-level CLI", "cli.py"):
                assert note not in text, f"miscgrasp {' '.join(path)}: {note!r} in {text!r}"
            for token in re.findall(r"(?:models|diagrams|datasets|benchmarks)/[\w./-]+", text):
                token = token.rstrip(".,;:)")
                if "." in Path(token).name:  # a file the help names
                    assert (REPO / token).exists(), f"miscgrasp {' '.join(path)}: {token}"
    train = dict(_parsers())[("train",)]
    assert "models/checkpoints/train_cpu_40.yaml" in train.description


def test_every_subcommand_takes_q_and_v_before_and_after_its_name():
    parser = cli.build_parser()
    for path, sub in cli.subparsers_of(parser):
        strings = sub._option_string_actions
        assert {"-v", "--verbose", "-q", "--quiet"} <= set(strings), path
    for argv in (["-v", "objects", "list"], ["objects", "list", "-v"],
                 ["objects", "-v", "list"]):
        args = parser.parse_args(argv)
        assert args.verbose and not args.quiet, argv
    for argv in (["-q", "dataset", "export", "a", "b"], ["dataset", "export", "a", "b", "-q"],
                 ["demo", "--quiet"], ["--quiet", "station-demo"]):
        args = parser.parse_args(argv)
        assert args.quiet and not args.verbose, argv
    args = parser.parse_args(["demo"])
    assert not args.quiet and not args.verbose


@pytest.mark.parametrize("path", LONG_COMMANDS, ids=" ".join)
def test_long_commands_take_no_progress(path):
    parser = dict(_parsers())[path]
    assert "--no-progress" in parser._option_string_actions


def test_evaluate_passes_no_progress_to_the_benchmark(monkeypatch, tmp_path):
    from miscgrasp_drake.errors import UserError
    from miscgrasp_drake.evaluation import clutter_removal

    seen = {}

    def run_experiment(planner, exp, out, **kwargs):
        seen.update(kwargs)
        raise UserError("stop here")

    monkeypatch.setattr(clutter_removal, "run_experiment", run_experiment)
    base = ["evaluate", "--planner", "top-down", "--scene", "pile", "--objects", "procedural",
            "--rounds", "1", "--workers", "1", "--out", str(tmp_path)]
    assert cli.main([*base, "--no-progress"]) == 2 and seen["progress"] is False
    assert cli.main(base) == 2 and seen["progress"] is True


def test_evaluate_detects_from_the_pre_grasp_of_the_experiments_grasp_protocol(monkeypatch,
                                                                              tmp_path):
    """The network planner of a run checks grasps from the pre-grasp its experiment's trial
    (``ExperimentConfig.trial``) runs them with, not from the protocol's defaults."""
    import dataclasses as dc

    from miscgrasp_drake import MODELS_DIR
    from miscgrasp_drake.errors import UserError
    from miscgrasp_drake.evaluation import cli as evaluation_cli
    from miscgrasp_drake.evaluation import clutter_removal
    from miscgrasp_drake.grasp_protocol import GraspProtocol

    experiment = evaluation_cli._experiment
    pregrasp = GraspProtocol().pregrasp_distance + 0.03

    def longer_pregrasp(args):
        exp = experiment(args)
        return exp.replace(trial=dc.replace(exp.trial, pregrasp_distance=pregrasp))

    monkeypatch.setattr(evaluation_cli, "_experiment", longer_pregrasp)
    seen = {}

    def run_experiment(planner, exp, out, **kwargs):
        seen.update(planner=planner, exp=exp)
        raise UserError("stop here")

    monkeypatch.setattr(clutter_removal, "run_experiment", run_experiment)
    checkpoint = MODELS_DIR / "checkpoints" / "vgn_40.safetensors"
    assert cli.main(["evaluate", "--checkpoint", str(checkpoint), "--scene", "pile",
                     "--objects", "procedural", "--approach-contact", "fail", "--rounds", "1",
                     "--workers", "1", "--out", str(tmp_path)]) == 2
    assert seen["planner"].protocol == seen["exp"].trial
    assert not seen["exp"].trial.allow_approach_contact
    assert seen["planner"].gripper.pregrasp_distance == pregrasp


@pytest.mark.parametrize("command", ["egad-classes", "benchmark-tables"])
def test_result_folders_default_to_the_current_directory(command):
    """An installed package lives in site-packages: results go to ``benchmarks/results`` of
    the current directory, not beside the package."""
    from miscgrasp_drake.evaluation import cli as evaluation_cli
    from miscgrasp_drake.evaluation import tables

    parser = dict(_parsers())[(command,)]
    out = parser._option_string_actions["--out"].default
    assert Path(out) == Path("benchmarks", "results") == tables.DEFAULT_OUT
    assert evaluation_cli.DEFAULT_OUT == tables.DEFAULT_OUT


def _custom_run(root):
    import json

    from miscgrasp_drake.evaluation.clutter_removal import AttemptLog, RoundLog, round_path

    d = root / "pile-procedural-5" / "top-down"
    d.mkdir(parents=True)
    (d / "run.json").write_text(json.dumps({"planner": "top-down"}))
    attempts = [AttemptLog(k, [0.0] * 3, [0, 0, 0, 1.0], 0.05, 1.0,
                           "success" if ok else "slipped", ok, None, None, 1, 0.1, 0.2, 3)
                for k, ok in enumerate((True, False, False))]
    RoundLog("pile-procedural-5", "top-down", 0, 0, 3, attempts, "max_failures",
             {"objects": []}, wall_time=2.0).save(round_path(d, 0))
    return d


def test_benchmark_tables_of_a_custom_run_says_so_and_fails(tmp_path, capsys):
    _custom_run(tmp_path / "runs")
    rc = cli.main(["benchmark-tables", "--runs", str(tmp_path / "runs"), "--out",
                   str(tmp_path / "tables")])
    err = capsys.readouterr().err
    assert rc == 2
    assert "no table covers its experiments (pile-procedural-5)" in err and "rounds.csv" in err
    assert not list((tmp_path / "tables").glob("*.md"))


def test_a_one_round_interval_says_it_has_none(tmp_path):
    from miscgrasp_drake.evaluation.clutter_removal import load_rounds
    from miscgrasp_drake.evaluation.metrics import summarize

    m = summarize(load_rounds(_custom_run(tmp_path)))
    assert m.rounds == 1 and m.sr_interval.format() == "33.3 (1 round: no interval)"
    assert "[" not in m.dr_interval.format()
