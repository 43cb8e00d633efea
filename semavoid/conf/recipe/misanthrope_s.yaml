# @package _global_
# The paper's ablation Misanthrope_s: as misanthrope_dedode, but the student starts from random weights.
defaults:
  - misanthrope_dedode
  - override /student: scratch

task_name: misanthrope_s
