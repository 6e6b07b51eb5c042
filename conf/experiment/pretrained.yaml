# @package _global_
# The model shipped as multibody.load("pretrained"): the README's main job (experiment=demo)
# trained on generated depth scans of 12 training categories (dataset=articulated_scans)
# instead of complete clouds of 8. Its budget is the demo's, in epochs.
#   python train.py experiment=pretrained
#   python -m multibody.export logs/train/runs/<run> src/multibody/pretrained/articulated_scans.pt
defaults:
  - demo
  - override /dataset: articulated_scans

tags: [pretrained]
