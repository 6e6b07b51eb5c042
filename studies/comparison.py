"""The 300-scene comparison that the unsupervised training is accepted on (``conf/study/
articulated300*.yaml`` -> ``docs/results_300*.md``): per seed every row (the full model, the
no-consensus ablation) trained, the configured number side by side at one thread each,
DBSCAN on the same cold-start flow once, and a document of the measured numbers with their
commands and the paired statistics of the rows.

The config names the data (and the generator options that make it), the rows, the seeds,
where the runs go (``out``) and the document (``doc``); a variant config names only what it
changes over the one in its Hydra defaults list (e.g. ``articulated300_outliers25.yaml``: 25 %
gross outliers in the cold-start flow). A config with ``retest`` overrides tests each finished
run's selected checkpoint a second time with them (``eval.py``, into ``<run>/<retest_dir>``;
e.g. ``articulated300_ensemble.yaml``, the test-time rotation ensemble), and the targets read
that test. A variant may drop a row (``rows: {abl: null}``); a study of one row has the first
target only. The document lists the finished runs only and names the missing ones.
"""

from __future__ import annotations

import json
import os
import shlex
import subprocess
import sys
from collections.abc import Sequence
from datetime import datetime, timezone
from pathlib import Path

import numpy as np
from omegaconf import DictConfig, OmegaConf
from scipy import stats

from multibody.config import PROJECT_ROOT
from multibody.data.flow_preds import scene_flow_path
from multibody.data.generate import dotted, parse_options
from studies.jobs import Job, drop_time_caps, read_job_record
from studies.plots import read_columns
from studies.provenance import machine_lines
from studies.report import Run, read_run

SCORES = ("AP", "PQ", "F1", "Pre", "Rec", "mIoU", "RI")
#: the run key of a training run and of its retest: (row, seed)
RunKey = tuple[str, int]


def generator_options(cfg: DictConfig) -> list[str]:
    """The study's generator options, ``KEY=VALUE`` as the generator CLI takes them."""
    return list(cfg.data.get("options") or [])


def generated_data_overrides(cfg: DictConfig, root: Path) -> list[str]:
    """What makes a command read the study's data, and generate the same if it is missing."""
    return [f"dataset.datamodule.root={root}",
            f"dataset.datamodule.generate.scenes={cfg.data.scenes}",
            *(f"++dataset.datamodule.generate.{key}={value}"
              for key, value in dotted(parse_options(generator_options(cfg))).items())]


def exported_flow(cfg: DictConfig) -> DictConfig | None:
    """The study's ``data.flow`` (a flow source fitted once on the data, whose
    ``flow_preds/<method>`` every run reads in place of the generated flow), or None."""
    flow = cfg.data.get("flow")
    if flow is None:
        return None
    if not flow.get("method") or flow.method == "flowstep3d":
        raise ValueError(f"data.flow.method must name a flow_preds folder other than the "
                         f"generated flow's (flowstep3d), got {flow.get('method')!r}")
    return OmegaConf.merge({"export": []}, flow)


def flow_exported(cfg: DictConfig, root: Path) -> bool:
    """Whether every scene of the study's data has its file of the exported flow."""
    folder = root / "mbs-sapien"
    scenes = [i for ids in json.loads((folder / "meta.json").read_text()).values() for i in ids]
    method = exported_flow(cfg).method
    return all(scene_flow_path(folder, method, f"{i:06d}").is_file() for i in scenes)


def data_overrides(cfg: DictConfig, root: Path) -> list[str]:
    """What makes a run read the study's data and cold-start flow."""
    flow = exported_flow(cfg)
    return [*generated_data_overrides(cfg, root),
            *([f"flow_source.method={flow.method}"] if flow else [])]


