"""Evaluate a checkpoint or a baseline on the test split.

``python eval.py ckpt_path=logs/train/runs/.../checkpoints/last.ckpt dataset=articulated``
``python eval.py model=dbscan dataset=articulated``
"""

import hydra
from omegaconf import DictConfig

import multibody.openmp  # noqa: F401  (before torch loads libgomp)
from multibody.training.pipeline import run_eval


@hydra.main(version_base="1.3", config_path="conf", config_name="eval")
def main(cfg: DictConfig) -> None:
    run_eval(cfg)


if __name__ == "__main__":
    main()
