# @package _global_
# The README's main job: the full unsupervised model on the small generated articulated
# dataset, sized for 2 CPU cores. Its budget is counted in epochs, so a busy machine slows it
# down but does not change its result (docs/benchmarks.md has the minutes, idle and busy).
#   python train.py experiment=demo
# Two options on top of model=ours_unsup (docs/findings.md, Objective: the merge term; Evaluation: the split pieces ranked last): the merge
# term, which pulls together slots whose Kabsch motions explain each other's points, and
# split_components, which scores the spatially separate pieces of a slot (the symmetric twin
# parts that an invariant head gives one slot) as segments of their own, ranked after the
# network's segments.
defaults:
  - override /dataset: articulated
  - override /model: ours_unsup
  - override /postprocess: split_components

tags: [demo]

model:
  loss:
    merge_weight: 1.0

trainer:
  max_epochs: 11
