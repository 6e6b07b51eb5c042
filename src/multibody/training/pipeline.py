"""What train.py and eval.py run: instantiate everything from the Hydra config, fit and test,
write ``metrics.json`` into the run's output directory and print the result table."""

from __future__ import annotations

import json
import logging
import os
import time
from pathlib import Path
from typing import Any

import lightning as L
import torch
from hydra.utils import instantiate
from lightning.pytorch.callbacks import Callback, LearningRateMonitor, Timer
from omegaconf import DictConfig, OmegaConf
from rich.console import Console
from rich.table import Table

from multibody.export import read_checkpoint
from multibody.machine import record_machine
from multibody.metrics import SegmentationMetrics

log = logging.getLogger(__name__)

#: metrics.json keys in the column order of the paper's tables
TABLE_KEYS = ("AP", "PQ", "F1", "Pre", "Rec", "mIoU", "RI", "EPE3D")


def choice(group: str) -> str:
    """The option picked for a config group in this run (e.g. ``model`` -> ``ours_unsup``)."""
    from hydra.core.hydra_config import HydraConfig

    if not HydraConfig.initialized():
        return ""
    return str(HydraConfig.get().runtime.choices.get(group, ""))


def instantiate_group(cfg: DictConfig | None) -> list[Any]:
    """Instantiate every ``_target_`` node of a config group (callbacks, loggers)."""
    if not cfg:
        return []
    return [
        instantiate(node)
        for node in cfg.values()
        if isinstance(node, DictConfig) and "_target_" in node
    ]


def prepare(cfg: DictConfig) -> None:
    """Seed everything and set the CPU thread count before anything is built."""
    if cfg.get("seed") is not None:
        L.seed_everything(cfg.seed, workers=True)
    threads = cfg.get("extras", {}).get("num_threads")
    if threads:
        torch.set_num_threads(int(threads))
    if cfg.get("extras", {}).get("print_config"):
        log.info("config:\n%s", OmegaConf.to_yaml(cfg, resolve=False))


def write_metrics(results: dict[str, float], output_dir: str | Path) -> Path:
    """Write the flat ``metrics.json`` (fractions in [0, 1] except EPE3D in scene units)."""
    path = Path(output_dir) / "metrics.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(results, indent=2, sort_keys=True))
    os.replace(tmp, path)
    return path


def print_table(results: dict[str, float], title: str) -> None:
    """Print AP ... EPE3D in the layout of the paper's tables (percentages)."""
    table = Table(title=title)
    for key in TABLE_KEYS:
        table.add_column(key, justify="right")
    table.add_row(
        *[
            "-"
            if key not in results
            else f"{results[key]:.4f}"
            if key == "EPE3D"
            else f"{100 * results[key]:.1f}"
            for key in TABLE_KEYS
        ]
    )
    Console().print(table)


class PRCurveWriter(Callback):
    """Writes ``pr_curve.json`` (recall thresholds, interpolated precision: the curve AP
    averages) of the test split into ``output_dir``. Lightning calls callback hooks before the
    module's own ``on_test_epoch_end``, which computes and resets the metrics, so the
    segmentation metric that saw the test frames still holds them here."""

    def __init__(self, output_dir: str | Path) -> None:
        self.output_dir = Path(output_dir)

    def on_test_epoch_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        seen = [m for m in pl_module.modules()
                if isinstance(m, SegmentationMetrics) and int(m.frames_seen) > 0]
        if len(seen) != 1:
            return
        with seen[0].sync_context():
            recall, precision = seen[0].precision_recall_curve()
        if trainer.is_global_zero:
            curve = {"recall": recall.tolist(), "precision": precision.tolist()}
            self.output_dir.mkdir(parents=True, exist_ok=True)
            (self.output_dir / "pr_curve.json").write_text(json.dumps(curve))


def best_checkpoint(trainer: L.Trainer) -> str | None:
    """The best checkpoint of the callback that tracks a metric (the mid-epoch recovery
    checkpoint callback tracks none), or None to test the weights in memory."""
    for callback in trainer.checkpoint_callbacks:
        if getattr(callback, "monitor", None) and getattr(callback, "best_model_path", ""):
            return callback.best_model_path
    return None


#: ``test_ckpt`` choices of train.py
TEST_CHECKPOINTS = ("best", "last")


def tested_checkpoint(trainer: L.Trainer, which: str, output_dir: str) -> str | None:
    """The checkpoint train.py tests (``which``: best or last), or None for the weights in
    memory (no checkpoint written: they are the last ones)."""
    return best_checkpoint(trainer) if which == "best" else _resolve_ckpt("last", output_dir)


def checkpoint_epoch(path: str | None, trainer: L.Trainer) -> int:
    """The last epoch (0-based) whose training the weights of a checkpoint include, or of the
    weights in memory: the epoch in progress at a mid-epoch save, the final one at the end.
    (A checkpoint's ``epoch`` entry counts completed epochs at the end of training instead.)"""
    if path is None:
        progress = trainer.fit_loop.epoch_progress.state_dict()
    else:
        progress = read_checkpoint(path)["loops"]["fit_loop"]["epoch_progress"]
    return int(progress["current"]["started"]) - 1


