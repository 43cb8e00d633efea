"""The held-out summary of a training run (:mod:`.held_out`: ``summary.json`` and its figures) and its optional
matching check (:mod:`.matching_check`, ``summary.matching``)."""
