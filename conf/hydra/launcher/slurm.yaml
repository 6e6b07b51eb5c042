# SLURM sweeps through submitit: `python train.py -m hydra/launcher=slurm model.tau=0.5,1,2`.
defaults:
  - submitit_slurm

timeout_min: 240
cpus_per_task: 8
gpus_per_node: 1
tasks_per_node: 1
mem_gb: 32
nodes: 1
partition: null
array_parallelism: 32
