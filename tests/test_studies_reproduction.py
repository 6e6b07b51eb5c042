"""The reproduction study (`python -m studies reproduce_<size>`): its plan, the test-time
rotation and the PR-curve dump it relies on, and the whole study end to end at smoke size
(tiny data and networks, one training step per row)."""

from __future__ import annotations

import csv
import json
import re
from pathlib import Path

import numpy as np
import pytest
import torch

from multibody.data.common import Augmentation
from multibody.data.sapien import SapienDataModule
from multibody.motion.matching import gt_masks
from studies.__main__ import main as reproduce
from studies.config import load_study
from studies.jobs import estimate_seconds, is_time_cap, last_wins, unique_jobs
from studies.report import Row
from studies.reproduction import GROUPS, Planner
from studies.reproduction_document import (
    FLOW_EPE_COLUMN,
    MOTION_EPE_COLUMN,
    Check,
    above,
    dataset_table,
    metric_table,
    within_spread,
)
from tests.helpers import record_run_config

#: every section the document must have when all groups run
SECTIONS = (
    "## Table 2 analogue", "## Table 1 analogue", "## Tables 3 / 4 analogues", "### rooms",
    "### rooms_single_view", "### traffic", "## Pilot study (a)", "## Pilot study (c)",
    "## Sensitivity to alpha and tau", "## Complexity",
    "## Where our numbers differ from the paper's and why",
)


@pytest.fixture(scope="module")
def smoke(tmp_path_factory) -> dict[str, Path]:
    """The whole study at smoke size, once for the module (about a minute on 2 cores)."""
    root = tmp_path_factory.mktemp("reproduce")
    paths = {"out": root / "runs", "data": root / "data", "doc": root / "docs" / "repro.md"}
    argv = ["reproduce_smoke", f"out={paths['out']}", f"data_dir={paths['data']}",
            f"doc={paths['doc']}"]
    paths["status"] = reproduce(argv)
    paths["argv"] = argv
    return paths


@pytest.mark.slow
def test_smoke_study_writes_every_table_plot_and_ordering(smoke):
    assert smoke["status"] == 0, "a run of the smoke study failed (see its failed.txt)"
    text = smoke["doc"].read_text()
    for section in SECTIONS:
        assert section in text, f"the document lacks {section!r}"
    # every embedded figure exists, and the four kinds of plot are there
    images = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", text)
    for image in images:
        assert (smoke["doc"].parent / image).is_file(), f"missing figure {image}"
    names = " ".join(images)
    for kind in ("pr_articulated.png", "alpha_tau.png", "training_curves.png", "renders/"):
        assert kind in names, f"no {kind} figure embedded"
    # every ordering got a verdict from measured numbers
    verdicts = re.findall(r"\*\*(holds|does not hold|inconclusive|not measured)\*\* "
                          r"\(measured", text)
    assert len(verdicts) >= 9 and "not measured" not in verdicts
    # every planned row finished: no empty AP cell in the Table 2 rows
    table2 = text.split("## Table 2 analogue")[1].split("##")[0]
    rows = [line for line in table2.splitlines() if line.startswith("| ") and "runs" not in line]
    assert len(rows) == 7 and all(line.split("|")[3].strip() != "-" for line in rows)
    # one machine line: every run (training, test, complexity count) recorded this machine
    assert "\n- Machine: " in text and "Machine not recorded" not in text
    assert "exact commands" in text
    # the budgets the runs had (smoke: one epoch, one batch), the categories of each split
    assert "Training budget (and tested checkpoint) per run: articulated" in text
    assert "trainer.max_epochs=1" in text
    splits = [rf"{s} \((\d+)\): " for s in ("train", "val", "test")]
    assert re.search("categories " + "[^;]*; ".join(splits), text), "no split categories"
    assert re.search(r"disjoint object categories \(\d+ for training\)", text)
    assert "- Classical baselines on articulated: dbscan " in text
    assert re.search(r"- Tables 3 / 4: `ours_unsup` trained 1 \(rooms\), 1 \(rooms_single_view\)"
                     r", 1 \(traffic\) optimiser steps \(articulated: 1\)", text)


