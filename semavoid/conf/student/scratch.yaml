# The teacher's architecture, randomly initialised (the paper's Misanthrope_s ablation).
init: scratch
detector: ${teacher}