def export_commands(cfg: DictConfig, root: Path, out: Path) -> list[list[str]]:
    """``scripts/export_flow.py`` over ``side_by_side`` shards of the scenes, one thread each,
    when the config has ``data.flow``; each shard skips the scenes already written."""
    flow = exported_flow(cfg)
    if not flow:
        return []
    shards = cfg.side_by_side
    return [["scripts/export_flow.py", *generated_data_overrides(cfg, root),
             f"method={flow.method}", *flow.export, "extras.num_threads=1",
             f"shard={shard}", f"num_shards={shards}",
             f"hydra.run.dir={out / f'export_flow_shard{shard}'}"] for shard in range(shards)]


def generate_command(cfg: DictConfig, root: Path) -> list[str]:
    return ["-m", "multibody.data.generate", cfg.data.kind, "--out", str(root),
            "--scenes", str(cfg.data.scenes), "--seed", str(cfg.data.seed),
            *generator_options(cfg)]


#: written beside the data's meta.json when the study generates it: the generator call
GENERATED_BY = "scale_study_generator.json"


def generator_record(cfg: DictConfig) -> dict:
    """The generator call of the study's data, options parsed (``=.25`` is ``=0.25``)."""
    return {"kind": cfg.data.kind, "scenes": cfg.data.scenes, "seed": cfg.data.seed,
            "options": parse_options(generator_options(cfg))}


def check_data(root: Path, cfg: DictConfig) -> bool:
    """The data at ``root`` must be the configured number of scenes, which the document states,
    and of the configured generator call where the study generated it (a study of 25 %
    outliers must not read the 5 % data). Data made elsewhere has no record: it is read when
    the study asks for the generator's defaults (the document says it is unchecked), refused
    when it asks for options. Returns whether the generator call is known."""
    meta = root / "mbs-sapien" / "meta.json"
    found = sum(len(ids) for ids in json.loads(meta.read_text()).values())
    if found != cfg.data.scenes:
        raise ValueError(f"{meta}: {found} scenes, the study's config asks for "
                         f"{cfg.data.scenes}; generate them into another data.root")
    record = meta.parent / GENERATED_BY
    if not record.is_file():
        if generator_options(cfg):
            raise ValueError(f"{meta.parent}: no {GENERATED_BY}, so not known to be of the "
                             f"generator options {generator_options(cfg)} that the study asks "
                             "for; point data.root at an empty folder to generate it")
        return False
    made, wanted = json.loads(record.read_text()), generator_record(cfg)
    if made != wanted:
        raise ValueError(f"{record}: the data was generated by {made}, the study's config asks "
                         f"for {wanted}; generate it into another data.root")
    return True


def data_root(cfg: DictConfig) -> Path:
    return Path(cfg.data.root).resolve()


def drop_null_rows(cfg: DictConfig) -> DictConfig:
    """``cfg`` without its rows set to null (and their names); refused when none is left or
    when the rows and their names differ (a row re-added without its name)."""
    for row in [r for r, overrides in cfg.rows.items() if overrides is None]:
        cfg.rows.pop(row)
        cfg.row_names.pop(row, None)
    if not cfg.rows:
        raise ValueError("no row left to train (every row set to null)")
    if set(cfg.rows) != set(cfg.row_names):
        raise ValueError(f"the rows {sorted(cfg.rows)} and their row_names "
                         f"{sorted(cfg.row_names)} differ; name every row")
    return cfg


def plan(cfg: DictConfig) -> dict[str, list[Job]]:
    """Each (seed, row)'s training run into ``out/<row>_s<seed>``, the baseline into
    ``out/baseline``, and, with a ``retest`` config, each training run's retest."""
    cfg = drop_null_rows(cfg)
    root, out, kind = data_root(cfg), Path(cfg.out).resolve(), str(cfg.data.kind)
    data = data_overrides(cfg, root)
    train = list(cfg.train) if cfg.time_caps else drop_time_caps(cfg.train)
    training = [Job("train", kind, row, seed,
                    (f"experiment={cfg.rows[row]}", *data, f"seed={seed}", *train),
                    out / f"{row}_s{seed}") for seed in cfg.seeds for row in cfg.rows]
    groups = {"training": training,
              "baseline": [Job("eval", kind, "baseline", None, (*cfg.baseline, *data),
                               out / "baseline")]}
    if cfg.retest:
        groups["retest"] = [
            Job("eval", kind, job.row, job.seed,
                (f"experiment={cfg.rows[job.row]}", *data, f"seed={job.seed}", *cfg.retest),
                job.run_dir / cfg.retest_dir, checkpoint_of=job.run_dir) for job in training]
    return groups


