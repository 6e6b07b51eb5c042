"""Write the reproduction document from the study's finished runs.

Everything in it is read from the run directories (``metrics.json``, ``job.json``,
``pr_curve.json``, the CSV logs, ``.hydra/config.yaml``) or from the study config; the
paper's orderings are checked on the measured numbers (:func:`check_orderings`).
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from datetime import datetime, timezone
from pathlib import Path

import numpy as np
from hydra.utils import instantiate
from omegaconf import DictConfig, OmegaConf

from multibody.config import compose_run
from studies import plots
from studies.jobs import Job, is_time_cap, read_job_record
from studies.provenance import machine_lines
from studies.report import TABLE_KEYS, Row, Run, aggregate, format_cell, read_metrics
from studies.reproduction import sensitivity_row

Lookup = Callable[[str, str], Row | None]


# ------------------------------------------------------------------------------ measurements
class Results:
    """The finished runs of a planned study, looked up by (dataset, row)."""

    def __init__(self, groups: dict[str, list[Job]]) -> None:
        self.groups = groups
        self.jobs: dict[tuple[str, str], list[Job]] = {}
        for jobs in groups.values():
            for job in jobs:
                members = self.jobs.setdefault((job.dataset, job.row), [])
                if job not in members:
                    members.append(job)

    def runs(self, dataset: str, row: str) -> list[Job]:
        return [job for job in self.jobs.get((dataset, row), []) if job.is_done()]

    def row(self, dataset: str, row: str) -> Row | None:
        """Mean and spread over the finished seeds of a row (None if none finished)."""
        runs = [Run(j.run_dir, dataset, row, j.seed, read_metrics(j.run_dir / "metrics.json"))
                for j in self.runs(dataset, row)]
        return aggregate(runs)[0] if runs else None

    def seconds(self, dataset: str, row: str) -> float | None:
        """Mean wall seconds per finished run of a row (from ``job.json``), over the runs not
        resumed (whose seconds count from the resume only)."""
        records = [read_job_record(j.run_dir) for j in self.runs(dataset, row)]
        times = [r["seconds"] for r in records if "seconds" in r and not r.get("resumed")]
        return float(np.mean(times)) if times else None

    def first(self, dataset: str, row: str) -> Job | None:
        runs = self.runs(dataset, row)
        return runs[0] if runs else None

    def done_records(self) -> list[dict]:
        """``job.json`` of every finished run, once each."""
        return [read_job_record(d) for d in self.done_dirs()]

    def done_dirs(self) -> list[Path]:
        """The folder of every finished run, once each."""
        return sorted({j.run_dir for jobs in self.groups.values() for j in jobs if j.is_done()})

    def named_dirs(self) -> dict[str, Path]:
        """The folder of every finished run, once each, named as the document names runs
        (``dataset/row`` seed N), in the order of the study's groups."""
        named: dict[str, Path] = {}
        for job in (j for jobs in self.groups.values() for j in jobs if j.is_done()):
            if job.run_dir in named.values():
                continue
            name = f"`{job.dataset}/{job.row}` seed {job.seed}"
            # a second run of one row and seed (a test of a trained run) by its folder
            named[f"{name} ({job.run_dir.name})" if name in named else name] = job.run_dir
        return named

    def total_seconds(self) -> float:
        return sum(r.get("seconds", 0.0) for r in self.done_records())

    def resumed_runs(self) -> int:
        return sum(bool(r.get("resumed")) for r in self.done_records())

    def failed(self) -> list[Job]:
        return [j for jobs in self.groups.values() for j in jobs
                if (j.run_dir / "failed.txt").is_file() and not j.is_done()]


def value(row: Row | None, key: str) -> float | None:
    """Mean of ``key`` in a row, None when the row or the key is missing."""
    if row is None or key not in row.mean or math.isnan(row.mean[key]):
        return None
    return row.mean[key]


def seed_std(row: Row | None, key: str) -> float | None:
    """Std of ``key`` over a row's seeds, None when missing or undefined (a single seed)."""
    if row is None or math.isnan(row.std.get(key, math.nan)):
        return None
    return row.std[key]


def pct(x: float | None) -> str:
    return "-" if x is None else f"{100 * x:.1f}"


# ----------------------------------------------------------------------------- context

def job_config(job: Job) -> DictConfig:
    """The train.py config a job's overrides compose to."""
    return compose_run("train", [o for o in job.overrides if not o.startswith("ckpt_path=")],
                       job.run_dir)


def split_categories(cfg: DictConfig) -> dict[str, list[str]] | None:
    """Object categories per split of a generated articulated dataset (its
    ``categories.json`` beside ``meta.json``); None for data without one."""
    folder = Path(cfg.dataset.datamodule.root) / str(cfg.dataset.datamodule.get("subset", ""))
    if not (folder / "categories.json").is_file():
        return None
    meta = json.loads((folder / "meta.json").read_text())
    names = json.loads((folder / "categories.json").read_text())
    return {split: sorted({names[f"{int(i):06d}"] for i in ids}) for split, ids in meta.items()}


