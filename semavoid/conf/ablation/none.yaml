# @package _global_
# The main run: no ablation. `semavoid -m ... ablation=none,naive` sweeps it with ablations; at the sweep's end
# semavoid.cli.sweep.AblationTable writes <sweep dir>/summary.json and ablations.md (docs/training.md, "Ablations").
