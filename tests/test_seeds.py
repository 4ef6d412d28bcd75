"""Seed derivation has one definition, and its values never change (datasets and benchmark
rounds are reproduced from them byte for byte)."""

from miscgrasp_drake.datagen.pipeline import scene_seed
from miscgrasp_drake.evaluation.clutter_removal import round_seed
from miscgrasp_drake.seeds import derive_seed

# Values of the definitions before they were merged (datagen.pipeline.scene_seed and
# evaluation.clutter_removal.round_seed, each SeedSequence([run_seed, index]).generate_state).
PINNED = {(0, 0): 2968811710, (0, 1): 3964924996, (42, 7): 1955881634,
          (2**31, 12345): 2465695022, (7, 0): 2083679832, (0, 3): 2613022947,
          (123, 99): 3998280767}


def test_derived_seeds_keep_their_values():
    for (run_seed, index), value in PINNED.items():
        assert derive_seed(run_seed, index) == value
        assert scene_seed(run_seed, index) == value
        assert round_seed(run_seed, index) == value


def test_one_definition():
    assert scene_seed is derive_seed and round_seed is derive_seed


def test_the_benchmark_seeds_are_disjoint_from_the_generators_and_each_other():
    """derive_seed is the same function for scenes and rounds: a benchmark seed equal to a
    generator seed would replay training scenes' seeds as test rounds."""
    from miscgrasp_drake.seeds import GENERATOR_SEEDS, TEST_SEED, VALIDATION_SEED

    assert TEST_SEED != VALIDATION_SEED
    assert not {TEST_SEED, VALIDATION_SEED} & set(GENERATOR_SEEDS)
    generated = {derive_seed(g, i) for g in GENERATOR_SEEDS for i in range(5000)}
    test = {derive_seed(TEST_SEED, i) for i in range(500)}
    validation = {derive_seed(VALIDATION_SEED, i) for i in range(500)}
    assert not test & generated and not validation & generated and not test & validation


def test_evaluate_defaults_to_the_test_seed_and_all_cores():
    import argparse
    import os

    from miscgrasp_drake.evaluation.cli import _experiment, register_cli, run_seed
    from miscgrasp_drake.seeds import TEST_SEED, VALIDATION_SEED

    parser = argparse.ArgumentParser()
    register_cli(parser.add_subparsers())
    args = parser.parse_args(["evaluate", "--experiment", "pile-pile"])
    assert run_seed(args) == TEST_SEED and args.workers == (os.cpu_count() or 1)
    assert args.detection is None and args.approach_contact == "allow"
    assert _experiment(args).objects == ("vgn-pile-test",)
    # The validation twin: training objects on the validation seed, unless --seed says else.
    val = parser.parse_args(["evaluate", "--experiment", "packed-packed-val"])
    assert run_seed(val) == VALIDATION_SEED
    exp = _experiment(val)
    assert exp.name == "packed-packed-val" and exp.objects == ("vgn-packed-train",)
    assert exp.object_count == _experiment(parser.parse_args(
        ["evaluate", "--experiment", "packed-packed"])).object_count
    assert run_seed(parser.parse_args(["evaluate", "--experiment", "pile-pile-val",
                                       "--seed", "3"])) == 3


def test_evaluate_uses_the_detection_a_checkpoint_was_released_for(tmp_path):
    import argparse

    from safetensors import safe_open
    from safetensors.torch import save_file

    from miscgrasp_drake import MODELS_DIR
    from miscgrasp_drake.evaluation.cli import detection_preset, register_cli
    from miscgrasp_drake.learning.checkpoint import CALIBRATION_KEYS

    parser = argparse.ArgumentParser()
    register_cli(parser.add_subparsers())
    release = MODELS_DIR / "checkpoints" / "miscgrasp_skip_infonce_40.safetensors"
    # The same weights without the checked-detection threshold, as a run's own checkpoint.
    untuned = tmp_path / "untuned.safetensors"
    with safe_open(str(release), framework="pt") as f:
        meta = {k: v for k, v in (f.metadata() or {}).items()
                if k != CALIBRATION_KEYS[True]}
        save_file({k: f.get_tensor(k) for k in f.keys()}, str(untuned), metadata=meta)

    def preset(*flags):
        return detection_preset(parser.parse_args(["evaluate", *flags]))

    assert preset("--checkpoint", str(release)) == "checked"
    assert preset("--checkpoint", str(untuned)) == "paper"
    assert preset("--checkpoint", str(untuned), "--detection", "checked") == "checked"


def test_a_run_states_its_configuration_in_its_first_line():
    import argparse
    from pathlib import Path

    from miscgrasp_drake import MODELS_DIR
    from miscgrasp_drake.evaluation.cli import (
        _experiment,
        _planner,
        register_cli,
        run_description,
        run_seed,
    )

    parser = argparse.ArgumentParser()
    register_cli(parser.add_subparsers())
    ckpt = MODELS_DIR / "checkpoints" / "miscgrasp_skip_40.safetensors"
    args = parser.parse_args(["evaluate", "--experiment", "packed-packed", "--checkpoint",
                              str(ckpt), "--workers", "1", "--rescan"])
    args.seed = run_seed(args)
    exp = _experiment(args)
    line = run_description(args, _planner(args, exp.trial), exp, Path("out/x"))
    # The checkpoint's own detection and threshold, VGN's contact rule, the test seed.
    for part in ("packed-packed", "detection checked at threshold 0.25", "protocol paper",
                 "a touched approach closes", "a rescan", "seed 23 (test)", "100 rounds",
                 "1 worker,", "→ out/x"):
        assert part in line, (part, line)
    args = parser.parse_args(["evaluate", "--experiment", "pile-pile-val", "--planner",
                              "top-down", "--approach-contact", "fail", "--workers", "2"])
    args.seed = run_seed(args)
    exp = _experiment(args)
    line = run_description(args, _planner(args, exp.trial), exp, Path("o"))
    assert "a touched approach fails)" in line and "seed 11 (validation)" in line
    assert "2 workers" in line and "threshold" not in line
