"""Seed derivation: the one definition of "the seed of item ``index`` of a run".

Data generation (the seed of scene ``i``: ``datagen.pipeline.scene_seed``) and the benchmark
(the scene seed of round ``i``: ``evaluation.clutter_removal.round_seed``) both use
:func:`derive_seed`, so a dataset's scenes and a benchmark's rounds depend only on (run seed,
index), never on workers, order or planner. The derived values are part of the data formats
(datasets and benchmark logs are reproduced byte for byte from them): never change them
(``tests/test_seeds.py`` pins a few).
"""

from __future__ import annotations

import numpy as np

__all__ = ["GENERATOR_SEEDS", "TEST_SEED", "VALIDATION_SEED", "derive_seed"]

#: The seed discipline (benchmarks/README.md). Every choice — architecture, learning rate,
#: contrast, thresholds, detection presets — is made on benchmark rounds of this seed with
#: the *training* objects.
VALIDATION_SEED = 11
#: The benchmark seed of the published tables, on the test objects: no choice is made on it.
TEST_SEED = 23
#: Run seeds of the shipped data's generators (``ap_*`` 1, ``train_*`` 0, the held-out
#: scenes 7): disjoint from both benchmark seeds, so no benchmark round is a training scene's
#: twin (``derive_seed`` is the same function for scenes and rounds).
GENERATOR_SEEDS = (0, 1, 7)


def derive_seed(run_seed: int, index: int) -> int:
    """A 32-bit seed that is a function of ``(run_seed, index)`` only (NumPy ``SeedSequence``
    entropy ``[run_seed, index]``, its first generated word)."""
    return int(np.random.SeedSequence([int(run_seed), int(index)]).generate_state(1)[0])