@pytest.mark.slow
def test_pr_curves_average_to_the_reported_ap(smoke):
    curves = sorted(smoke["out"].glob("*/*/*/pr_curve.json"))
    assert len(curves) >= 20  # every train and eval run of the study
    for path in curves:
        precision = json.loads(path.read_text())["precision"]
        ap = json.loads((path.parent / "metrics.json").read_text())["AP"]
        assert np.mean(precision) == pytest.approx(ap, abs=1e-6), path


@pytest.mark.slow
def test_rerun_skips_finished_runs_and_redoes_a_missing_one(smoke, capsys):
    only = [*smoke["argv"], "groups=[complexity]"]
    finished = smoke["out"] / "complexity" / "epn" / "job.json"
    stamp = json.loads(finished.read_text())["finished"]
    assert reproduce(only) == 0
    assert "3 of 3 runs already done; running 0" in capsys.readouterr().out
    assert json.loads(finished.read_text())["finished"] == stamp
    (finished.parent / "metrics.json").unlink()
    assert reproduce(only) == 0
    assert "2 of 3 runs already done; running 1" in capsys.readouterr().out
    assert (finished.parent / "metrics.json").is_file()


@pytest.mark.slow
def test_eval_augmentation_rotates_val_and_test_pairs_only(smoke):
    root = smoke["data"] / "repro_smoke" / "articulated"
    plain = SapienDataModule(str(root), num_points=128)
    rotated = SapienDataModule(str(root), num_points=128,
                               eval_augmentation=Augmentation(rotation="so3"))
    for split in ("val", "test"):
        a, b = plain.dataset(split)[0], rotated.dataset(split)[0]
        rot = b["aug_rot"]
        assert not torch.allclose(rot, torch.eye(3))
        torch.testing.assert_close(rot @ rot.T, torch.eye(3), atol=1e-5, rtol=0)
        for key in ("pc1", "pc2", "flow"):
            torch.testing.assert_close(b[key], a[key] @ rot.T, atol=1e-5, rtol=0)
        assert torch.equal(a["segm1"], b["segm1"])
    torch.testing.assert_close(rotated.dataset("train")[0]["pc1"], plain.dataset("train")[0]["pc1"])
    # the same pair gets the same rotation every time (seeded by index): tests repeat
    torch.testing.assert_close(rotated.dataset("test")[0]["aug_rot"],
                               SapienDataModule(str(root), num_points=128,
                                                eval_augmentation=Augmentation(rotation="so3"))
                               .dataset("test")[0]["aug_rot"])


def test_plan_shares_runs_orders_evals_after_training_and_seeds_main_rows(tmp_path):
    cfg = load_study("reproduce_small")
    plan = Planner(cfg, tmp_path).plan(GROUPS)
    jobs = unique_jobs(plan)
    full = [j for j in plan["table1"] if j.row == "ours_unsup"]
    assert full and full[0].run_dir in {j.run_dir for j in plan["table2"]}
    assert len({j.run_dir for j in jobs}) == len(jobs)
    trained = {j.run_dir: i for i, j in enumerate(jobs)}
    for i, job in enumerate(jobs):
        if job.checkpoint_of is not None:
            assert trained[job.checkpoint_of] < i, f"{job.row} runs before its training run"
    ogc = [j for j in plan["table2"] if j.row == "ogc_style"]
    assert {j.seed for j in ogc} == {10, 11, 12}
    # a row named otherwise than its model config: OGC's recipe is ablation row 1's config
    assert all("experiment=articulated_abl_no_se3" in j.overrides for j in ogc)
    assert all(j.run_dir.parent.name == "ogc_style" for j in ogc)
    # each budget key once per command, the dataset's and then the group's entry winning
    budget = {o.split("=")[0]: o for o in cfg.overrides.train}
    for job in (j for j in jobs if j.kind == "train"):
        expected = dict(budget)
        for o in [*cfg.overrides.train_datasets.get(job.dataset, []),
                  *(cfg.pilot_a.budget if job.row.startswith("pilot_a") else [])]:
            expected[o.split("=")[0]] = o
        keys = [o.split("=")[0] for o in job.overrides]
        assert all(keys.count(k) == 1 for k in expected), job.command()
        assert set(expected.values()) <= set(job.overrides), job.row
    pilot = next(j for j in jobs if j.row == "pilot_a_epn")
    assert "trainer.max_epochs=16" in pilot.overrides
    # the small size must fit the 90 minutes by its own per-run estimates
    assert estimate_seconds(cfg, jobs) <= 90 * 60
    with pytest.raises(ValueError, match="unknown study group.*table2"):
        Planner(cfg, tmp_path).plan(["table9"])
    with pytest.raises(FileNotFoundError, match="studies: .*reproduce_small"):
        load_study("huge")


