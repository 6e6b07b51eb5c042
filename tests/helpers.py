"""Shared test utilities: composing the project's Hydra configs outside a Hydra app, tiny
training runs, and the small network, clouds and rotations of the equivariance tests."""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path

import torch
from hydra import compose, initialize_config_dir
from hydra.core.global_hydra import GlobalHydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, open_dict

from multibody.data.generate import generate
from multibody.models import EPNBackbone, EquivariantMotionHead, InvariantSegHead, MultibodyNet
from multibody.training.pipeline import run_train
from studies.jobs import compose_run, save_hydra_files

ROOT = Path(__file__).resolve().parents[1]
CONF = ROOT / "conf"


def compose_config(
    overrides: list[str], tmp_path: Path, config_name: str = "train", data_dir: Path | None = None
) -> DictConfig:
    """Compose ``conf/<config_name>.yaml`` as train.py would, with outputs under ``tmp_path``."""
    GlobalHydra.instance().clear()
    with initialize_config_dir(version_base="1.3", config_dir=str(CONF)):
        cfg = compose(config_name=config_name, overrides=overrides, return_hydra_config=True)
    with open_dict(cfg):
        cfg.paths.root_dir = str(ROOT)
        cfg.paths.data_dir = str(data_dir or tmp_path / "data")
        cfg.paths.log_dir = str(tmp_path / "logs")
        cfg.paths.output_dir = str(tmp_path / "out")
        cfg.hydra.runtime.output_dir = str(tmp_path / "out")
        cfg.hydra.job.num = 0
        cfg.hydra.job.id = "0"
    HydraConfig.instance().set_config(cfg)
    return cfg


#: the smallest run that writes real checkpoints: one training step, one validation batch
TINY_OVERRIDES = [
    "trainer.max_epochs=1",
    "+trainer.limit_train_batches=1",
    "+trainer.limit_val_batches=1",
    "callbacks.rich_progress_bar=null",
    "callbacks.model_summary=null",
    "trainer.enable_progress_bar=false",
    "dataset.datamodule.batch_size=1",
    "dataset.datamodule.eval_batch_size=1",
    "dataset.datamodule.generate.scenes=8",
    "test=false",
]
#: a network small enough for thousands of CPU steps in a test: one EPN level of 4 channels
#: (still all 60 anchors) and a one-layer decoder of width 16
TINY_NET = (
    "model.net.backbone.layers=[{channels:4,stride:4,radius:1.0,neighbors:8}]",
    "model.net.seg_head.level_dims=[4]",
    "model.net.seg_head.embed_dim=16",
    "model.net.seg_head.num_heads=2",
    "model.net.seg_head.ffn_dim=16",
    "model.net.seg_head.decoder_layers=1",
    "model.net.motion_head.feat_dim=4",
    "model.net.motion_head.proj_dim=8",
    "model.net.motion_head.hidden_dim=16",
)
#: no logger (the pipeline then drops LearningRateMonitor, which needs one)
NO_LOGGER = ("logger=none",)
#: the render callback on, every epoch, one validation scene
RENDER = (
    "callbacks=[default,render]",
    "callbacks.render.every_n_epochs=1",
    "callbacks.render.num_scenes=1",
    "callbacks.render.dpi=30",
)


def make_data(root: Path) -> Path:
    """8 generated articulated scenes (15 train / 4 val / 8 test pairs of 512 points)."""
    return generate("articulated", root / "articulated", scenes=8, seed=0)


def train_tiny(out: Path, data: Path, extra: tuple[str, ...] = NO_LOGGER) -> Path:
    """Run :data:`TINY_OVERRIDES` + ``extra`` and return the run's output directory."""
    cfg = compose_config(
        [*TINY_OVERRIDES, f"dataset.datamodule.root={data}", *extra], out, data_dir=data
    )
    run_train(cfg)
    return Path(cfg.paths.output_dir)


#: inference must not need these: each import of them fails in :func:`run_without_hydra`
INFERENCE_FREE_OF = ("hydra", "omegaconf", "lightning", "torchmetrics")


def run_without_hydra(body: str, cwd: Path) -> str:
    """Run the Python lines ``body`` in a fresh interpreter in ``cwd`` where every import of
    :data:`INFERENCE_FREE_OF` fails; assert it succeeds and return its stripped stdout."""
    blocked = "".join(f"sys.modules[{name!r}] = None\n" for name in INFERENCE_FREE_OF)
    done = subprocess.run([sys.executable, "-c", "import sys\n" + blocked + body],
                          capture_output=True, text=True, cwd=cwd, check=False)
    assert done.returncode == 0, done.stderr
    return done.stdout.strip()


#: two EPN levels, small enough for float64 equivariance checks through the whole network
SMALL_LAYERS = [
    {"channels": 6, "stride": 2, "radius": 1.0, "neighbors": 12},
    {"channels": 10, "stride": 2, "radius": 1.5, "neighbors": 12},
]


def small_multibody_net(invariance: str = "point", position_encoding: bool = False) -> MultibodyNet:
    """An untrained float64 network of :data:`SMALL_LAYERS`, 4 slots, seeded weights."""
    torch.manual_seed(0)
    backbone = EPNBackbone(0.3, SMALL_LAYERS)
    seg = InvariantSegHead(backbone.level_dims, 4, invariance=invariance, embed_dim=16,
                           ffn_dim=32, position_encoding=position_encoding)
    motion = EquivariantMotionHead(backbone.out_dim, proj_dim=8, hidden_dim=16)
    return MultibodyNet(backbone, seg, motion).double()


def cloud_pairs(n: int = 128) -> list[torch.Tensor]:
    """Frames 1 and 2 of a batch of two float64 clouds of ``n`` uniform points."""
    gen = torch.Generator().manual_seed(1)
    return [torch.rand(2, n, 3, generator=gen, dtype=torch.float64) for _ in range(2)]


def seeded_rotation(seed: int) -> torch.Tensor:
    """A float64 rotation off the icosahedral group (almost surely), fixed by ``seed``."""
    gen = torch.Generator().manual_seed(seed)
    q, _ = torch.linalg.qr(torch.randn(3, 3, generator=gen, dtype=torch.float64))
    return q * torch.det(q).sign()


def record_run_config(kind: str, overrides: Sequence[str], run_dir: Path) -> None:
    """``.hydra/`` as a study's run of ``kind`` with ``overrides`` writes it (its config as
    composed now), for a fake finished run that the study runner must take as done."""
    save_hydra_files(compose_run(kind, overrides, run_dir), overrides, run_dir)
