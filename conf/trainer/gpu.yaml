# One GPU with bf16 autocast for the network; geometry (Kabsch SVD, losses) runs in fp32.
defaults:
  - default

accelerator: gpu
devices: 1
precision: bf16-mixed
