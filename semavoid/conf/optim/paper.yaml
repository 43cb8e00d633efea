# The paper's optimiser: AdamW (wd 1e-4), 500-step linear warm-up 1e-9 -> 5e-4, lr x0.5 after 30 validations without
# improvement, no cosine decay: every key at the default of OptimConfig (semavoid/config/sections.py).
