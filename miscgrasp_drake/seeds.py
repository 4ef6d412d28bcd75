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

__all__ = ["derive_seed"]


def derive_seed(run_seed: int, index: int) -> int:
    """A 32-bit seed that is a function of ``(run_seed, index)`` only (NumPy ``SeedSequence``
    entropy ``[run_seed, index]``, its first generated word)."""
    return int(np.random.SeedSequence([int(run_seed), int(index)]).generate_state(1)[0])