def test_last_wins_keeps_the_last_override_of_each_key_in_place():
    assert last_wins(["a=1", "b=2", "a=3", "+c=4", "c=5"]) == ["b=2", "a=3", "+c=4", "c=5"]


def test_ordering_checks_follow_the_numbers():
    assert above("c", ("a", 0.5), ("b", 0.3)).holds is True
    assert above("c", ("a", 0.5), ("b", 0.3), margin=0.25).holds is False
    missing = above("c", ("a", None), ("b", 0.3))
    assert missing.holds is None and "not measured" in missing.line()
    line = above("c", ("a", 0.2), ("b", 0.3)).line()
    assert line == "- c: **does not hold** (measured a 20.0 vs b 30.0)"
    assert Check("c", True, "x").line() == "- c: **holds** (x)"
    assert Check("c", None, "x", inconclusive=True).line() == "- c: **inconclusive** (x)"


def test_a_gap_within_the_full_models_seed_spread_is_said_so():
    row = Row("articulated", "ours_unsup", 3, {"AP": 0.22}, {"AP": 0.10})
    close = within_spread(above("c", ("ours_unsup", 0.22), ("x", 0.25)), row, 0.25)
    assert close.holds is False and "within ours_unsup's seed spread (± 10.0 over 3" in close.line()
    far = within_spread(above("c", ("ours_unsup", 0.22), ("x", 0.05)), row, 0.05)
    assert far.holds is True and "spread" not in far.line()
    single = Row("articulated", "ours_unsup", 1, {"AP": 0.22}, {"AP": float("nan")})
    assert "spread" not in within_spread(above("c", ("a", 0.22), ("x", 0.25)), single, 0.25).line()


def test_rotation_check_is_inconclusive_when_nothing_is_segmented_upright():
    from types import SimpleNamespace

    from omegaconf import OmegaConf

    from studies.reproduction_document import rotation_checks

    cfg = OmegaConf.create({"pilot_a": {"dataset": "d", "nets": ["pointconv", "epn"],
                                        "test_rotation": "so3"},
                            "orderings": {"far_ratio": 0.5, "min_upright_ap": 0.1}})

    class Res:
        def __init__(self, ap):
            self.ap = ap

        def row(self, dataset, row):
            return SimpleNamespace(mean={"AP": self.ap[row]})

    def check(pc_all, pc_rot, epn_all, epn_rot):
        res = Res({"pilot_a_pointconv_all": pc_all, "pilot_a_pointconv_so3": pc_rot,
                   "pilot_a_epn_all": epn_all, "pilot_a_epn_so3": epn_rot})
        return rotation_checks(cfg, res)[0]

    assert check(0.40, 0.10, 0.40, 0.38).holds is True
    assert check(0.40, 0.10, 0.40, 0.20).holds is False
    vacuous = check(0.011, 0.006, 0.001, 0.001)
    assert vacuous.holds is None and vacuous.inconclusive and "below" in vacuous.detail


def test_motion_probe_masks_are_one_hot_and_refuse_labels_beyond_the_slots():
    masks = gt_masks(torch.tensor([[1, 2, 2, 3]]), 4)
    assert masks.shape == (1, 4, 4) and torch.equal(masks.sum(-1), torch.ones(1, 4))
    assert masks[0, :, 1].tolist() == [0, 1, 1, 0]
    with pytest.raises(ValueError, match="1..2"):
        gt_masks(torch.tensor([[1, 3]]), 2)


