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
