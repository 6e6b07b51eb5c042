"""Fit a cold-start flow source once and write it in OGC's ``flow_preds`` layout.

``python scripts/export_flow.py dataset=articulated dataset.datamodule.root=data/articulated_300``
fits the built-in Neural Scene Flow Prior (``flow_source=neural_prior``) on every pair of
every split and writes ``<root>/mbs-sapien/flow_preds/neural_prior/``; training and baselines
then read it with ``flow_source.method=neural_prior``. See conf/export_flow.yaml.
"""

import hydra
from hydra.utils import instantiate
from omegaconf import DictConfig

from multibody.flow.export import export_flows
from multibody.training.pipeline import prepare


@hydra.main(version_base="1.3", config_path="../conf", config_name="export_flow")
def main(cfg: DictConfig) -> None:
    prepare(cfg)
    datamodule = instantiate(cfg.dataset.datamodule)
    for summary in export_flows(datamodule, instantiate(cfg.flow_source), cfg.method,
                                cfg.splits, cfg.shard, cfg.num_shards, cfg.batch_size,
                                cfg.overwrite):
        epe = "-" if summary.epe is None else f"{summary.epe:.4f}"
        print(f"{summary.split}: {summary.written} scenes written, {summary.skipped} already "
              f"there, EPE3D {epe}")


if __name__ == "__main__":
    main()
