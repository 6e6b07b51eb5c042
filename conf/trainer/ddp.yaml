# Multi-process data parallel: gloo on CPU, nccl on GPU (set accelerator=gpu).
# Multi-node: set num_nodes and launch under SLURM / torchrun as Lightning documents.
defaults:
  - default

strategy: ddp
accelerator: cpu
devices: 2
num_nodes: 1
sync_batchnorm: false
use_distributed_sampler: true
