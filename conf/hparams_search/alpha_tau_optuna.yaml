# @package _global_
# Optuna search over the flow-update weight alpha and the consensus temperature tau:
#   python train.py hparams_search=alpha_tau_optuna
defaults:
  - override /hydra/sweeper: optuna

optimized_metric: val/AP

hydra:
  mode: MULTIRUN
  sweeper:
    _target_: hydra_plugins.hydra_optuna_sweeper.optuna_sweeper.OptunaSweeper
    storage: null
    study_name: alpha_tau
    n_jobs: 1
    direction: maximize
    n_trials: 20
    sampler:
      _target_: optuna.samplers.TPESampler
      seed: 1234
      n_startup_trials: 5
    params:
      model.alpha: interval(0.0, 1.0)
      model.tau: interval(0.1, 5.0)
