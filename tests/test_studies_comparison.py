"""The 300-scene comparison (studies.comparison) run by the study runner: which runs it plans
and launches, resume, the refusals, and the numbers and paired statistics of its document."""

from __future__ import annotations

import json
import subprocess

import numpy as np
import pytest

import studies.provenance as provenance
from studies import comparison, jobs
from studies.__main__ import main as run_study
from studies.config import STUDY_DIR, load_study, study_names
from tests.helpers import ROOT, record_run_config

SCORES = {"PQ": 0.4, "F1": 0.5, "Pre": 0.6, "Rec": 0.5, "mIoU": 0.4, "RI": 0.7}
COMPARISONS = [n for n in study_names() if load_study(n).kind == "comparison"]


def fake_data(root, scenes=300):
    (root / "mbs-sapien").mkdir(parents=True)
    ids = list(range(scenes))
    meta = {"train": ids[: scenes * 7 // 10], "val": ids[scenes * 7 // 10: scenes * 8 // 10],
            "test": ids[scenes * 8 // 10:]}
    (root / "mbs-sapien" / "meta.json").write_text(json.dumps(meta))


def write_metrics(run_dir, ap, val=()):
    """metrics.json of a finished run, and a CSV log of its validation AP per epoch ``val``."""
    log = run_dir / "csv" / "version_0"
    log.mkdir(parents=True, exist_ok=True)
    (log / "metrics.csv").write_text("epoch,val/AP,train/loss_epoch\n" + "".join(
        f"{e},{v},\n{e},,1.0\n" for e, v in enumerate(val)))
    metrics = {"AP": ap, **SCORES, "tested_epoch": 5, "train_seconds": 1800.0,
               "time_limit_reached": 0.0}
    (run_dir / "metrics.json").write_text(json.dumps(metrics))


def finish(job, ap, val=(), resumed=False):
    """``job`` finished by the runner with test AP ``ap``."""
    job.run_dir.mkdir(parents=True, exist_ok=True)
    record_run_config(job.kind, job.overrides, job.run_dir)
    write_metrics(job.run_dir, ap, val)
    jobs.record_finish(job, resumed, 60.0)


def study(tmp_path, name="articulated300", seeds=(15, 16)):
    overrides = [f"data.root={tmp_path / 'data'}", f"out={tmp_path / 'runs'}",
                 f"doc={tmp_path / 'doc.md'}", f"seeds=[{','.join(map(str, seeds))}]"]
    cfg = load_study(name, overrides)
    return cfg, overrides, comparison.plan(cfg)


class FakeProcess:
    """A launched run that finishes at once with AP 0.5 (the runner's ``subprocess.Popen``)."""

    launched: list[list[str]] = []

    def __init__(self, command, **kwargs):
        FakeProcess.launched.append(command)
        run_dir = jobs.Path(next(a.split("=", 1)[1] for a in command
                                 if a.startswith("hydra.run.dir=")))
        overrides = [a for a in command[2:]
                     if not a.startswith(("hydra.run.dir=", "ckpt_path="))]
        record_run_config(jobs.Path(command[1]).stem, overrides, run_dir)
        write_metrics(run_dir, 0.5)
        self.returncode = 0

    def poll(self):
        return self.returncode


@pytest.fixture
def launches(monkeypatch):
    FakeProcess.launched = []
    monkeypatch.setattr(jobs.subprocess, "Popen", FakeProcess)
    monkeypatch.setattr(provenance, "machine", lambda: "test machine")
    return FakeProcess.launched


@pytest.mark.parametrize("name", COMPARISONS)
def test_every_comparison_plans_each_rows_seeds_and_names_existing_configs(tmp_path, name):
    cfg, _, groups = study(tmp_path, name)
    training = groups["training"]
    assert [(j.row, j.seed) for j in training] == [(r, s) for s in cfg.seeds for r in cfg.rows]
    assert all(f"seed={j.seed}" in j.overrides for j in training)
    assert [j.row for j in groups["baseline"]] == ["baseline"]
    # a retest tests its own training run's checkpoint
    assert [j.checkpoint_of for j in groups.get("retest", [])] == (
        [j.run_dir for j in training] if cfg.retest else [])
    for experiment in cfg.rows.values():
        assert (ROOT / "conf" / "experiment" / f"{experiment}.yaml").is_file(), experiment
    for override in cfg.baseline:
        group, _, value = override.partition("=")
        if group in ("model", "dataset"):
            assert (ROOT / "conf" / group / f"{value}.yaml").is_file(), override


def test_a_variant_changes_only_what_it_names():
    base, bleed, exact = (load_study(n) for n in ("articulated300", "articulated300_bleed",
                                                   "articulated300_exactflow"))
    assert bleed.data.options == ["noise.bleed_radius=0.1"] and bleed.train == base.train
    assert bleed.data.scenes == base.data.scenes and bleed.rows == base.rows
    # the exact-flow study drops the no-consensus row
    assert list(comparison.drop_null_rows(exact).rows) == ["full"]
    assert exact.retest  # from the ensemble study it has in its defaults
    assert (STUDY_DIR / "articulated300.yaml").is_file()


def test_finished_runs_are_kept_the_missing_one_is_launched_and_the_document_has_the_numbers(
        tmp_path, launches):
    cfg, overrides, groups = study(tmp_path)
    fake_data(tmp_path / "data")
    full15, abl15, full16, abl16 = groups["training"]
    finish(full15, 0.474)
    finish(abl15, 0.492)
    finish(full16, 0.483)
    finish(groups["baseline"][0], 0.231)
    assert run_study(["articulated300", *overrides]) == 0
    assert [c[-1] for c in launches] == [f"hydra.run.dir={abl16.run_dir}"]
    text = (tmp_path / "doc.md").read_text()
    for number in ("47.4", "49.2", "48.3", "23.1", "50.0"):
        assert number in text
    assert abl16.command() in text
    # the rerun launches nothing
    assert run_study(["articulated300", *overrides]) == 0
    assert len(launches) == 1


def test_no_train_tests_the_baseline_and_reports_the_missing_training_runs(tmp_path, launches):
    cfg, overrides, groups = study(tmp_path, seeds=(15,))
    fake_data(tmp_path / "data")
    finish(groups["training"][0], 0.474)
    assert run_study(["articulated300", *overrides, "--no-train"]) == 0
    assert [c[-1] for c in launches] == [f"hydra.run.dir={groups['baseline'][0].run_dir}"]
    assert "abl_s15" in (tmp_path / "doc.md").read_text().split("Not finished")[-1]


def test_a_killed_run_resumes_from_its_checkpoint_and_a_failed_one_is_reported(
        tmp_path, launches, monkeypatch):
    cfg, overrides, groups = study(tmp_path, seeds=(15,))
    fake_data(tmp_path / "data")
    full, abl = groups["training"]
    finish(groups["baseline"][0], 0.231)
    (full.run_dir / "checkpoints").mkdir(parents=True)
    (full.run_dir / "checkpoints" / "last.ckpt").write_bytes(b"")
    monkeypatch.setattr(jobs.Job, "resumable", lambda job: job.run_dir == full.run_dir)

    class FailingAblation(FakeProcess):
        def __init__(self, command, **kwargs):
            super().__init__(command, **kwargs)
            self.returncode = 1 if f"hydra.run.dir={abl.run_dir}" in command else 0

    monkeypatch.setattr(jobs.subprocess, "Popen", FailingAblation)
    assert run_study(["articulated300", *overrides]) == 1
    resumed = next(c for c in launches if c[-1] == f"hydra.run.dir={full.run_dir}")
    assert resumed[-2] == jobs.RESUME and (full.run_dir / "checkpoints" / "last.ckpt").exists()
    assert jobs.read_job_record(full.run_dir)["resumed"] is True
    assert "exit status 1" in (abl.run_dir / "failed.txt").read_text()
    assert not (abl.run_dir / "metrics.json").exists()


def test_runs_of_another_plan_and_data_of_other_scenes_are_refused(tmp_path, launches):
    cfg, overrides, groups = study(tmp_path, seeds=(15,))
    fake_data(tmp_path / "data", scenes=12)
    with pytest.raises(ValueError, match="12 scenes, the study's config asks for 300"):
        run_study(["articulated300", *overrides])
    (tmp_path / "data" / "mbs-sapien" / "meta.json").unlink()
    (tmp_path / "data" / "mbs-sapien").rmdir()
    fake_data(tmp_path / "data")
    other = load_study("articulated300", [*overrides, "seeds=[15]", "train=['logger=csv']"])
    finish(comparison.plan(other)["training"][0], 0.4)
    with pytest.raises(ValueError, match="runs of another plan"):
        run_study(["articulated300", *overrides])
    # a killed start of another plan is refused too, not cleared
    abl = groups["training"][1]
    (abl.run_dir / "checkpoints").mkdir(parents=True)
    (abl.run_dir / "checkpoints" / "last.ckpt").write_bytes(b"")
    assert jobs.killed_start_of_another_plan(abl)
    assert launches == []


def test_generated_data_is_checked_against_its_generator_call(tmp_path, launches, monkeypatch):
    cfg, overrides, _ = study(tmp_path, "articulated300_outliers25", seeds=(15,))
    root = tmp_path / "data"
    calls = []

    def generate(command, **kwargs):
        calls.append(command)
        fake_data(root)

    monkeypatch.setattr(comparison.subprocess, "run", generate)
    comparison.prepare(cfg)
    assert "noise.outlier_fraction=0.25" in calls[0]
    comparison.prepare(cfg)  # present: not generated again
    assert len(calls) == 1
    base = load_study("articulated300", [f"data.root={root}"])
    with pytest.raises(ValueError, match="the data was generated by"):
        comparison.prepare(base)


@pytest.mark.parametrize(
    ("full", "abl", "verdict", "interval"),
    [  # gaps of 2-2.5 AP on every seed: the interval leaves zero
        ([40.0, 45.0, 50.0], [38.0, 42.5, 48.0], "holds", (1.4, 2.9)),
        ([38.0, 42.5, 48.0], [40.0, 45.0, 50.0], "does not hold", (-2.9, -1.4)),
        # a gap as large, but one whose sign flips between seeds
        ([40.0, 45.0, 50.0], [38.0, 47.0, 48.0], "inconclusive", (-5.1, 6.4)),
    ],
)
def test_the_verdict_follows_the_paired_interval(full, abl, verdict, interval):
    found, detail = comparison.paired_verdict(np.array(full), np.array(abl), 0.95)
    low, high = comparison.paired_interval(np.array(full) - np.array(abl), 0.95)
    assert found == verdict and (round(low, 1), round(high, 1)) == interval
    assert f"{low:+.1f}" in detail and f"{high:+.1f}" in detail


def test_the_document_reports_the_paired_statistics_of_test_and_validation_ap(tmp_path,
                                                                             launches):
    cfg, overrides, groups = study(tmp_path, seeds=(15, 16, 17))
    fake_data(tmp_path / "data")
    finish(groups["baseline"][0], 0.231)
    training = {(j.row, j.seed): j for j in groups["training"]}
    full, abl = [0.40, 0.45, 0.50], [0.38, 0.425, 0.48]
    for seed, (f, a) in enumerate(zip(full, abl, strict=True), start=15):
        finish(training["full", seed], f, val=[0.1, 0.2, 0.30, 0.32])
        finish(training["abl", seed], a, val=[0.1, 0.2, 0.31, 0.33 + (seed - 16) * 0.01])
    assert run_study(["articulated300", *overrides]) == 0
    text = (tmp_path / "doc.md").read_text()
    _, test_detail = comparison.paired_verdict(np.array(full) * 100, np.array(abl) * 100, 0.95)
    val_full = [comparison.mean_val_ap(training["full", s].run_dir, 2) for s in (15, 16, 17)]
    val_abl = [comparison.mean_val_ap(training["abl", s].run_dir, 2) for s in (15, 16, 17)]
    _, val_detail = comparison.paired_verdict(np.array(val_full), np.array(val_abl), 0.95)
    assert test_detail in text and val_detail in text
    assert "holds" in text and launches == []


def test_paired_interval_narrows_with_seeds_and_refuses_what_it_cannot_judge():
    gaps = np.array([-1.8, 4.8, 0.3])
    low, high = comparison.paired_interval(gaps, 0.95)
    wider_low, wider_high = comparison.paired_interval(gaps, 0.99)
    assert wider_low < low < gaps.mean() < high < wider_high
    many_low, many_high = comparison.paired_interval(np.tile(gaps, 4), 0.95)
    assert many_high - many_low < (high - low) / 2
    assert comparison.paired_interval(gaps[:1], 0.95) is None
    assert comparison.paired_interval(np.array([1.0, np.nan]), 0.95) is None
    with pytest.raises(ValueError, match=r"confidence must lie in \(0, 1\)"):
        comparison.paired_interval(gaps, 95)


def test_the_lock_of_a_gone_process_is_taken_over_and_a_live_one_refuses(tmp_path):
    out = tmp_path / "runs"
    out.mkdir()
    (out / "study.lock").write_text("999999999")
    with jobs.study_lock(out):
        assert (out / "study.lock").read_text() == str(jobs.os.getpid())
        with pytest.raises(RuntimeError, match="is running into"):
            with jobs.study_lock(out):
                pass
    assert not (out / "study.lock").exists()


def test_run_commands_are_the_printed_commands(tmp_path):
    _, _, groups = study(tmp_path, seeds=(15,))
    job = groups["training"][0]
    command = jobs.process_command(job, resume=False)
    assert command[1].endswith("train.py")
    assert command[2:] == job.arguments()
    assert subprocess.list2cmdline(command[2:]).replace('"', "") in job.command().replace("'", "")