def data_summary(cfg: DictConfig, categories: dict[str, list[str]] | None) -> str:
    """Scenes / pairs per split, points per cloud and (generated articulated data, from
    :func:`split_categories`) the categories of each split of a run config's dataset."""
    datamodule = instantiate(cfg.dataset.datamodule)
    parts = []
    for split in ("train", "val", "test"):
        dataset = datamodule.dataset(split)
        scenes = len({key.scene for key in dataset.pairs})
        parts.append(f"{split} {scenes} scenes / {len(dataset)} pairs")
    summary = f"{', '.join(parts)}; {cfg.dataset.scale.num_points} points per cloud"
    if categories:
        summary += "; categories " + "; ".join(
            f"{split} ({len(names)}): {', '.join(names)}" for split, names in categories.items())
    return summary


def training_budget(job: Job) -> str:
    """The training-length overrides (``trainer.max_*``, ``trainer.limit_*``) of a train job,
    and which checkpoint it tests (``test_ckpt``)."""
    keys = ("trainer.max_", "trainer.limit_", "test_ckpt=")
    return " ".join(o for o in job.overrides if o.lstrip("+").startswith(keys)) or "-"


def run_config(job: Job) -> DictConfig | None:
    path = job.run_dir / ".hydra" / "config.yaml"
    return OmegaConf.load(path) if path.is_file() else None


def steps_trained(job: Job) -> int | None:
    """Optimiser steps a finished train.py run took, from its CSV: Lightning logs the
    epoch-end training row at the step count minus one."""
    rows = plots.read_columns(job.run_dir, ["step", "train/loss_epoch"])
    ends = {epoch for epoch, _ in rows["train/loss_epoch"]}
    steps = [v for epoch, v in rows["step"] if epoch in ends]
    return int(max(steps)) + 1 if steps else None


def epochs_trained(job: Job) -> int | None:
    """Epochs a finished train.py run went through (from its CSV log)."""
    epochs = [e for e, _ in plots.read_curves(job.run_dir)["train/loss_epoch"]]
    return max(epochs) + 1 if epochs else None


def tested_epoch(job: Job) -> int | None:
    """The last epoch whose training the checkpoint a finished train.py run was tested on
    includes (``tested_epoch`` of its metrics.json); None for a run that did not record it."""
    epoch = read_metrics(job.run_dir / "metrics.json").get("tested_epoch")
    return None if epoch is None else int(epoch)


def time_cap_note(jobs: Sequence[Job]) -> list[str]:
    """A header line naming the finished training runs whose wall-clock cap
    (``trainer.max_time``) ended them before their steps did (``time_limit_reached`` in their
    metrics.json), or saying that none of those that record it reached one."""
    reached = {}
    for job in jobs:
        if job.kind == "train" and job.is_done():
            flag = read_metrics(job.run_dir / "metrics.json").get("time_limit_reached")
            if flag is not None:
                reached[job] = bool(flag)
    if not reached:
        return []
    if not any(is_time_cap(o) for job in reached for o in job.overrides):
        return ["- Wall-clock caps: none (`time_caps=false`), every run trained its full "
                "`trainer.max_epochs`"]
    capped = [job for job, flag in reached.items() if flag]
    if not capped:
        return ["- Wall-clock caps (`trainer.max_time`): no run reached its cap, every run "
                "trained its full `trainer.max_epochs`"]
    names = []
    for job in capped:
        cfg, epochs = run_config(job), epochs_trained(job)
        of = "" if cfg is None else f" of {cfg.trainer.max_epochs}"
        names.append(f"`{job.dataset}/{job.row}` seed {job.seed} "
                     f"(in epoch {'-' if epochs is None else epochs}{of})")
    return [f"- **Stopped by their wall-clock cap** (`trainer.max_time`) before "
            f"`trainer.max_epochs`, {len(capped)} of {len(reached)} training runs: "
            f"{', '.join(names)}. They trained as far as their machine's speed allowed, so a "
            "slower machine gives them other numbers; `time_caps=false` trains every run its "
            "full epochs"]


def early_checkpoint_note(jobs: Sequence[Job], first_epoch: int, what: str) -> list[str]:
    """A sentence naming the finished training runs among ``jobs`` that were tested on a
    checkpoint from before ``first_epoch`` (when ``what`` starts to act), or nothing."""
    early = [(job, epoch) for job in jobs if job.kind == "train" and job.is_done()
             and (epoch := tested_epoch(job)) is not None and epoch < first_epoch]
    if not early:
        return []
    names = ", ".join(f"`{job.row}` seed {job.seed} (epoch {epoch})" for job, epoch in early)
    return [f"Tested on a checkpoint from before {what} (epoch {first_epoch}): {names}. "
            "Two such runs of one seed and one network differ only "
            "in what had not acted yet.", ""]


