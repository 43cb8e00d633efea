# SLURM through Hydra's submitit launcher (pip install "semavoid[slurm]"); one GPU job per multirun point:
#   semavoid -m +recipe=misanthrope_dedode hydra/launcher=slurm seed=0,1,2 hydra.launcher.partition=gpu
# The paper trained 14 h on one RTX 3090 Ti; timeout_min leaves headroom.
defaults:
  - submitit_slurm

timeout_min: 1200
gpus_per_node: 1
tasks_per_node: 1
cpus_per_task: 8
mem_gb: 64
nodes: 1
name: semavoid_${task_name}
