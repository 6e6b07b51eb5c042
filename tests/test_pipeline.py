"""The train/eval pipeline end to end on tiny generated data, and its errors."""

import csv
import json
from pathlib import Path

import pytest
from omegaconf import OmegaConf

from multibody.data.common import DataFormatError
from multibody.export import resolve_checkpoint
from multibody.machine import machine, recorded_machine
from multibody.training.pipeline import run_eval, run_train
from tests.helpers import compose_config, make_data

EVAL_FAST = ["trainer.enable_progress_bar=false", "extras.print_config=false"]
FAST = ["callbacks.rich_progress_bar=null", "callbacks.model_summary=null", *EVAL_FAST]


@pytest.mark.parametrize("dataset", ["sapien", "ogc_dr", "ogc_drsv", "kittisf"])
def test_missing_dataset_path_names_the_expected_layout(dataset, tmp_path):
    missing = tmp_path / "nowhere"
    cfg = compose_config(
        [f"dataset={dataset}", f"dataset.datamodule.root={missing}", *FAST], tmp_path
    )
    with pytest.raises(DataFormatError, match="expected layout") as err:
        run_train(cfg)
    assert str(missing) in str(err.value)


def test_train_refuses_a_baseline_and_eval_needs_a_checkpoint(tmp_path):
    with pytest.raises(ValueError, match="eval.py model=dbscan"):
        run_train(compose_config(["model=dbscan", *FAST], tmp_path))
    data = make_data(tmp_path)
    cfg = compose_config(
        [f"dataset.datamodule.root={data}", *EVAL_FAST], tmp_path, "eval", data_dir=data
    )
    with pytest.raises(ValueError, match="ckpt_path"):
        run_eval(cfg)


def test_eval_runs_a_baseline_and_writes_metrics(tmp_path):
    data = make_data(tmp_path)
    cfg = compose_config(
        ["model=dbscan", f"dataset.datamodule.root={data}", *EVAL_FAST], tmp_path, "eval",
        data_dir=data,
    )
    results = run_eval(cfg)
    written = json.loads((Path(cfg.paths.output_dir) / "metrics.json").read_text())
    assert written == pytest.approx(results)
    # where it was measured, beside it (a study's document names each run's machine)
    assert recorded_machine(cfg.paths.output_dir) == (machine(),)
    for key in ("AP", "PQ", "F1", "Pre", "Rec", "mIoU", "RI"):
        assert 0.0 <= written[key] <= 1.0
    assert written["EPE3D"] > 0  # the noisy cold-start flow it clustered
    # a baseline scores its input flow on the config's motion pairs, as a learned model its
    # cold_EPE3D, and segments the segmentation pairs: without motion pairs the segmentation
    # is the same and the flow is scored on the segmentation pairs instead
    single = run_eval(compose_config(
        ["model=dbscan", f"dataset.datamodule.root={data}",
         "dataset.datamodule.test_motion_pairs=null", *EVAL_FAST],
        tmp_path / "single", "eval", data_dir=data,
    ))
    seg_keys = ("AP", "PQ", "F1", "Pre", "Rec", "mIoU", "RI")
    assert {k: single[k] for k in seg_keys} == pytest.approx({k: results[k] for k in seg_keys})
    assert single["EPE3D"] != pytest.approx(results["EPE3D"])


def read_epoch_losses(run_dir: Path) -> list[float]:
    rows = csv.DictReader(open(next(run_dir.glob("csv/version_0/metrics.csv"))))
    return [float(r["train/loss_epoch"]) for r in rows if r.get("train/loss_epoch")]


@pytest.mark.slow
def test_tiny_unsupervised_run_lowers_the_loss_and_raises_ap(tmp_path):
    """The default model on 24 generated articulated scenes, 8 epochs on 2 CPU cores.

    Measured with the early defaults (mixture dynamic loss on both frames, smoothness
    from sample 200 here): AP 0.000 -> 0.258, PQ 0.000 -> 0.224, mIoU 0.249 -> 0.409,
    RI 0.512 -> 0.634 on the test split (unseen categories). With the smoothness term from
    step 0 the mixture form collapsed here (AP 0.006, docs/findings.md).
    """
    data = tmp_path / "articulated"
    common = [
        f"dataset.datamodule.root={data}",
        "dataset.datamodule.generate.scenes=24",
        # the default pairs in both directions (each pair's frame 2 gets the reverse flow);
        # batch 4 for more steps per epoch: the mixture loss starts slowly from uniform masks
        "dataset.datamodule.batch_size=4",
        # the smoothness start scaled to this data: after ~2 epochs, as 1000 samples are on
        # the demo's 504 pairs an epoch
        "model.loss.smooth_start_samples=200",
        "model.module.optimizer.lr=1e-3",
        *FAST,
    ]
    untrained = run_train(compose_config([*common, "train=false"], tmp_path / "before"))
    cfg = compose_config([*common, "trainer.max_epochs=8"], tmp_path / "after")
    trained = run_train(cfg)
    out = Path(cfg.paths.output_dir)
    assert (out / "checkpoints" / "last.ckpt").is_file()
    assert recorded_machine(out) == (machine(),)
    assert set(json.loads((out / "metrics.json").read_text())) >= {
        "AP", "PQ", "F1", "Pre", "Rec", "mIoU", "RI", "EPE3D", "train_seconds"
    }
    losses = read_epoch_losses(out)
    assert len(losses) == 8 and losses[-1] < losses[0]
    before_after = {k: (untrained[k], trained[k]) for k in ("AP", "PQ", "mIoU", "RI")}
    assert trained["AP"] > untrained["AP"] + 0.1, before_after
    assert trained["PQ"] > untrained["PQ"] + 0.05, before_after
    assert trained["mIoU"] > untrained["mIoU"] + 0.05, before_after
    assert trained["RI"] > untrained["RI"] + 0.05, before_after


