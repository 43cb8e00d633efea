# semavoid-eval's root config: +benchmark=NAME (avoidance | hpatches | relpose), features=NAME (conf/features) and,
# for the matching benchmarks (hpatches, relpose), matcher=mnn (the paper's mutual nearest neighbours) | lightglue.
defaults:
  - features: sift
  - matcher: mnn
  - semantic_filter: gt
  - _self_

task_name: eval
# Several feature methods in one call (names of conf/features/*.yaml or paths to such files); "NAME+SN" is NAME
# with the semantic filter below. Each gets OUT/<label>/, and OUT/comparison.md holds the table.
compare: []
# Options merged into every compared method's features config, e.g. {descriptor: {name: patch}}.
compare_overrides: null
# Apply the semantic filter to `features` (the "+SN" baseline of a single run). Which masks and how, in
# conf/semantic_filter: gt (default: the benchmark's own masks, an oracle) or paper (YOLOv8-seg, as the paper);
# mode filter (the paper: keypoints on the mask dropped) or refill (the budget filled off the mask).
sn: false
# reuse: keep the features in OUT/features.h5 between runs; overwrite: extract afresh.
cache: reuse

paths:
  output_dir: ${hydra:runtime.output_dir}

hydra:
  run:
    dir: outputs/eval/${oc.select:benchmark.name,none}/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: multirun/eval/${oc.select:benchmark.name,none}/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}
