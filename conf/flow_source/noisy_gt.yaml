# CONTROLLED EXPERIMENTS ONLY: ground-truth flow plus noise (leaks labels; not unsupervised).
_target_: multibody.flow.NoisyGroundTruthFlow
noise_std: 0.01
outlier_ratio: 0.0
outlier_std: 0.1
seed: 0