def prepare(cfg: DictConfig) -> None:
    """Generate the data if missing (recording the generator call), check it, and export the
    cold-start flow where the config fits one and a scene lacks it."""
    root, out = data_root(cfg), Path(cfg.out).resolve()
    if not (root / "mbs-sapien" / "meta.json").is_file():
        subprocess.run([sys.executable, *generate_command(cfg, root)], cwd=PROJECT_ROOT,
                       check=True)
        (root / "mbs-sapien" / GENERATED_BY).write_text(json.dumps(generator_record(cfg)) + "\n")
    check_data(root, cfg)
    exports = export_commands(cfg, root, out)
    if not exports or flow_exported(cfg, root):
        return
    out.mkdir(parents=True, exist_ok=True)
    processes = []
    for shard, command in enumerate(exports):
        with (out / f"export_flow_shard{shard}.log").open("a") as log:
            processes.append(subprocess.Popen(
                [sys.executable, *command], cwd=PROJECT_ROOT, stdout=log,
                stderr=subprocess.STDOUT, env={**os.environ, "OMP_NUM_THREADS": "1"}))
    if any(process.wait() != 0 for process in processes):
        raise RuntimeError(f"the flow export failed, see {out}/export_flow_shard*.log")


def shown(command: Sequence[str]) -> str:
    return "OMP_NUM_THREADS=1 python " + " ".join(shlex.quote(str(c)) for c in command)


def shown_commands(cfg: DictConfig, groups: dict[str, list[Job]]) -> list[str]:
    """The study's commands as the document shows them: the generation, the exports, then
    every run's."""
    root, out = data_root(cfg), Path(cfg.out).resolve()
    return [shown(generate_command(cfg, root)),
            *(shown(c) for c in export_commands(cfg, root, out)),
            *("OMP_NUM_THREADS=1 " + job.command() for jobs in groups.values() for job in jobs)]


def mean_std(values: Sequence[float]) -> str:
    values = np.asarray(values)
    if len(values) == 1:
        return f"{values[0]:.1f}"
    return f"{values.mean():.1f} ± {values.std(ddof=1):.1f}"


def paired_interval(gaps: np.ndarray, confidence: float) -> tuple[float, float] | None:
    """The ``confidence`` interval of the mean per-seed difference (Student's t over the
    seeds, which pair the runs), or None for one seed or a missing score. Unlike the seeds'
    own spread, it narrows as seeds are added."""
    if not 0 < confidence < 1:
        raise ValueError(f"confidence must lie in (0, 1), got {confidence}")
    if len(gaps) < 2 or not np.isfinite(gaps).all():
        return None
    half = stats.t.ppf(0.5 + confidence / 2, len(gaps) - 1) * gaps.std(ddof=1) / np.sqrt(len(gaps))
    return gaps.mean() - half, gaps.mean() + half


