# Exactly the paper's loss: KL(masked-renormalised teacher || student), no extra terms: every key at the default of
# LossConfig (semavoid/config/sections.py; the keys and their meaning are tabled in docs/training.md).
