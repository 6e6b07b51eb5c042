# Local parallel sweeps: `python train.py -m hydra/launcher=joblib_local model.alpha=0.5,0.9`.
# Two jobs at a time on a 2-core machine: add extras.num_threads=1 so that each uses one thread.
defaults:
  - joblib

n_jobs: 2