def test_a_run_of_another_plan_or_an_eval_of_an_older_checkpoint_is_not_done(tmp_path):
    """Changing a budget must redo the run, not report the old one under the new command."""
    from studies.jobs import Job, jobs_to_run

    def finish(job: Job, finished: str) -> None:
        job.run_dir.mkdir(parents=True, exist_ok=True)
        record_run_config(job.kind, job.overrides, job.run_dir)
        (job.run_dir / "metrics.json").write_text("{}")
        record = {"command": job.command(), "plan": job.command(), "finished": finished}
        (job.run_dir / "job.json").write_text(json.dumps(record))

    train = Job("train", "d", "ours_unsup", 10, ("trainer.max_epochs=4",), tmp_path / "t")
    finish(train, "2026-01-01T00:00:00+00:00")
    assert train.is_done()
    longer = Job("train", "d", "ours_unsup", 10, ("trainer.max_epochs=8",), tmp_path / "t")
    assert not longer.is_done()
    evaluation = Job("eval", "d", "ours_unsup_so3", 10, ("seed=1",), tmp_path / "e",
                     checkpoint_of=train.run_dir)  # fmt: skip
    finish(evaluation, "2026-01-01T00:00:05+00:00")
    assert evaluation.is_done()
    # a new budget retrains the network: its evaluation is redone with it, though it is still
    # newer than the old training run while the plan is made
    longer_eval = Job("eval", "d", "ours_unsup_so3", 10, ("seed=1",), tmp_path / "e",
                      checkpoint_of=longer.run_dir)  # fmt: skip
    assert longer_eval.is_done()
    assert jobs_to_run([longer, longer_eval]) == [longer, longer_eval]
    assert jobs_to_run([train, evaluation]) == []
    finish(train, "2026-01-02T00:00:00+00:00")  # retrained after the evaluation
    assert not evaluation.is_done()
    assert jobs_to_run([train, evaluation]) == [evaluation]
    # the same command after an edit of conf/ (here: the recorded config had another budget)
    recorded = train.run_dir / ".hydra" / "config.yaml"
    config = recorded.read_text()
    recorded.write_text(config.replace("max_epochs: 4", "max_epochs: 5"))
    assert not train.is_done() and jobs_to_run([train]) == [train]
    recorded.write_text(config)
    assert train.is_done()
    (train.run_dir / "job.json").unlink()  # a training run without its record
    assert not train.is_done() and not evaluation.is_done()


def test_document_says_when_the_smoothness_term_never_started(tmp_path):
    from studies.jobs import Job
    from studies.reproduction_document import Writer

    job = Job("train", "d", "ours_unsup", 10, (), tmp_path / "run")
    log = job.run_dir / "csv" / "version_0"
    log.mkdir(parents=True)
    (log / "metrics.csv").write_text("epoch,train/smooth_weight_epoch\n0,0.0\n1,0.0\n")
    assert "never started" in Writer.smoothness_note(job)[0]
    (log / "metrics.csv").write_text("epoch,train/smooth_weight_epoch\n0,0.0\n1,0.1\n")
    assert Writer.smoothness_note(job) == [] and Writer.smoothness_note(None) == []


class _Rows:
    """Results stand-in: fixed rows by (dataset, row name), no jobs."""

    def __init__(self, rows: dict[tuple[str, str], Row]) -> None:
        self.rows, self.groups = rows, {"pilot_c": [], "sensitivity": []}

    def row(self, dataset: str, row: str) -> Row | None:
        return self.rows.get((dataset, row))

    def first(self, dataset: str, row: str) -> None:
        return None

    def seconds(self, dataset: str, row: str) -> None:
        return None


def test_document_says_when_heads_did_not_learn_and_the_grid_is_within_seed_noise(tmp_path):
    from studies.reproduction import sensitivity_row
    from studies.reproduction_document import Writer

    cfg = load_study("reproduce_small")

    def row(name: str, n: int = 1, std: float = float("nan"), **mean: float) -> Row:
        return Row("articulated", name, n, mean, {k: std for k in mean})

    def document(rot_err: float, cell_gap: float) -> str:
        rows = {("articulated", f"pilot_c_{n}"): row(f"pilot_c_{n}", RotErr_train=rot_err,
                                                       RotErr_test=rot_err + 1, TransErr_test=1.0)
                for n in cfg.pilot_c.nets}  # fmt: skip
        rows["articulated", "ours_unsup"] = row("ours_unsup", 3, 0.10, AP=0.22)
        for k, (a, t) in enumerate((a, t) for a in cfg.sensitivity.alpha
                                   for t in cfg.sensitivity.tau):
            name = sensitivity_row(a, t)
            rows["articulated", name] = row(name, AP=0.15 + cell_gap * k)
        writer = Writer(cfg, _Rows(rows), tmp_path / "doc.md", 3)
        writer.pilot_c()
        writer.sensitivity()
        return "\n".join(writer.lines)

    untrained = document(rot_err=70.0, cell_gap=0.002)
    assert "no head has fitted its training categories" in untrained
    assert "within the seed spread of `ours_unsup` in Table 2 (± 10.0)" in untrained
    learned = document(rot_err=5.0, cell_gap=0.2)
    assert "no head has fitted" not in learned and "cannot rank" not in learned


