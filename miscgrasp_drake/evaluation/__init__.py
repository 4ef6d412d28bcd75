"""The paper's simulated benchmark: experiments, clutter-removal rounds, metrics, EGAD classes
and result tables (``experiments``, ``clutter_removal``, ``planners``, ``metrics``,
``egad_classes``, ``tables``; ``cli`` adds ``miscgrasp evaluate | egad-classes |
benchmark-tables``)."""
