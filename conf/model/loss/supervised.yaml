# Ours-sup: Hungarian-matched slots supervised by GT instances (CE + dice), motion head by the
# Kabsch motions of the ground-truth flow.
_target_: multibody.training.SupervisedLoss
ce_weight: 1.0
dice_weight: 1.0
rot_weight: 1.0
trans_weight: 1.0
rot_ce_weight: 0.1