def eval_tiny_run(tiny_run: Path, out: Path, extra: tuple[str, ...] = ()) -> dict[str, float]:
    """eval.py on the tiny run's last checkpoint and its data, into ``out``."""
    data = tiny_run.parent / "articulated"
    cfg = compose_config(
        [f"ckpt_path={tiny_run / 'checkpoints' / 'last.ckpt'}",
         f"dataset.datamodule.root={data}", *extra, *EVAL_FAST], out, "eval", data_dir=data,
    )  # fmt: skip
    results = run_eval(cfg)
    assert json.loads((Path(cfg.paths.output_dir) / "metrics.json").read_text()) == (
        pytest.approx(results)
    )
    return results


def test_eval_tests_a_checkpoint(tiny_run, tmp_path):
    results = eval_tiny_run(tiny_run, tmp_path)
    assert 0.0 <= results["AP"] <= 1.0 and results["EPE3D"] > 0


# four passes over the test split (about 4x the plain test above)
@pytest.mark.slow
def test_eval_scores_the_rotation_ensembles_masks_and_the_plain_motions(tiny_run, tmp_path,
                                                                         monkeypatch):
    """The scored masks come from the ensemble (3 rotated passes), the motions do not."""
    from multibody.training import module as module_code

    plain = eval_tiny_run(tiny_run, tmp_path / "plain")
    calls = []

    def spy(net, pc1, pc2, masks1, masks2, rotations):
        calls.append(len(rotations))
        return ensemble_masks(net, pc1, pc2, masks1, masks2, rotations)

    ensemble_masks = module_code.rotation_ensemble_masks
    monkeypatch.setattr(module_code, "rotation_ensemble_masks", spy)
    ensemble = eval_tiny_run(tiny_run, tmp_path / "ensemble", ("model.module.eval_rotations=4",))
    assert calls and set(calls) == {3}
    assert 0.0 <= ensemble["AP"] <= 1.0
    assert ensemble["EPE3D"] == pytest.approx(plain["EPE3D"])


# three tests of the checkpoint
@pytest.mark.slow
def test_flow_and_motion_are_scored_on_the_test_motion_pairs(tiny_run, tmp_path):
    """Segmentation on the split's pairs, flow and motion on ``test_motion_pairs`` (SAPIEN: all
    12 ordered pairs); naming the segmentation pairs gives the single-loader numbers exactly."""

    def evaluate(name: str, pairs: str | None) -> dict[str, float]:
        extra = () if pairs is None else (f"dataset.datamodule.test_motion_pairs={pairs}",)
        return eval_tiny_run(tiny_run, tmp_path / name, extra)

    all_pairs = evaluate("all", None)  # the articulated config's 12 ordered pairs
    single = evaluate("single", "null")
    same = evaluate("same", "[[0,1],[1,2],[2,3],[3,2]]")
    seg_keys = ("AP", "PQ", "F1", "Pre", "Rec", "mIoU", "RI")
    motion_keys = ("EPE3D", "AccS", "AccR", "Outlier", "RotErr", "RotErrMedian", "TransErr",
                   "cold_EPE3D", "head_EPE3D", "head_RotErr")
    for run in (all_pairs, same):
        assert {k: run[k] for k in seg_keys} == {k: single[k] for k in seg_keys}
    assert {k: same[k] for k in motion_keys} == pytest.approx({k: single[k] for k in motion_keys})
    assert all_pairs["EPE3D"] != pytest.approx(single["EPE3D"])


@pytest.mark.slow
def test_multirun_sweep_over_alpha_and_tau_with_the_joblib_launcher(tmp_path):
    """`python train.py -m model.alpha=... model.tau=...` as the README documents it."""
    import subprocess
    import sys

    from tests.helpers import ROOT, TINY_OVERRIDES

    data = make_data(tmp_path)
    cmd = [
        sys.executable, "train.py", "-m", "hydra/launcher=joblib_local",
        "model.alpha=0.5,0.9", "model.tau=1,2",
        *[o for o in TINY_OVERRIDES if not o.startswith("test=")], "extras.print_config=false",
        f"dataset.datamodule.root={data}", "logger=none",
        f"paths.log_dir={tmp_path / 'logs'}",
    ]
    result = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stderr[-4000:]
    runs = sorted((tmp_path / "logs" / "train" / "multiruns").glob("*/*/metrics.json"))
    assert len(runs) == 4
    overrides = {
        tuple(sorted(open(r.parent / ".hydra" / "overrides.yaml").read().split()))
        for r in runs
    }
    assert len(overrides) == 4  # each (alpha, tau) once
    from studies.report import main as report

    (sweep,) = {r.parent.parent for r in runs}
    table = report([str(sweep)])
    for cell in ("0.5 model.tau=1", "0.5 model.tau=2", "0.9 model.tau=1", "0.9 model.tau=2"):
        assert f"| ours_unsup model.alpha={cell} | 1 |" in table