# ---------------------------------------------------------------------------- orderings
@dataclass(frozen=True)
class Check:
    """One of the paper's orderings, checked on the measured numbers."""

    claim: str
    holds: bool | None
    detail: str
    # measured, but the numbers cannot decide the claim (holds is None)
    inconclusive: bool = False

    def line(self) -> str:
        verdict = ("inconclusive" if self.inconclusive
                   else "not measured" if self.holds is None
                   else "holds" if self.holds else "does not hold")
        return f"- {self.claim}: **{verdict}** ({self.detail})"


def above(claim: str, a: tuple[str, float | None], b: tuple[str, float | None],
          margin: float = 0.0) -> Check:
    """``a`` exceeds ``b`` by more than ``margin`` (AP fractions, shown in percent)."""
    (name_a, x), (name_b, y) = a, b
    if x is None or y is None:
        return Check(claim, None, f"{name_a} {pct(x)} vs {name_b} {pct(y)}")
    extra = f", margin {100 * margin:.0f} points" if margin else ""
    return Check(claim, x > y + margin, f"measured {name_a} {pct(x)} vs {name_b} {pct(y)}{extra}")


def within_spread(check: Check, row: Row | None, other: float | None) -> Check:
    """``check`` with a note when ``other`` lies within one seed std of ``row``'s mean AP:
    a gap the row's own seeds already span."""
    mean, std = value(row, "AP"), seed_std(row, "AP")
    if mean is None or other is None or std is None:
        return check
    if abs(mean - other) > std:
        return check
    note = (f"; the gap is within {row.model}'s seed spread (± {pct(std)} over "
            f"{row.n_runs} seeds)")
    return replace(check, detail=check.detail + note)


def check_orderings(cfg: DictConfig, res: Results) -> list[Check]:
    """The paper's orderings: full model above every ablation and above the OGC-style
    baseline; learned models far above the classical baselines on articulated data; the
    equivariant backbone loses far less AP under rotation than the non-equivariant one."""
    d1, d2 = cfg.table1.dataset, cfg.table2.dataset
    full_row = res.row(d1, "ours_unsup")
    full = ("ours_unsup", value(full_row, "AP"))
    ablations = {r.model: value(res.row(d1, r.model), "AP") for r in cfg.table1.rows
                 if r.model != "ours_unsup"}
    checks = [within_spread(above(f"full model above ablation `{m}` (Table 1)", full, (m, ap)),
                            full_row, ap)
              for m, ap in ablations.items()]
    checks.append(above("full model above the OGC-style baseline (Table 2)",
                        ("ours_unsup", value(res.row(d2, "ours_unsup"), "AP")),
                        ("ogc_style", value(res.row(d2, "ogc_style"), "AP"))))
    classical = [(b, value(res.row(d2, b), "AP")) for b in cfg.baselines]
    measured = [(b, x) for b, x in classical if x is not None]
    best = max(measured, key=lambda bx: bx[1]) if measured else ("best baseline", None)
    margin = float(cfg.orderings.far_margin_ap)
    checks += [above(f"`{m}` far above every classical baseline (Table 2)",
                     (m, value(res.row(d2, m), "AP")), best, margin)
               for m in cfg.table2.models]
    checks += rotation_checks(cfg, res)
    return checks


def upright_ap(cfg: DictConfig, res: Results, net: str) -> float | None:
    """AP of pilot (a)'s ``net`` on all frames, not rotated (fraction)."""
    return value(res.row(cfg.pilot_a.dataset, f"pilot_a_{net}_all"), "AP")


def rotation_drop(cfg: DictConfig, res: Results, net: str) -> float | None:
    """AP lost from all frames to randomly rotated all frames (pilot a), as a fraction."""
    g = cfg.pilot_a
    upright = upright_ap(cfg, res, net)
    rotated = value(res.row(g.dataset, f"pilot_a_{net}_{g.test_rotation}"), "AP")
    return None if upright is None or rotated is None else upright - rotated


def rotation_checks(cfg: DictConfig, res: Results) -> list[Check]:
    """Each equivariant backbone of pilot (a) against the non-equivariant ``pointconv``;
    inconclusive when either net's upright AP is below ``orderings.min_upright_ap`` (a model
    that segments nothing upright has nothing to lose under rotation)."""
    ratio, floor = float(cfg.orderings.far_ratio), float(cfg.orderings.min_upright_ap)
    base = rotation_drop(cfg, res, "pointconv")
    checks = []
    for net in (n for n in cfg.pilot_a.nets if n != "pointconv"):
        drop = rotation_drop(cfg, res, net)
        claim = (f"`{net}` loses far less AP under random rotation than `pointconv` "
                 f"(pilot a; at most {ratio:g} x its loss)")
        detail = f"measured AP loss {pct(drop)} vs {pct(base)} points"
        if drop is None or base is None:
            checks.append(Check(claim, None, detail))
            continue
        upright = min(upright_ap(cfg, res, "pointconv"), upright_ap(cfg, res, net))
        if upright < floor:
            checks.append(Check(claim, None, f"{detail}; upright AP {pct(upright)} is below "
                                f"{pct(floor)}", inconclusive=True))  # fmt: skip
            continue
        checks.append(Check(claim, drop <= ratio * max(base, 0.0), detail))
    return checks