def paired_verdict(full: np.ndarray, abl: np.ndarray, confidence: float) -> tuple[str, str]:
    """Whether ``full`` is above ``abl`` (per-seed scores, paired by seed) by the
    :func:`paired_interval` of their differences: the verdict and the numbers behind it."""
    gaps = full - abl
    interval = paired_interval(gaps, confidence)
    verdict = ("inconclusive" if interval is None or interval[0] <= 0 <= interval[1] else
               "holds" if interval[0] > 0 else "does not hold")
    spread = ("one seed" if len(gaps) < 2 else "a score is missing" if interval is None else
              f"mean {gaps.mean():+.1f}, {confidence * 100:.0f} % interval "
              f"{interval[0]:+.1f} to {interval[1]:+.1f} (paired t over {len(gaps)} seeds)")
    return verdict, (f"mean {full.mean():.1f} against {abl.mean():.1f}; ahead for "
                     f"{(gaps > 0).sum()} of {len(gaps)} seeds; differences "
                     + ", ".join(f"{g:+.1f}" for g in gaps) + f"; {spread}")


def mean_val_ap(run_dir: Path, from_epoch: int) -> float:
    """A run's validation AP (percent) averaged over its epochs from ``from_epoch`` on, from
    its CSV log (NaN without one)."""
    values = [v for epoch, v in read_columns(run_dir, ["val/AP"])["val/AP"]
              if epoch >= from_epoch]
    return float(np.mean(values)) * 100 if values else float("nan")


def seed_table(cfg: DictConfig, ap: dict[RunKey, float], base: float | None
               ) -> list[str]:
    """Per-seed test AP of every row and the baseline, with the mean over the seeds that have
    every row (and over the first row's own seeds, where it has more)."""
    rows, seeds = list(cfg.rows), list(cfg.seeds)
    base_cell = f"{base:.1f}" if base is not None else "missing"
    lines = ["| seed | " + " | ".join(cfg.row_names[r] for r in rows)
             + f" | {cfg.baseline_name} (same flow) |", "|---|" + "---:|" * (len(rows) + 1)]
    for seed in seeds:
        cells = [f"{ap[r, seed]:.1f}" if (r, seed) in ap else "missing" for r in rows]
        lines.append(f"| {seed} | " + " | ".join(cells) + f" | {base_cell} |")
    both = [s for s in seeds if all((r, s) in ap for r in rows)]
    if both:
        lines.append(f"| mean ± std ({len(both)} seed{'s' * (len(both) > 1)}) | " + " | ".join(
            mean_std([ap[r, s] for s in both]) for r in rows) + f" | {base_cell} |")
    first = [s for s in seeds if (rows[0], s) in ap]
    if len(first) > len(both):
        lines.append(f"| mean ± std, {cfg.row_names[rows[0]]} alone ({len(first)} seed"
                     f"{'s' * (len(first) > 1)}) | "
                     + mean_std([ap[rows[0], s] for s in first]) + " |" * (len(rows) + 1))
    return lines


def target_lines(cfg: DictConfig, ap: dict[RunKey, float], base: float) -> list[str]:
    """The two targets: the first row at least ``margin`` above the baseline (on its seeds),
    and above the second row (paired, on the seeds with both), where the study has one."""
    rows, seeds = list(cfg.rows), list(cfg.seeds)
    names = [cfg.row_names[r] for r in rows]
    first = np.array([ap[rows[0], s] for s in seeds if (rows[0], s) in ap])
    both = [s for s in seeds if all((r, s) in ap for r in rows)]
    lines = []
    if len(first):
        need = base + cfg.margin * 100
        verdict = "holds" if first.mean() >= need else "does not hold"
        lines.append(f"- {names[0]} at least {cfg.margin * 100:.0f} AP above "
                     f"{cfg.baseline_name}: **{verdict}** (mean {first.mean():.1f} against "
                     f"{need:.1f}; per seed "
                     f"{(first >= need).sum()} of {len(first)})")
    if both and len(rows) > 1:
        full, abl = (np.array([ap[r, s] for s in both]) for r in rows[:2])
        verdict, detail = paired_verdict(full, abl, cfg.confidence)
        lines.append(f"- {names[0]} above {names[1]}: **{verdict}** ({detail})")
    return lines


