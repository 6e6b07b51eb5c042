"""Train (and test) a model: ``python train.py dataset=ogc_drsv model=ours_unsup``.

Sweeps: ``python train.py -m model.alpha=0.5,0.9 model.tau=1,2``. See README.md.
"""

import hydra
from omegaconf import DictConfig

import multibody.openmp  # noqa: F401  (before torch loads libgomp)
from multibody.training.pipeline import run_train


@hydra.main(version_base="1.3", config_path="conf", config_name="train")
def main(cfg: DictConfig) -> float | None:
    results = run_train(cfg)
    # the value Hydra sweepers (Optuna) optimise
    return results.get(cfg.get("optimized_metric") or "", None)


if __name__ == "__main__":
    main()