def test_tables_give_the_motion_flow_and_the_input_flow_their_own_epe3d_column():
    """A learned row's EPE3D is its motion flow's and its cold_EPE3D the input flow's; a
    classical baseline estimates no motion and its EPE3D is the flow it clusters; a learned
    run from before cold_EPE3D was recorded still renders, without an input-flow value."""
    cfg = load_study("reproduce_small")
    learned, older, baseline = cfg.table2.models[0], cfg.table2.models[1], cfg.baselines[0]

    def row(name: str, **epe: float) -> Row:
        mean = {"AP": 0.2, **epe}
        return Row("articulated", name, 1, mean, {k: float("nan") for k in mean})

    rows = {("articulated", learned): row(learned, EPE3D=0.2441, cold_EPE3D=0.0547),
            ("articulated", older): row(older, EPE3D=0.2166),
            ("articulated", baseline): row(baseline, EPE3D=0.0515)}
    lines = dataset_table(cfg, _Rows(rows), "articulated", [learned, older])

    def cells(line: str) -> list[str]:
        return [c.strip() for c in line.strip().strip("|").split("|")]

    header = cells(lines[0])
    motion, flow = header.index(MOTION_EPE_COLUMN), header.index(FLOW_EPE_COLUMN)
    by_row = {cells(line)[0]: cells(line) for line in lines[2:]}
    assert all(len(c) == len(header) for c in by_row.values())
    assert (by_row[learned][motion], by_row[learned][flow]) == ("0.2441", "0.0547")
    assert (by_row[older][motion], by_row[older][flow]) == ("0.2166", "-")
    assert (by_row[baseline][motion], by_row[baseline][flow]) == ("-", "0.0515")
    # the segmentation columns keep their percent
    assert by_row[baseline][header.index("AP")] == "20.0"
    # a row of no finished run fills every column
    empty = cells(metric_table([("none", None, None, "-", False)])[2])
    assert len(empty) == len(header) and empty[motion] == empty[flow] == "-"


def test_document_names_runs_tested_before_the_strategy_acted(tmp_path):
    """A run tested on a checkpoint from before the consensus is named, a later one is not."""
    from studies.jobs import Job
    from studies.reproduction_document import early_checkpoint_note, tested_epoch

    def trained(row: str, epoch: int) -> Job:
        job = Job("train", "d", row, 10, (), tmp_path / row)
        job.run_dir.mkdir(parents=True)
        record_run_config(job.kind, job.overrides, job.run_dir)
        (job.run_dir / "metrics.json").write_text(json.dumps({"AP": 0.2, "tested_epoch": epoch}))
        (job.run_dir / "job.json").write_text(json.dumps({"plan": job.command()}))
        return job

    early, late = trained("abl_point_inv", 0), trained("ours_unsup", 3)
    assert (tested_epoch(early), tested_epoch(late)) == (0, 3)
    note = " ".join(early_checkpoint_note([early, late], 2, "the consensus started"))
    assert "`abl_point_inv` seed 10 (epoch 0)" in note and "ours_unsup" not in note
    assert early_checkpoint_note([late], 2, "the consensus started") == []


