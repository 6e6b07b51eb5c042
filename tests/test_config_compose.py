"""Every dataset x model combination composes, resolves and instantiates."""

import lightning as L
import pytest
from hydra.utils import instantiate
from omegaconf import OmegaConf

from multibody.training.pipeline import instantiate_group
from tests.helpers import CONF, compose_config

DATASETS = sorted(p.stem for p in (CONF / "dataset").glob("*.yaml"))
MODELS = sorted(p.stem for p in (CONF / "model").glob("*.yaml"))
REQUIRED_DATASETS = {
    "sapien",
    "ogc_dr",
    "ogc_drsv",
    "kittisf",
    "articulated",
    "rooms",
    "rooms_single_view",
    "traffic",
}
REQUIRED_MODELS = {
    "ours_unsup",
    "ours_sup",
    "abl_no_se3",
    "abl_global",
    "abl_point_inv",
    "abl_flow_current",
    "abl_flow_both",
    "dbscan",
    "ward",
    "ssc",
    "trajaffn",
}


def test_all_required_configs_exist():
    assert REQUIRED_DATASETS <= set(DATASETS)
    assert REQUIRED_MODELS <= set(MODELS)


@pytest.mark.parametrize("dataset", DATASETS)
def test_dataset_composes_with_every_model(dataset, tmp_path):
    for model in MODELS:
        entry = (
            "train"
            if OmegaConf.load(CONF / "model" / f"{model}.yaml").get("trainable", True)
            else "eval"
        )
        cfg = compose_config([f"dataset={dataset}", f"model={model}"], tmp_path, entry)
        OmegaConf.to_container(cfg, resolve=True)  # every interpolation resolves
        module = instantiate(cfg.model.module)
        assert isinstance(module, L.LightningModule), (dataset, model)
    datamodule = instantiate(cfg.dataset.datamodule)
    assert isinstance(datamodule, L.LightningDataModule)


@pytest.mark.parametrize("dataset", DATASETS)
def test_every_dataset_trains_frame_2_on_the_reverse_flow(dataset, tmp_path):
    # OGC's loss has a term for each frame of a pair; ours reads frame 2's flow from the
    # reverse pair, so the training pairs must hold both directions of each pair
    cfg = compose_config([f"dataset={dataset}"], tmp_path)
    pairs = {tuple(p) for p in cfg.dataset.datamodule.train_view_pairs}
    assert pairs and pairs == {(l, k) for k, l in pairs}, dataset


def test_trainer_callbacks_and_loggers_instantiate(tmp_path):
    for trainer in ("cpu", "gpu", "ddp"):
        cfg = compose_config([f"trainer={trainer}"], tmp_path)
        assert cfg.trainer._target_.endswith("Trainer")
    for logger in ("csv", "tensorboard", "wandb", "many"):
        cfg = compose_config([f"logger={logger}"], tmp_path)
        assert instantiate_group(cfg.logger)
    cfg = compose_config([], tmp_path)
    names = {type(cb).__name__ for cb in instantiate_group(cfg.callbacks)}
    assert {
        "ModelCheckpoint",
        "ColdStartFlowIngest",
        "OnlineFlowUpdate",
        "ConsensusReweighting",
    } <= names


def test_sweep_names_reach_the_callbacks(tmp_path):
    cfg = compose_config(["model.alpha=0.5", "model.tau=2"], tmp_path)
    callbacks = {type(cb).__name__: cb for cb in instantiate_group(cfg.callbacks)}
    assert callbacks["OnlineFlowUpdate"].alpha == 0.5
    assert callbacks["ConsensusReweighting"].tau == 2


def test_ablations_set_the_strategy(tmp_path):
    cfg = compose_config(["model=abl_flow_current"], tmp_path)
    assert cfg.model.alpha == 0.0 and cfg.model.tau is None
    cfg = compose_config(["model=abl_no_se3"], tmp_path)
    assert "PointConv" in cfg.model.net.backbone._target_


def test_unknown_config_key_and_dataset_are_rejected(tmp_path):
    from hydra.errors import ConfigCompositionException

    with pytest.raises(ConfigCompositionException, match="nosuchdataset"):
        compose_config(["dataset=nosuchdataset"], tmp_path)
    with pytest.raises(ConfigCompositionException, match="no_such_key"):
        compose_config(["model.no_such_key=1"], tmp_path)


def test_hparams_search_and_launchers_compose(tmp_path):
    cfg = compose_config(["hparams_search=alpha_tau_optuna"], tmp_path)
    assert "model.alpha" in cfg.hydra.sweeper.params
    for launcher in ("joblib_local", "slurm"):
        cfg = compose_config([f"hydra/launcher={launcher}"], tmp_path)
        assert "launcher" in cfg.hydra.launcher._target_.lower()


@pytest.mark.parametrize(("model", "entry"), [("ours_unsup", "train"), ("dbscan", "eval")])
def test_ogc_metric_quirks_reach_the_segmentation_metric(model, entry, tmp_path):
    flags = ("ogc_confidence_indexing", "ogc_pair_label_compression")
    for value in (False, True):
        cfg = compose_config(
            [f"model={model}", *(f"metrics.{flag}={value}" for flag in flags)], tmp_path, entry
        )
        module = instantiate(cfg.model.module)
        metrics = [m for m in module.modules() if type(m).__name__ == "SegmentationMetrics"]
        assert metrics and all(getattr(m, f) is value for m in metrics for f in flags)