# ------------------------------------------------------------------------------ tables
#: the segmentation columns of the tables (percent), then the two EPE3D columns
SEGMENTATION_KEYS = tuple(k for k in TABLE_KEYS if k != "EPE3D")
#: the header of the method's motion flow EPE3D (a learned row's ``EPE3D``: the motion
#: estimator's flow from its segments) and of the input flow's (the cold-start flow that a
#: learned row starts from, ``cold_EPE3D``, and that a classical baseline clusters, its
#: ``EPE3D``)
MOTION_EPE_COLUMN = "EPE3D"
FLOW_EPE_COLUMN = "flow EPE3D"


def epe_cells(row: Row, classical: bool) -> list[str]:
    """The motion flow's and the input flow's EPE3D cells of a row: a classical baseline
    estimates no motion, and its metrics.json's ``EPE3D`` is the flow it clustered; a learned
    run from before ``cold_EPE3D`` was recorded has ``-`` for the input flow."""
    if classical:
        return ["-", format_cell(row, "EPE3D")]
    return [format_cell(row, "EPE3D"), format_cell(row, "cold_EPE3D")]


def metric_table(rows: Sequence[tuple[str, Row | None, float | None, str, bool]]
                 ) -> list[str]:
    """``| label | runs | AP ... RI | EPE3D | flow EPE3D | paper AP | s/run |`` from (label,
    row, seconds, paper AP text, classical baseline) tuples (:func:`epe_cells`)."""
    columns = [*SEGMENTATION_KEYS, MOTION_EPE_COLUMN, FLOW_EPE_COLUMN]
    head = ["| row | runs | " + " | ".join(columns) + " | paper AP | s / run |",
            "|---|---:|" + "---:|" * (len(columns) + 2)]
    lines = []
    for label, row, seconds, paper, classical in rows:
        cells = (["-"] * len(columns) if row is None else
                 [*(format_cell(row, k) for k in SEGMENTATION_KEYS), *epe_cells(row, classical)])
        runs = 0 if row is None else row.n_runs
        secs = "-" if seconds is None else f"{seconds:.0f}"
        lines.append(f"| {label} | {runs} | " + " | ".join(cells) + f" | {paper} | {secs} |")
    return head + lines


def paper_ap(cfg: DictConfig, dataset: str, model: str) -> str:
    x = OmegaConf.select(cfg, f"paper.ap.{dataset}.{model}")
    return "-" if x is None else f"{x:.1f}"


def commands(jobs: Sequence[Job]) -> list[str]:
    """The exact command of every run of a group, in a collapsed block."""
    lines = ["<details><summary>exact commands</summary>", "", "```bash"]
    for job in dict.fromkeys(jobs):
        lines.append(read_job_record(job.run_dir).get("command") or job.command())
    return [*lines, "```", "", "</details>", ""]


def dataset_table(cfg: DictConfig, res: Results, dataset: str, models: Sequence[str]
                  ) -> list[str]:
    """The learned ``models`` and the classical baselines on ``dataset``."""
    rows = [(m, res.row(dataset, m), res.seconds(dataset, m), paper_ap(cfg, dataset, m),
             m in cfg.baselines) for m in [*models, *cfg.baselines]]
    return metric_table(rows)