def run_table(cfg: DictConfig, runs: dict[RunKey, Run], baseline: Run | None,
              retests: dict[RunKey, Run] | None = None) -> list[str]:
    """Every training run's scores and training columns, in the rows' order; or, given
    ``retests``, every retest's scores (a run's time cap read from its training)."""
    rows, trained = list(cfg.rows), retests is None
    scored = runs if retests is None else retests
    extra = " | tested epoch | train min |" if trained else " |"
    lines = ["| run | seed | " + " | ".join(SCORES) + extra,
             "|---|---:|" + "---:|" * (len(SCORES) + 2 * trained)]
    for (row, seed), run in sorted(scored.items(),
                                   key=lambda kv: (rows.index(kv[0][0]), kv[0][1])):
        m = run.metrics
        capped = " (time cap)" if runs[row, seed].metrics.get("time_limit_reached") else ""
        cells = " | ".join(f"{m[k] * 100:.1f}" for k in SCORES)
        if trained:
            cells += (f" | {m.get('tested_epoch', float('nan')):.0f}"
                      f" | {m.get('train_seconds', float('nan')) / 60:.1f}"
                      + " (since resumed)" * was_resumed(run))
        lines.append(f"| {cfg.row_names[row]}{capped} | {seed} | {cells} |")
    if baseline:
        lines.append(f"| {cfg.baseline_name} | - | " + " | ".join(
            f"{baseline.metrics[k] * 100:.1f}" for k in SCORES) + " | - | - |" * trained
            + " |" * (not trained))
    return lines


def measured_dirs(runs: dict[RunKey, Run], baseline: Run | None,
                  retests: dict[RunKey, Run] | None) -> dict[str, Path]:
    """The folder of every training run, retest and the baseline, by the name the document
    gives it (a retest's is below its run's)."""
    named = {run.path.name: run.path for run in runs.values()}
    named |= {f"{run.path.parent.name}/{run.path.name}": run.path
              for run in (retests or {}).values()}
    return named | ({baseline.path.name: baseline.path} if baseline else {})


def was_resumed(run: Run) -> bool:
    return bool(read_job_record(run.path).get("resumed"))