def test_document_names_runs_their_time_cap_stopped_and_the_plan_can_drop_the_caps(tmp_path):
    """A run whose trainer.max_time ended it before max_epochs is named with its epochs; runs
    that do not record the flag (older ones) are left out; ``time_caps=False`` plans every
    training run without its cap and leaves the rest of its command alone."""
    from studies.jobs import Job
    from studies.reproduction_document import time_cap_note

    def trained(row: str, cap: str = "trainer.max_time=00:00:06:00", **metrics: float) -> Job:
        job = Job("train", "rooms", row, 10, (cap, "trainer.max_epochs=4"), tmp_path / row)
        log = job.run_dir / "csv" / "version_0"
        log.mkdir(parents=True)
        (log / "metrics.csv").write_text("epoch,train/loss_epoch\n0,1.0\n1,0.9\n")
        record_run_config(job.kind, job.overrides, job.run_dir)
        (job.run_dir / "metrics.json").write_text(json.dumps({"AP": 0.2, **metrics}))
        (job.run_dir / "job.json").write_text(json.dumps({"plan": job.command()}))
        return job

    capped = trained("ours_unsup", time_limit_reached=1.0)
    full, old = trained("ours_sup", time_limit_reached=0.0), trained("ogc_style")
    note = " ".join(time_cap_note([capped, full, old, capped]))
    assert "1 of 2 training runs: `rooms/ours_unsup` seed 10 (in epoch 2 of 4)" in note
    assert "ours_sup" not in note and "ogc_style" not in note and "time_caps=false" in note
    assert "no run reached its cap" in time_cap_note([full, old])[0]
    assert time_cap_note([old]) == []
    uncapped = trained("abl_global", cap="seed=10", time_limit_reached=0.0)
    assert "none (`time_caps=false`)" in time_cap_note([uncapped])[0]
    # deleting the cap is no cap (not composed here: the trainer config sets max_time null)
    assert not is_time_cap("~trainer.max_time") and is_time_cap("++trainer.max_time=00:01:00")
    forced = trained("abl_flow_current", cap="++trainer.max_time=00:00:06:00",
                     time_limit_reached=0.0)
    assert "no run reached its cap" in time_cap_note([forced])[0]

    cfg = load_study("reproduce_small")
    capped_plan = unique_jobs(Planner(cfg, tmp_path / "a").plan(GROUPS))
    free_plan = unique_jobs(Planner(cfg, tmp_path / "a", time_caps=False).plan(GROUPS))
    assert any("trainer.max_time" in o for j in capped_plan for o in j.overrides)
    assert len(capped_plan) == len(free_plan)
    for a, b in zip(capped_plan, free_plan, strict=True):
        assert not any(o.startswith("trainer.max_time=") for o in b.overrides)
        assert [o for o in a.overrides if not o.startswith("trainer.max_time=")] == list(
            b.overrides)


def test_read_columns_lets_each_csv_version_replace_the_older_from_its_first_epoch(tmp_path):
    from studies.plots import read_columns

    def version(n: int, epochs: range, ap: float) -> None:
        log = tmp_path / "csv" / f"version_{n}"
        log.mkdir(parents=True)
        (log / "metrics.csv").write_text("epoch,step,val/AP\n" + "".join(
            f"{e},{10 * e},\n{e},,{ap + e / 100:.2f}\n" for e in epochs))

    # an attempt that reached epoch 6, then a restart from scratch that reached epoch 2: the
    # restart's epochs only, none of the old attempt's 3-6
    version(0, range(7), 0.5)
    version(1, range(3), 0.2)
    assert read_columns(tmp_path, ["val/AP"])["val/AP"] == [(0, 0.2), (1, 0.21), (2, 0.22)]
    # resumed in epoch 2 (versions numbered, not sorted as text: 10 after 2): epochs 0-1 kept
    version(2, range(5), 0.3)
    version(10, range(2, 4), 0.9)
    series = read_columns(tmp_path, ["val/AP", "step"])
    assert series["val/AP"] == [(0, 0.3), (1, 0.31), (2, 0.92), (3, 0.93)]
    assert series["step"] == [(0, 0.0), (1, 10.0), (2, 20.0), (3, 30.0)]
    # a test-only start (train=false, or eval.py on the folder) logs at epoch 0: it replaces
    # nothing; a folder that is not one of the logger's numbered versions is not read
    log = tmp_path / "csv" / "version_11"
    log.mkdir()
    (log / "metrics.csv").write_text("epoch,step,test/AP,val/AP\n0,0,0.7,\n")
    backup = tmp_path / "csv" / "version_0_backup"
    backup.mkdir()
    (backup / "metrics.csv").write_text("epoch,val/AP\n0,0.99\n")
    series = read_columns(tmp_path, ["val/AP", "test/AP"])
    assert series["val/AP"] == [(0, 0.3), (1, 0.31), (2, 0.92), (3, 0.93)]
    assert series["test/AP"] == [(0, 0.7)]