def stopped_by_max_time(trainer: L.Trainer) -> bool:
    """Whether ``trainer.max_time`` ended the fit (its Timer ran out) before its steps
    (``max_epochs`` or ``max_steps``) did: the run then trained as far as this machine's
    speed allowed. Call it right after ``fit``: ``test(ckpt_path=...)`` reloads the Timer's
    elapsed time from the checkpoint, on top of this session's."""
    timers = [cb for cb in trainer.callbacks if isinstance(cb, Timer)]
    timed_out = any((left := t.time_remaining("train")) is not None and left <= 0
                    for t in timers)  # fmt: skip
    return timed_out and trainer.global_step < trainer.estimated_stepping_batches


def _resolve_ckpt(ckpt_path: str | None, output_dir: str) -> str | None:
    if ckpt_path == "last":
        path = Path(output_dir) / "checkpoints" / "last.ckpt"
        return str(path) if path.is_file() else None
    if ckpt_path is not None and not Path(ckpt_path).is_file():
        raise FileNotFoundError(f"ckpt_path={ckpt_path} does not exist")
    return ckpt_path


def build(cfg: DictConfig) -> tuple[L.LightningDataModule, L.LightningModule, L.Trainer]:
    """The datamodule, model and trainer of a run, each from its config group."""
    datamodule = instantiate(cfg.dataset.datamodule)
    model = instantiate(cfg.model.module)
    model.run_config = OmegaConf.to_container(cfg, resolve=True)
    loggers = instantiate_group(cfg.get("logger"))
    callbacks = [*instantiate_group(cfg.get("callbacks")), PRCurveWriter(cfg.paths.output_dir)]
    if not loggers:
        # LearningRateMonitor refuses to run without a logger; logger=none must still work
        callbacks = [cb for cb in callbacks if not isinstance(cb, LearningRateMonitor)]
    trainer = instantiate(cfg.trainer, callbacks=callbacks, logger=loggers or False)
    return datamodule, model, trainer


def run_train(cfg: DictConfig) -> dict[str, float]:
    """Fit (``cfg.train``), then test the ``cfg.test_ckpt`` checkpoint (``cfg.test``); returns
    test metrics."""
    if not cfg.model.get("trainable", True):
        raise ValueError(
            f"model={choice('model')} is a training-free baseline: run it with "
            f"`python eval.py model={choice('model')} dataset=...`"
        )
    test_ckpt = cfg.get("test_ckpt", "best")
    if test_ckpt not in TEST_CHECKPOINTS:
        raise ValueError(f"test_ckpt must be one of {TEST_CHECKPOINTS}, got {test_ckpt!r}")
    prepare(cfg)
    record_machine(cfg.paths.output_dir)
    datamodule, model, trainer = build(cfg)
    output_dir = cfg.paths.output_dir
    start = time.perf_counter()
    capped: dict[str, float] = {}
    if cfg.get("train", True):
        trainer.fit(
            model, datamodule=datamodule, ckpt_path=_resolve_ckpt(cfg.ckpt_path, output_dir)
        )
        capped["time_limit_reached"] = float(stopped_by_max_time(trainer))
    fit_seconds = time.perf_counter() - start
    results: dict[str, float] = {}
    if cfg.get("test", True):
        ckpt = tested_checkpoint(trainer, test_ckpt, output_dir)
        trainer.test(model, datamodule=datamodule, ckpt_path=ckpt, weights_only=False)
        results = dict(model.test_results)
        results["train_seconds"] = fit_seconds
        results["tested_epoch"] = checkpoint_epoch(ckpt, trainer)
        results.update(capped)
        write_metrics(results, output_dir)
        print_table(results, f"test: {choice('model')} on {choice('dataset')}")
    metric = cfg.get("optimized_metric")
    if metric and metric in trainer.callback_metrics:
        results.setdefault(metric, float(trainer.callback_metrics[metric]))
    return results


def run_eval(cfg: DictConfig) -> dict[str, float]:
    """Test a checkpoint (``ckpt_path``) or a training-free baseline on the test split."""
    prepare(cfg)
    record_machine(cfg.paths.output_dir)
    datamodule, model, trainer = build(cfg)
    has_params = any(p.requires_grad for p in model.parameters())
    if has_params and cfg.ckpt_path is None:
        raise ValueError(
            f"model {choice('model')} has trainable weights: pass ckpt_path=PATH "
            "(a checkpoint written by train.py)"
        )
    trainer.test(
        model,
        datamodule=datamodule,
        ckpt_path=_resolve_ckpt(cfg.ckpt_path, "."),
        weights_only=False,
    )
    results = dict(model.test_results)
    write_metrics(results, cfg.paths.output_dir)
    print_table(results, f"eval: {choice('model')} on {choice('dataset')}")
    return results