def document(cfg: DictConfig, runs: dict[RunKey, Run], baseline: Run | None,
             commands: Sequence[str], command_line: str, generator_known: bool,
             retests: dict[RunKey, Run] | None = None) -> str:
    """The markdown of the finished runs: per-seed AP, the targets, every run's row; with
    ``retests`` (the ``retest`` config), the targets read the retests' AP and train.py's own
    test is shown beside them."""
    rows, seeds = list(cfg.rows), list(cfg.seeds)
    lines = [
        f"# {cfg.title}", "",
        f"Generated by `{command_line}` on {datetime.now(timezone.utc):%Y-%m-%d %H:%M} UTC "
        "from the runs' `metrics.json` (do not edit by hand: rerun it; finished runs are "
        "kept).", "",
        *machine_lines(measured_dirs(runs, baseline, retests)),
        f"- Data: `{cfg.data.kind}`, {cfg.data.scenes} scenes (seed {cfg.data.seed}), split by "
        "object category as SAPIEN's; test AP on the unseen test categories",
        "- Generator options: " + (", ".join(f"`{o}`" for o in generator_options(cfg))
                                   or "the defaults")
        + ("" if generator_known else
           f" (not checked: the data was there before the study, without its {GENERATED_BY})"),
        *([f"- Cold-start flow of every run and of {cfg.baseline_name}: `{flow.method}`, fitted "
           "once on every pair by `scripts/export_flow.py` (overrides "
           + (", ".join(f"`{o}`" for o in flow.export) or "none")
           + ") in place of the generated flow"
           + (f"; EPE3D {baseline.metrics['EPE3D']:.4f} ({cfg.baseline_name}'s "
              "metrics.json, on the dataset's motion pairs)"
              if baseline and "EPE3D" in baseline.metrics else "")]
          if (flow := exported_flow(cfg)) else []),
        f"- The unfinished training runs (then the retests) are started {cfg.side_by_side} at a "
        "time at one thread each, in the order of the commands below; one-thread training is "
        "deterministic within one CPU generation (the machine lines name it; not across two: "
        "findings.md, Performance), so which runs share the machine changes only their time", "",
        "Commands:", "", "```bash", *commands, "```", ""]
    # in percent before any mean, so that the tables and the targets round the same numbers
    ap = {key: run.metrics["AP"] * 100 for key, run in runs.items()}
    base = baseline.metrics["AP"] * 100 if baseline else None
    if retests is not None:
        retest_ap = {key: run.metrics["AP"] * 100 for key, run in retests.items()}
        lines += [f"Test AP with {cfg.retest_name} (each run's selected checkpoint tested again "
                  "by the `eval.py` commands above; the targets read these):", "",
                  *seed_table(cfg, retest_ap, base), ""]
        if base is not None and (targets := target_lines(cfg, retest_ap, base)):
            lines += ["Targets, on these tests:", "", *targets, ""]
        lines += ["Test AP of train.py's own test (one pass of each pair):", ""]
    lines += [*seed_table(cfg, ap, base), ""]
    if base is not None and (targets := target_lines(cfg, ap, base)):
        lines += ["Targets, on train.py's test:" if retests is not None else
                  "Targets, on the seeds with the runs they compare:", "", *targets, ""]
    both = [s for s in seeds if all((r, s) in runs for r in rows)]
    if both and len(rows) > 1:
        val_full, val_abl = (np.array([mean_val_ap(runs[r, s].path, cfg.val_from_epoch)
                                       for s in both]) for r in rows[:2])
        _, val_detail = paired_verdict(val_full, val_abl, cfg.confidence)
        lines += [f"Validation AP averaged over the epochs from {cfg.val_from_epoch} on (the "
                  "consensus acts from there; every epoch's network, so no checkpoint "
                  f"selection; a second view, not a target): {val_detail}", ""]
    lines += ["Every run (test split, the checkpoint selected by validation AP):", "",
              *run_table(cfg, runs, baseline)]
    if retests:
        lines += ["", f"Every retest (test split, the same checkpoint, {cfg.retest_name}; "
                  f"{cfg.baseline_name} as tested once):", "",
                  *run_table(cfg, runs, baseline, retests)]
    resumed_runs = [run.path.name for run in runs.values() if was_resumed(run)]
    if resumed_runs:
        lines += ["", "Resumed from the last checkpoint of a killed start (`ckpt_path=last` "
                  "added to the command above; train min counts the time since the resume): "
                  + ", ".join(sorted(resumed_runs))]
    missing = [f"{r}_s{s}" for s in seeds for r in rows if (r, s) not in runs]
    if retests is not None:
        missing += [f"{r}_s{s}/{cfg.retest_dir}" for s in seeds for r in rows
                    if (r, s) in runs and (r, s) not in retests]
    if missing or not baseline:
        lines += ["", "Not finished: " + ", ".join(missing + ([] if baseline else ["baseline"]))]
    return "\n".join(lines) + "\n"


def finished_runs(jobs: Sequence[Job]) -> dict[RunKey, Run]:
    """The finished runs of ``jobs`` by (row, seed)."""
    return {(job.row, job.seed): read_run(job.run_dir) for job in jobs if job.is_done()}


def write_document(cfg: DictConfig, groups: dict[str, list[Job]], command: str) -> Path:
    """Write the config's ``doc`` from the finished runs of the planned ``groups``."""
    baseline = finished_runs(groups["baseline"]).get(("baseline", None))
    retests = finished_runs(groups["retest"]) if "retest" in groups else None
    text = document(cfg, finished_runs(groups["training"]), baseline,
                    shown_commands(cfg, groups), command, check_data(data_root(cfg), cfg),
                    retests)
    doc = Path(cfg.doc)
    doc.parent.mkdir(parents=True, exist_ok=True)
    doc.write_text(text)
    return doc
