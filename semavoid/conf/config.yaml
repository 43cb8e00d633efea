# semavoid's root config. Groups: data, teacher, student, loss, optim, trainer, callbacks, logger, ablation;
# recipes in recipe/ (+recipe=NAME) override them. train_schema (semavoid.config.TrainConfig, in Hydra's
# ConfigStore) types every section and holds the defaults of those not set here: a key it does not know fails
# while the config is composed.
defaults:
  - train_schema
  - data: synthetic
  - teacher: demo_tiny
  - student: copy_of_teacher
  - loss: paper
  - optim: paper
  - trainer: default
  - callbacks: default
  - logger: csv
  - _self_
  # last, so an ablation's keys win over the groups and this file (a +recipe is composed after it)
  - ablation: none

paths:
  output_dir: ${hydra:runtime.output_dir}

hydra:
  run:
    dir: outputs/${task_name}/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: multirun/${task_name}/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}
  callbacks:
    # a sweep over `ablation` (-m ablation=none,naive) ends with its table; any other sweep is left alone
    ablation_table:
      _target_: semavoid.cli.sweep.AblationTable
