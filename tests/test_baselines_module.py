"""ClusteringModel under trainer.test, and the four model configs instantiate."""

from __future__ import annotations

from pathlib import Path

import lightning as L
import numpy as np
import pytest
import torch
from hydra.utils import instantiate
from omegaconf import OmegaConf

from multibody.baselines import ClusteringModel, DBSCANBaseline
from multibody.data.common import PairDataModule, PairDataset, PairKey

CONF = Path(__file__).resolve().parents[1] / "conf" / "model"


class TwoBodyPairs(PairDataset):
    """4 scenes x 2 pairs of two separated boxes moving apart (labels 1, 2)."""

    def __init__(self) -> None:
        super().__init__()
        self.pairs = [PairKey(f"scene{s}", k, k + 1) for s in range(4) for k in range(2)]

    def load_pair(self, index: int) -> dict[str, np.ndarray]:
        rng = np.random.default_rng(index)
        labels = np.repeat([1, 2], 64)
        pc1 = rng.uniform(-0.2, 0.2, (128, 3)) + np.where(labels[:, None] == 1, -0.5, 0.5)
        flow = np.where(labels[:, None] == 1, [0.0, 0.05, 0.0], [0.0, -0.05, 0.0])
        return {"pc1": pc1, "pc2": pc1 + flow, "segm1": labels, "segm2": labels, "flow": flow}


class TwoBodyData(PairDataModule):
    def make_dataset(self, split, augmentation):
        return TwoBodyPairs()

    def setup(self, stage=None):  # in memory: no root folder to check
        self.dataset("test")


def noisy_flow(batch, dataset):
    assert isinstance(dataset, TwoBodyPairs)  # the model passes the test split's dataset
    gen = torch.Generator().manual_seed(0)
    return batch["flow"] + 0.001 * torch.randn(batch["flow"].shape, generator=gen)


def test_trainer_test_logs_metrics():
    model = ClusteringModel(DBSCANBaseline(unit=0.01), noisy_flow, num_slots=4)
    assert not list(model.parameters())
    trainer = L.Trainer(accelerator="cpu", devices=1, logger=False, enable_checkpointing=False,
                        enable_progress_bar=False, enable_model_summary=False)
    trainer.test(model, datamodule=TwoBodyData(root=".", eval_batch_size=3))
    res = model.test_results
    assert set(res) >= {"AP", "PQ", "F1", "Pre", "Rec", "mIoU", "RI", "EPE3D", "AccS", "AccR",
                        "Outlier"}
    for key in ("AP", "PQ", "F1", "mIoU", "RI", "AccS"):
        assert res[key] == pytest.approx(1.0), key
    # EPE of N(0, 0.001^2 I) noise: mean of a chi(3) times 0.001 = 1.596e-3.
    assert res["EPE3D"] == pytest.approx(1.596e-3, rel=0.1)
    assert float(trainer.callback_metrics["test/AP"]) == pytest.approx(1.0)


def test_segment_batch_gives_num_slots_masks():
    model = ClusteringModel(DBSCANBaseline(unit=0.01), noisy_flow, num_slots=1)
    item = TwoBodyPairs()[0]
    masks = model.segment_batch(item["pc1"][None], item["flow"][None])
    # Two clusters into one slot: merged.
    assert masks.shape == (1, 128, 1) and bool((masks == 1).all())


@pytest.mark.parametrize("name", ["dbscan", "ward", "ssc", "trajaffn"])
def test_model_configs_instantiate(name):
    cfg = OmegaConf.merge(
        OmegaConf.load(CONF / f"{name}.yaml"),
        {"seed": 3,
         "flow_source": {"_target_": "multibody.flow.NoisyGroundTruthFlow", "noise_std": 0.0},
         "dataset": {"scale": {"num_slots": 8, "flow_threshold": 0.01,
                               "ignore_npoint_thresh": 0}},
         "metrics": OmegaConf.load(CONF.parent / "eval.yaml").metrics,
         "postprocess": None},
    )
    model = instantiate(cfg.module)
    assert isinstance(model, ClusteringModel) and model.num_slots == 8
    assert model.baseline.unit == 0.01 and model.baseline.seed == 3
    item = TwoBodyPairs()[1]
    labels = model.baseline.segment(item["pc1"].numpy(), item["flow"].numpy())
    assert len(np.unique(labels)) == 2
