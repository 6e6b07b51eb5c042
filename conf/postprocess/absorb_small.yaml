# @package _global_
# Give the points of every slot with fewer than min_points points to their most probable other
# slot (multibody.models.absorb_small_slots): the protocol scores each non-empty slot as a
# part, and slivers of a few boundary points are false positives. Opt in:
# `python train.py postprocess=absorb_small` (docs/findings.md, session 10: +0.9 to +2.2
# validation AP on three demo checkpoints at 20 points).
postprocess:
  _target_: multibody.models.absorb_small_slots
  _partial_: true
  min_points: ${dataset.scale.min_segment_points}