@pytest.mark.slow
def test_a_killed_training_run_resumes_from_its_last_checkpoint(smoke, capsys):
    """A study killed after a training run's last checkpoint, before its test, goes on from
    that checkpoint; a folder left by a failed run, or by another plan or config, is cleared."""
    # the full model's first seed in Table 2 (run folders are <dataset>/<row>/seed<seed>)
    run_dir = sorted(smoke["out"].glob("articulated/ours_unsup/seed*"))[0]
    assert json.loads((run_dir / "job.json").read_text())["kind"] == "train"
    assert (run_dir / "checkpoints" / "last.ckpt").is_file()
    metrics = json.loads((run_dir / "metrics.json").read_text())
    rerun = [*smoke["argv"], "groups=[table2]"]

    def kill() -> None:  # what a killed study leaves: the checkpoints, no metrics or record
        (run_dir / "metrics.json").unlink()
        (run_dir / "job.json").unlink()

    def resumed() -> bool:
        assert reproduce(rerun) == 0
        said = "(resumed from its last checkpoint)" in capsys.readouterr().out
        assert json.loads((run_dir / "job.json").read_text())["resumed"] == said
        return said

    kill()
    assert resumed()
    record = json.loads((run_dir / "job.json").read_text())
    assert record["command"].endswith(f"ckpt_path=last hydra.run.dir={run_dir}")
    after = json.loads((run_dir / "metrics.json").read_text())
    assert {k: v for k, v in after.items() if k != "train_seconds"} == \
        {k: v for k, v in metrics.items() if k != "train_seconds"}
    # the first start's log is kept, and the resumed start trained nothing more: its one step
    # was done before the kill
    assert len(list(run_dir.glob("csv/version_*"))) == 2
    with (run_dir / "csv" / "version_1" / "metrics.csv").open() as handle:
        logged = list(csv.DictReader(handle))
    assert logged and not any(v for row in logged for k, v in row.items()
                              if k.startswith(("train/", "val/")))
    text = smoke["doc"].read_text()
    assert "1 resumed from the last checkpoint of a killed start" in text
    # the runs that are not a killed start of this job now are started afresh
    kill()
    (run_dir / "failed.txt").write_text("Traceback: a run that raised\n")
    assert not resumed() and len(list(run_dir.glob("csv/version_*"))) == 1
    assert not (run_dir / "failed.txt").exists()
    kill()
    recorded = run_dir / ".hydra" / "config.yaml"
    recorded.write_text(recorded.read_text().replace("seed: ", "seed: 9"))  # configs edited
    assert not resumed()
    kill()
    recorded = run_dir / ".hydra" / "overrides.yaml"
    recorded.write_text(recorded.read_text().replace("seed=", "seed=9"))  # another plan
    assert not resumed()


def test_the_reproduction_documents_runs_are_named_once_each_by_row_and_seed(tmp_path,
                                                                           monkeypatch):
    """The machine lines name runs as the document does (``dataset/row`` seed N): a job in two
    tables once, and a test of a trained run beside it by its folder."""
    from studies.jobs import Job
    from studies.reproduction_document import Results

    monkeypatch.setattr(Job, "is_done", lambda self: True)
    train = Job("train", "articulated", "ours_unsup", 0, (), tmp_path / "train_s0")
    test = Job("eval", "articulated", "ours_unsup", 0, (), tmp_path / "rotated_s0",
               checkpoint_of=train.run_dir)
    other = Job("train", "articulated", "ours_unsup", 1, (), tmp_path / "train_s1")
    results = Results({"table1": [train, other], "table2": [train], "pilot_a": [test]})
    assert results.named_dirs() == {
        "`articulated/ours_unsup` seed 0": train.run_dir,
        "`articulated/ours_unsup` seed 1": other.run_dir,
        "`articulated/ours_unsup` seed 0 (rotated_s0)": test.run_dir,
    }