# two training runs; the resume tests (test_reliability_resume) keep a determinism check fast
@pytest.mark.slow
def test_same_seed_gives_identical_metrics_on_cpu(tmp_path):
    """Two runs with the same seed: bitwise-identical test metrics (CPU; see docs/findings.md)."""
    from tests.helpers import TINY_OVERRIDES

    data = make_data(tmp_path)
    overrides = [
        *[o for o in TINY_OVERRIDES if o not in ("test=false", "trainer.max_epochs=1")],
        "trainer.max_epochs=2",
        "+trainer.limit_test_batches=3",
        f"dataset.datamodule.root={data}",
        "logger=none",
    ]
    first, second = (
        run_train(compose_config(overrides, tmp_path / name, data_dir=data))
        for name in ("a", "b")
    )
    first.pop("train_seconds"), second.pop("train_seconds")
    assert first == second


@pytest.mark.parametrize("which", ["best", "last"])
def test_train_tests_the_checkpoint_test_ckpt_names(which, tmp_path):
    """test_ckpt=last tests the final epoch even when an earlier one scored best on val;
    metrics.json records the tested epoch, which the study's notes read."""
    from tests.helpers import NO_LOGGER, TINY_NET, train_tiny

    data = make_data(tmp_path)
    extra = (*NO_LOGGER, *TINY_NET, "trainer.max_epochs=3", "test=true",
             "+trainer.limit_test_batches=1", f"test_ckpt={which}")
    out = train_tiny(tmp_path / which, data, extra)
    tested = json.loads((out / "metrics.json").read_text())["tested_epoch"]
    best = next(p for p in (out / "checkpoints").glob("epoch_*.ckpt"))
    assert tested == (int(best.stem.split("_")[1]) if which == "best" else 2)
    # evaluations and renders of the run (the study's) find the same checkpoint
    assert resolve_checkpoint(out, "tested") == best  # no .hydra/config.yaml: best
    (out / ".hydra").mkdir()
    OmegaConf.save(OmegaConf.create({"test_ckpt": which}), out / ".hydra" / "config.yaml")
    assert resolve_checkpoint(out, "tested") == (
        best if which == "best" else out / "checkpoints" / "last.ckpt"
    )


def test_metrics_say_when_the_time_cap_ended_training(tmp_path):
    """A run that trainer.max_time stops before max_epochs records time_limit_reached 1 (the
    study names such runs: a slower machine trains them less); one that ends by its epochs 0."""
    from tests.helpers import NO_LOGGER, TINY_NET, train_tiny

    data = make_data(tmp_path)
    base = (*NO_LOGGER, *TINY_NET, "trainer.max_epochs=3", "test=true",
            "+trainer.limit_test_batches=1", "test_ckpt=last")
    for name, cap, reached, epoch in (("capped", "00:00:00:00", 1.0, 0),
                                      ("uncapped", "00:01:00:00", 0.0, 2)):
        out = train_tiny(tmp_path / name, data, (*base, f"trainer.max_time={cap}"))
        metrics = json.loads((out / "metrics.json").read_text())
        assert (metrics["time_limit_reached"], metrics["tested_epoch"]) == (reached, epoch)


def test_a_timer_out_after_the_last_step_is_not_a_cap_stop(monkeypatch):
    """The Timer may run out in the last validation, or count a checkpoint's time again after
    ``test(ckpt_path=...)``: the steps decide whether the cap cut the training."""
    from types import SimpleNamespace

    from lightning.pytorch.callbacks import Timer

    from multibody.training.pipeline import stopped_by_max_time

    timer = Timer(duration="00:00:01:00")
    monkeypatch.setattr(timer, "time_remaining", lambda stage: -1.0)
    for steps, stopped in ((6, False), (4, True)):
        trainer = SimpleNamespace(callbacks=[timer], global_step=steps,
                                  estimated_stepping_batches=6)
        assert stopped_by_max_time(trainer) is stopped
    monkeypatch.setattr(timer, "time_remaining", lambda stage: 5.0)
    assert not stopped_by_max_time(SimpleNamespace(callbacks=[timer], global_step=4,
                                                   estimated_stepping_batches=6))


def test_an_unknown_test_ckpt_is_refused_before_training(tmp_path):
    cfg = compose_config(["test_ckpt=first", *FAST], tmp_path)
    with pytest.raises(ValueError, match="test_ckpt must be one of"):
        run_train(cfg)