class Writer:
    """Builds the markdown document section by section; figures go to ``figures``."""

    def __init__(self, cfg: DictConfig, res: Results, doc: Path, seeds: int) -> None:
        self.cfg, self.res, self.doc, self.seeds = cfg, res, Path(doc), seeds
        self.figures = self.doc.parent / self.doc.stem
        self.lines: list[str] = []
        self.summaries: dict[str, str] = {}
        self.categories: dict[str, dict[str, list[str]] | None] = {}

    def add(self, *lines: str) -> None:
        self.lines.extend(lines)

    def image(self, path: Path, alt: str) -> None:
        self.add(f"![{alt}]({path.relative_to(self.doc.parent).as_posix()})", "")

    def budgets(self) -> str:
        """Each distinct training budget and where it applies (datasets; pilot a apart)."""
        where: dict[str, list[str]] = {}
        for (dataset, row), jobs in self.res.jobs.items():
            for job in (j for j in jobs if j.kind == "train"):
                label = "pilot (a)" if row.startswith("pilot_a_") else dataset
                labels = where.setdefault(training_budget(job), [])
                if label not in labels:
                    labels.append(label)
        return "; ".join(f"{', '.join(labels)}: `{budget}`" for budget, labels in where.items()
                         ) or "-"

    def data_line(self, dataset: str) -> None:
        if dataset not in self.summaries:
            jobs = [j for (d, _), js in self.res.jobs.items() if d == dataset for j in js
                    if j.is_done()]
            # a run on the dataset's own pairs, not pilot (a)'s first-frame subset (its
            # training runs; their tests are on all pairs)
            subset = {j.run_dir for j in self.res.groups.get("pilot_a", []) if j.kind == "train"}
            jobs.sort(key=lambda j: j.run_dir in subset)
            cfg = job_config(jobs[0]) if jobs else None
            self.categories[dataset] = None if cfg is None else split_categories(cfg)
            self.summaries[dataset] = ("not run" if cfg is None
                                       else data_summary(cfg, self.categories[dataset]))
        self.add(f"Data (`dataset={dataset}`): {self.summaries[dataset]}.", "")

    def pr_figure(self, dataset: str, models: Sequence[str]) -> None:
        curves = {}
        for model in [*models, *self.cfg.baselines]:
            job = self.res.first(dataset, model)
            curve = plots.read_pr_curve(job.run_dir) if job else None
            if curve:
                curves[model] = curve
        if curves:
            path = plots.plot_pr_curves(curves, self.figures / f"pr_{dataset}.png",
                                        f"{dataset}: test precision-recall (first seed)")
            self.image(path, f"precision-recall curves on {dataset}")

    # ------------------------------------------------------------------------ sections
    def header(self, size: str, command: str) -> None:
        self.add(
            "# Reproduction study", "",
            f"Generated by `{command}` (size `{size}`) on "
            f"{datetime.now(timezone.utc):%Y-%m-%d %H:%M} UTC. Do not edit by hand: rerun "
            "the command (finished runs are kept, so it only redoes what is missing). The "
            "measurements behind the defaults (tuning runs, probes, the README's demo) are "
            "kept by hand in [findings.md](findings.md); the 300-scene comparison of the full "
            "model, the no-consensus ablation and DBSCAN is generated into "
            "[results_300.md](results_300.md) by `python -m studies articulated300`.", "",
            *machine_lines(self.res.named_dirs()),
            f"- Wall time of all runs: {self.res.total_seconds() / 60:.1f} min"
            + (f" ({resumed} resumed from the last checkpoint of a killed start, counted from "
               "the resume and left out of the s/run columns)"
               if (resumed := self.res.resumed_runs()) else ""),
            f"- Seeds: {self.seeds} per Table 2 learned row, {self.cfg.other_seeds} per other "
            f"learned row, starting at {self.cfg.seed}; mean ± sample std over seeds",
            f"- Training budget (and tested checkpoint) per run: {self.budgets()}",
            *time_cap_note([j for jobs in self.res.groups.values() for j in jobs]),
            "- AP, PQ, F1, Pre, Rec, mIoU, RI in percent, EPE3D in scene units: "
            f"`{MOTION_EPE_COLUMN}` is the motion flow a learned row estimates from its "
            f"segments (none for a classical baseline), `{FLOW_EPE_COLUMN}` the input "
            "cold-start flow's (a learned row's `cold_EPE3D`; the flow a classical baseline "
            "clusters), both on the dataset config's `test_motion_pairs` where it lists them "
            "(all 12 ordered pairs on the articulated data). The paper reports EPE3D x "
            "100, so 0.0547 here is 5.47 there", "")
        failed = self.res.failed()
        if failed:
            self.add("**Failed runs** (see their `failed.txt`): "
                     + ", ".join(f"`{j.run_dir}`" for j in failed), "")

    def table2(self) -> None:
        g = self.cfg.table2
        self.add("## Table 2 analogue: articulated objects", "")
        self.data_line(g.dataset)
        self.add(*dataset_table(self.cfg, self.res, g.dataset, g.models), "",
                 "The paper's AP of `ogc_style` is OGC's own (Table 2); ours is the OGC-style "
                 "recipe (non-equivariant backbone, fixed cold-start flow, no consensus: "
                 "`model=abl_no_se3`, Table 1's first row).", "")
        self.pr_figure(g.dataset, g.models)
        runs = {m: job.run_dir for m in g.models if (job := self.res.first(g.dataset, m))}
        if runs:
            path = plots.plot_training_curves(runs, self.figures / "training_curves.png")
            self.image(path, "training curves")
        self.renders()
        self.add(*commands(self.res.groups["table2"]))

    def renders(self) -> None:
        job = self.res.first(self.cfg.table2.dataset, "ours_unsup")
        if job is None or int(self.cfg.renders.scenes) < 1:
            return
        pngs = plots.render_scenes(job.run_dir, self.figures / "renders",
                                   int(self.cfg.renders.scenes), int(self.cfg.renders.dpi))
        self.add("Segmentation renders of the first test scenes by `ours_unsup` (first seed): "
                 "frames 1 and 2 by predicted part with motion arrows, and by ground truth.", "")
        for png in pngs:
            self.image(png, png.stem)

    def table1(self) -> None:
        g = self.cfg.table1
        self.add("## Table 1 analogue: ablations", "")
        self.data_line(g.dataset)
        rows = [(f"{r.label} (`{r.model}`)", self.res.row(g.dataset, r.model),
                 self.res.seconds(g.dataset, r.model),
                 f"{self.cfg.paper.table1_ap[r.model]:.1f}", False) for r in g.rows]
        self.add(*metric_table(rows), "", *self.consensus_note(), *commands(
            self.res.groups["table1"]))

    def full_model_config(self) -> DictConfig | None:
        """The composed config of the full model's first Table 1 run (None before it ran)."""
        job = self.res.first(self.cfg.table1.dataset, "ours_unsup")
        return run_config(job) if job else None

    def consensus_note(self) -> list[str]:
        """Whether the budget let the consensus act (it starts after its warm-up epochs)."""
        job = self.res.first(self.cfg.table1.dataset, "ours_unsup")
        cfg = self.full_model_config()
        epochs = epochs_trained(job) if job else None
        if cfg is None or epochs is None:
            return []
        warmup = int(cfg.callbacks.consensus_reweighting.warmup_epochs)
        start = int(cfg.callbacks.online_flow_update.start_epoch)
        return [f"The full model trained {epochs} epoch(s); the online flow update starts at "
                f"epoch {start} and the consensus after {warmup} warm-up epoch(s), so "
                f"consensus acted in {max(0, epochs - warmup)} epoch(s) of this budget.", "",
                *early_checkpoint_note(self.res.groups["table1"], warmup, "the consensus started")]

    def table34(self) -> None:
        g = self.cfg.table34
        self.add("## Tables 3 / 4 analogues: rooms, single-view rooms, traffic", "")
        for dataset in g.datasets:
            self.add(f"### {dataset}", "")
            self.data_line(dataset)
            self.add(*dataset_table(self.cfg, self.res, dataset, g.models), "")
            self.pr_figure(dataset, g.models)
        self.add(*commands(self.res.groups["table34"]))

    def pilot_a(self) -> None:
        g = self.cfg.pilot_a
        rot = g.test_rotation
        self.add(
            "## Pilot study (a): generalisation of the segmentation head", "",
            f"`model={g.model}` (supervised: the comparison isolates the backbone's invariance "
            f"from the unsupervised objective) trained on the pairs {list(g.train_pairs)} only "
            "(frame 0 as the first frame: our generated objects have no canonical pose, every "
            "frame is seen by its own upright camera, so 'first frames' is the subset, not a "
            "pose), then tested on those pairs, on all test pairs, and on all test pairs "
            f"with a random `{rot}` rotation of each pair "
            "(`dataset.datamodule.eval_augmentation`).", "")
        self.data_line(g.dataset)
        self.add(f"| net | AP first frames | AP all frames | AP all, {rot} | AP lost | "
                 f"Pre / Rec all | Pre / Rec {rot} |", "|---|---:|---:|---:|---:|---:|---:|")
        for net in g.nets:
            first = self.res.row(g.dataset, f"pilot_a_{net}")
            upright = self.res.row(g.dataset, f"pilot_a_{net}_all")
            rotated = self.res.row(g.dataset, f"pilot_a_{net}_{rot}")
            drop = rotation_drop(self.cfg, self.res, net)
            pr = [f"{pct(value(r, 'Pre'))} / {pct(value(r, 'Rec'))}" for r in (upright, rotated)]
            self.add(f"| `{net}` | {pct(value(first, 'AP'))} | {pct(value(upright, 'AP'))} | "
                     f"{pct(value(rotated, 'AP'))} | {pct(drop)} | {pr[0]} | {pr[1]} |")
        self.add("", *commands(self.res.groups["pilot_a"]))

    def pilot_c(self) -> None:
        g = self.cfg.pilot_c
        self.add(
            "## Pilot study (c): generalisation of the motion head", "",
            f"The motion head alone on ground-truth masks, targets the Kabsch motions of the "
            f"ground-truth flow, {g.steps} steps of batch {g.batch_size} (lr {g.lr}; backbone "
            f"{'trained too' if g.train_backbone else 'frozen at its seeded initialisation'}) "
            "on the train categories; mean angular error over parts on the train split (seen "
            "categories) and on the test split (unseen categories). Paper: the equivariant "
            "head's error grows by less than 2 degrees, the non-equivariant one's from 5.69 "
            "to 20.77 degrees.", "",
            "| net | RotErr seen (deg) | RotErr unseen (deg) | increase | TransErr unseen |",
            "|---|---:|---:|---:|---:|")
        for net in g.nets:
            row = self.res.row(g.dataset, f"pilot_c_{net}")
            seen, unseen = value(row, "RotErr_train"), value(row, "RotErr_test")
            inc = None if seen is None or unseen is None else unseen - seen
            cells = ["-" if x is None else f"{x:.2f}"
                     for x in (seen, unseen, inc, value(row, "TransErr_test"))]
            self.add(f"| `{net}` | " + " | ".join(cells) + " |")
        seen = [value(self.res.row(g.dataset, f"pilot_c_{n}"), "RotErr_train") for n in g.nets]
        worst = max(max(v) for v in self.cfg.paper.pilot_c_rot_err.values())
        if seen and all(x is not None and x > worst for x in seen):
            self.add("", f"Every head's error on the seen categories ({min(seen):.1f} to "
                     f"{max(seen):.1f} degrees) is above the paper's worst figure ({worst:g}): "
                     "in this budget no head has fitted its training categories, so the "
                     "increase compares heads that have not learned the motions.")
        self.add("", *commands(self.res.groups["pilot_c"]))

    def sensitivity(self) -> None:
        g = self.cfg.sensitivity
        values = np.full((len(g.alpha), len(g.tau)), np.nan)
        for i, alpha in enumerate(g.alpha):
            for j, tau in enumerate(g.tau):
                ap = value(self.res.row(g.dataset, sensitivity_row(alpha, tau)), "AP")
                values[i, j] = np.nan if ap is None else ap
        self.add("## Sensitivity to alpha and tau", "",
                 f"`model={g.model}` on `{g.dataset}`, test AP (%) of each grid cell "
                 f"({self.cfg.other_seeds} seed(s) each).", "")
        path = plots.plot_heatmap(values, list(g.alpha), list(g.tau),
                                  self.figures / "alpha_tau.png")
        self.image(path, "alpha x tau heat-map of test AP")
        self.add("| alpha / tau | " + " | ".join(str(t) for t in g.tau) + " |",
                 "|---|" + "---:|" * len(g.tau))
        for alpha, row in zip(g.alpha, values, strict=True):
            cells = [pct(None if np.isnan(x) else float(x)) for x in row]
            self.add(f"| {alpha} | " + " | ".join(cells) + " |")
        std = seed_std(self.res.row(self.cfg.table2.dataset, g.model), "AP")
        if std is not None and np.isfinite(values).sum() >= 2:
            spread = float(np.nanmax(values) - np.nanmin(values))
            if spread <= std:
                self.add("", f"The grid spans {pct(spread)} AP points, within the seed spread "
                         f"of `{g.model}` in Table 2 (± {pct(std)}): this budget cannot rank "
                         "the cells.")
        self.add("")
        cfg = self.full_model_config()
        if cfg is not None:
            self.add(*early_checkpoint_note(
                self.res.groups["sensitivity"],
                int(cfg.callbacks.online_flow_update.start_epoch),
                "the online flow update (alpha) and the consensus (tau) started"))
        self.add(*commands(self.res.groups["sensitivity"]))

    def complexity(self) -> None:
        paper = self.cfg.paper
        g = self.cfg.complexity
        self.add("## Complexity", "",
                 f"`benchmarks/complexity.py`: one forward of one {g.points}-point frame pair "
                 f"(radius {g.radius}, {g.slots} slots). Paper: {paper.params / 1e6:.2f}M "
                 f"parameters, {paper.gflops} GFLOPs.", "",
                 "| net | params | GFLOPs | backbone GFLOPs | within the paper's budget |",
                 "|---|---:|---:|---:|---|")
        for job in self.res.groups["complexity"]:
            if not job.is_done():
                continue
            m = read_metrics(job.run_dir / "metrics.json")
            ok = m["params"] <= paper.params and m["gflops"] <= paper.gflops
            self.add(f"| `{job.row}` | {m['params'] / 1e6:.3f}M | {m['gflops']:.3f} | "
                     f"{m['backbone_gflops']:.3f} | {'yes' if ok else 'no'} |")
        self.add("", *commands(self.res.groups["complexity"]))

    def differences(self, checks: Sequence[Check]) -> None:
        """The orderings, then what differs from the paper's setting, from the configs."""
        self.add("## Where our numbers differ from the paper's and why", "",
                 "The paper's orderings, checked on the numbers above:", "",
                 *(c.line() for c in checks), "")
        job = self.res.first(self.cfg.table2.dataset, "ours_unsup")
        epochs = epochs_trained(job) if job else None
        baseline = self.res.row(self.cfg.table2.dataset, self.cfg.baselines[0])
        flow_epe = value(baseline, "EPE3D")
        categories = self.categories.get(self.cfg.table2.dataset)
        train_categories = len(categories["train"]) if categories else "-"
        self.add(
            "What differs from the paper's setting:", "",
            "- Data: generated objects, rooms and street scans in the published layouts, "
            "with a simulated imperfect cold-start flow (EPE3D "
            f"{'-' if flow_epe is None else f'{flow_epe:.4f}'} on the articulated test split) "
            "instead of FlowStep3D's on SAPIEN / OGC-DR / KITTI-SF; object categories, part "
            "counts and point sampling differ.",
            *self.classical_note(),
            f"- Scale: {self.summaries.get(self.cfg.table2.dataset, 'see the tables')} "
            "on the articulated data, against the paper's full SAPIEN split.",
            f"- Budget: the full model trained {epochs if epochs is not None else '-'} "
            "epoch(s) per run here (`" + (training_budget(job) if job else "-") + "`), the paper "
            "40 epochs of batch 8; short runs favour whatever learns fastest, and the online "
            "flow update and the consensus act only in the later epochs.",
            "- Categories: the articulated splits hold disjoint object categories "
            f"({train_categories} for training), as SAPIEN's; with the same network, trained "
            "16 epochs on the demo's data, the supervised model reaches about 48 AP on the "
            "unseen test categories against 98 on its training split (findings.md), which "
            "bounds every learned row here.",
            *self.table34_note(job),
            *self.smoothness_note(job),
            f"- Seeds: {self.seeds} per main row and {self.cfg.other_seeds} per other row; an "
            "ordering within one seed's spread is not evidence either way.", "")
        not_holding = [c for c in checks if c.holds is False]
        if not_holding:
            self.add(f"{len(not_holding)} of {len(checks)} orderings do not hold at this "
                     "size; the list above gives the measured numbers of each.", "")

    def table34_note(self, articulated: Job | None) -> list[str]:
        """A bullet with the training steps of Tables 3 / 4's full model and how many of
        those datasets a (training-free) classical baseline leads."""
        model = "ours_unsup"
        steps, behind, compared = [], 0, 0
        for dataset in self.cfg.table34.datasets:
            job = self.res.first(dataset, model)
            ours = value(self.res.row(dataset, model), "AP")
            best = [x for b in self.cfg.baselines
                    if (x := value(self.res.row(dataset, b), "AP")) is not None]
            if job is None or ours is None or not best:
                continue
            n = steps_trained(job)
            steps.append(f"{'-' if n is None else n} ({dataset})")
            compared += 1
            behind += max(best) > ours
        if not compared:
            return []
        reference = steps_trained(articulated) if articulated else None
        return [f"- Tables 3 / 4: `{model}` trained {', '.join(steps)} optimiser steps "
                f"(articulated: {'-' if reference is None else reference}); a classical "
                f"baseline, which needs no training, leads it on {behind} of {compared} "
                "of these datasets at this size."]

    def classical_note(self) -> list[str]:
        """A bullet comparing the classical baselines' AP with the paper's on the Table 2
        data: they cluster the cold-start flow, so they say how easy that flow is here."""
        dataset = self.cfg.table2.dataset
        pairs = []
        for name in self.cfg.baselines:
            ours = value(self.res.row(dataset, name), "AP")
            paper = OmegaConf.select(self.cfg, f"paper.ap.{dataset}.{name}")
            if ours is not None and paper is not None:
                pairs.append((name, 100 * ours, float(paper)))
        if not pairs:
            return []
        listed = ", ".join(f"{n} {o:.1f} (paper {p:.1f})" for n, o, p in pairs)
        higher = sum(o > p for _, o, p in pairs)
        verdict = ("our simulated flow is easier to cluster than FlowStep3D's on SAPIEN, and "
                   "\"far above the classical baselines\" a higher bar than in the paper's "
                   "Table 2" if 2 * higher > len(pairs) else
                   "the bar is no higher than in the paper's Table 2")
        return [f"- Classical baselines on {dataset}: {listed}. They cluster the cold-start "
                f"flow; {higher} of {len(pairs)} score above the paper's, so {verdict}."]

    @staticmethod
    def smoothness_note(job: Job | None) -> list[str]:
        """A bullet when the full model's smoothness term never switched on (its start,
        ``model.loss.smooth_start_samples``, lies beyond the run's training samples)."""
        if job is None:
            return []
        weights = plots.read_columns(job.run_dir, ["train/smooth_weight_epoch"])
        logged = [w for _, w in weights["train/smooth_weight_epoch"]]
        if not logged or max(logged) > 0:
            return []
        return ["- Objective: the full model's smoothness term starts after a fixed number of "
                "training samples (`model.loss.smooth_start_samples`, OGC's start) and never "
                "started within this budget, so these runs trained on the dynamic loss alone."]

    def text(self) -> str:
        return "\n".join(self.lines).rstrip() + "\n"


def write_document(cfg: DictConfig, groups: dict[str, list[Job]], command: str) -> Path:
    """Write the config's ``doc`` (and its figures under ``<doc dir>/<doc stem>/``) from the
    finished runs of the planned ``groups``; sections of groups not planned are left out."""
    res = Results(groups)
    doc = Path(cfg.doc)
    writer = Writer(cfg, res, doc, int(cfg.seeds))
    writer.header(str(cfg.size), command)
    for group in groups:
        getattr(writer, group)()
    if {"table1", "table2", "pilot_a"} & set(groups):
        writer.differences(check_orderings(cfg, res))
    doc.parent.mkdir(parents=True, exist_ok=True)
    doc.write_text(writer.text())
    return doc
