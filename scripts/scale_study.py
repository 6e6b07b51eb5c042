"""The 300-scene comparison that the unsupervised training is accepted on: per seed the full
model and the no-consensus ablation trained side by side (one thread each), DBSCAN on the same
cold-start flow once, and a document of the measured numbers with their commands.

    .venv/bin/python scripts/scale_study.py [--config conf/scale_study/articulated300.yaml]
        [--root DATA_DIR] [--out RUN_DIR] [--seeds 15 16 17] [--doc DOC.md] [--dry-run]
        [--no-train]

The config names the data (and the generator options that make it), the runs, where they go
(``out``) and the document (``doc``); a variant config (``base: articulated300.yaml``) names
only what it changes, e.g. ``articulated300_outliers25.yaml``, the same study with 25 % gross
outliers in the cold-start flow. Unfinished runs are started ``side_by_side`` at a time, in
the order of the plan. A run whose ``metrics.json`` exists is kept, so an interrupted study
resumes; a run that a killed study left unfinished resumes from its last checkpoint
(``ckpt_path=last``). A config with ``retest`` overrides tests each finished run's selected
checkpoint a second time with them (``eval.py``, into ``<run>/<retest_dir>``; e.g.
``articulated300_ensemble.yaml``, the test-time rotation ensemble), and the targets read that
test. A variant may drop a row (``rows: {abl: null}``, e.g. ``articulated300_exactflow.yaml``);
a study of one row has the first target only. The document lists the finished runs only and
names the missing ones.
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import subprocess
import sys
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from datetime import datetime, timezone
from pathlib import Path

import numpy as np
from omegaconf import DictConfig, OmegaConf
from scipy import stats

from multibody.config import CONF_DIR, PROJECT_ROOT
from multibody.data.flow_preds import scene_flow_path
from multibody.data.generate import dotted, parse_options
from multibody.machine import machine_lines
from multibody.report import Run, parse_override, read_overrides, read_run
from multibody.reproduce.plots import read_columns

SCORES = ("AP", "PQ", "F1", "Pre", "Rec", "mIoU", "RI")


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


def train_command(cfg: DictConfig, row: str, seed: int, root: Path, out: Path) -> list[str]:
    """``train.py`` for one (row, seed), writing into ``out/<row>_s<seed>``."""
    return ["train.py", *cfg.rows[row], *data_overrides(cfg, root), f"seed={seed}", *cfg.train,
            f"hydra.run.dir={out / f'{row}_s{seed}'}"]


def selected_checkpoint(run_dir: Path, tested_epoch: int | None) -> Path:
    """The checkpoint that train.py tested: the one that ModelCheckpoint kept for the tested
    epoch (its ``filename``, conf/callbacks/model_checkpoint.yaml); a placeholder for a run
    not yet finished (``tested_epoch`` None: ``epoch_NNN.ckpt``, as a dry run shows it)."""
    name = "epoch_NNN" if tested_epoch is None else f"epoch_{tested_epoch:03d}"
    return run_dir / "checkpoints" / f"{name}.ckpt"


def retest_command(cfg: DictConfig, row: str, seed: int, root: Path, run_dir: Path,
                   tested_epoch: int | None) -> list[str]:
    """``eval.py`` of a training run's selected checkpoint with the ``retest`` overrides, on
    the run's data and configuration, writing into ``<run_dir>/<retest_dir>``."""
    return ["eval.py", *cfg.rows[row], *data_overrides(cfg, root), f"seed={seed}", *cfg.retest,
            f"ckpt_path={selected_checkpoint(run_dir, tested_epoch)}",
            f"hydra.run.dir={run_dir / cfg.retest_dir}"]


def checkpoint_of(command: Sequence[str]) -> Path:
    """The ``ckpt_path`` that a retest command tests."""
    return Path(next(o.split("=", 1)[1] for o in command if o.startswith("ckpt_path=")))


def baseline_command(cfg: DictConfig, root: Path, out: Path) -> list[str]:
    return ["eval.py", *cfg.baseline, *data_overrides(cfg, root),
            f"hydra.run.dir={out / 'baseline'}"]


def generate_command(cfg: DictConfig, root: Path) -> list[str]:
    return ["-m", "multibody.data.generate", cfg.data.kind, "--out", str(root),
            "--scenes", str(cfg.data.scenes), "--seed", str(cfg.data.seed),
            *generator_options(cfg)]


def load_config(path: str | Path, seen: tuple[Path, ...] = ()) -> tuple[DictConfig, list[Path]]:
    """The study's config and the files it came from (``path`` first). One with ``base: FILE``
    (beside it) is that file's config with this one's keys merged over it, so a variant study
    names only what it changes: its lists replace the base's, its mappings merge key by key
    (a row set to null is removed, with its name: e.g. a study of the full model alone)."""
    path = Path(path).resolve()
    if path in seen:
        raise ValueError(f"{seen[-1]}: its base chain comes back to {path}")
    if not path.is_file():
        raise FileNotFoundError(f"{seen[-1]}: its base {path} does not exist" if seen else
                                f"no scale study config {path}")
    cfg = OmegaConf.load(path)
    chain = [path]
    if "base" in cfg:
        base, chain = load_config(path.parent / cfg.base, (*seen, path))
        cfg = OmegaConf.merge(base, cfg)
        cfg.pop("base")
        chain = [path, *chain]
    return drop_null_rows(cfg, path), chain


def drop_null_rows(cfg: DictConfig, path: Path) -> DictConfig:
    """``cfg`` without its rows set to null (and their names); refused when none is left or
    when the rows and their names differ (a row re-added without its name)."""
    if "rows" not in cfg:
        return cfg
    dropped = [r for r, overrides in cfg.rows.items() if overrides is None]
    for row in dropped:
        cfg.rows.pop(row)
        if "row_names" in cfg:
            cfg.row_names.pop(row, None)
    if not cfg.rows:
        raise ValueError(f"{path}: no row left to train (every row set to null)")
    if "row_names" in cfg and set(cfg.rows) != set(cfg.row_names):
        raise ValueError(f"{path}: the rows {sorted(cfg.rows)} and their row_names "
                         f"{sorted(cfg.row_names)} differ; name every row")
    return cfg


def shown(command: Sequence[str]) -> str:
    return "OMP_NUM_THREADS=1 python " + " ".join(shlex.quote(str(c)) for c in command)


def shown_path(path: str | Path) -> str:
    """``path`` relative to the project when inside it (as the document names its config)."""
    path = Path(path).resolve()
    return str(path.relative_to(PROJECT_ROOT)) if path.is_relative_to(PROJECT_ROOT) else str(path)


def run_dir_of(command: Sequence[str]) -> Path:
    """The ``hydra.run.dir`` that every planned command ends with."""
    return Path(command[-1].split("=", 1)[1])


#: what :func:`resumed` adds to the command of a run that a killed study left unfinished
RESUME = ("ckpt_path", "last")


def finished(command: Sequence[str], recorded: bool = False) -> Run | None:
    """The finished run of ``command`` (its ``hydra.run.dir`` holds ``metrics.json``), or None;
    a finished run of other overrides there is refused rather than reported as this one, and
    so, with ``recorded``, is one without recorded overrides (a retest, which only this
    script writes)."""
    run_dir = run_dir_of(command)
    if not (run_dir / "metrics.json").is_file():
        return None
    run = read_run(run_dir)
    if recorded and not run.overrides:
        raise ValueError(f"{run_dir} holds metrics.json without .hydra/overrides.yaml, so not "
                         "known to be this study's retest; remove it")
    check_overrides(run_dir, run.overrides, command)
    return run


def check_overrides(run_dir: Path, recorded: Sequence[tuple[str, str]],
                    command: Sequence[str]) -> None:
    """Refuse a run folder whose recorded overrides (less a resume's ``ckpt_path=last``) are
    not those of ``command``: another study's run, to be neither reported nor resumed as it."""
    given = sorted(f"{k}={v}" for k, v in recorded if (k, v) != RESUME)
    if recorded and given != sorted("=".join(parse_override(o)) for o in command[1:-1]):
        raise ValueError(f"{run_dir} holds a run of other overrides ({' '.join(given)}); "
                         "remove it or choose another --out")


def resumed(command: Sequence[str]) -> list[str]:
    """``command``, resuming from the last checkpoint that an earlier start of it left in its
    folder (a killed study), so that only the steps since that checkpoint are redone; the
    resumed run ends as the uninterrupted one (docs/reliability.md, crash recovery). The
    start must have been of ``command``: its checkpoint holds its data's flow memory."""
    run_dir = run_dir_of(command)
    if not (run_dir / "checkpoints" / "last.ckpt").is_file():
        return list(command)
    recorded = read_overrides(run_dir)
    if not recorded:
        raise ValueError(f"{run_dir}: a checkpoint without .hydra/overrides.yaml (or with none "
                         "recorded there), so not known to be of this study's command; remove "
                         "it or choose another --out")
    check_overrides(run_dir, recorded, command)
    return [*command[:-1], "=".join(RESUME), command[-1]]


def was_resumed(run: Run) -> bool:
    return RESUME in run.overrides


def run_all(commands: Sequence[Sequence[str]], out: Path) -> list[str]:
    """Run the commands side by side, one thread each; the logs of those that failed."""
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    out.mkdir(parents=True, exist_ok=True)
    procs = []
    for command in commands:
        run_dir = run_dir_of(command)
        # a retest's log is named after its run too
        name = run_dir.name if run_dir.parent == out else f"{run_dir.parent.name}_{run_dir.name}"
        log = out / (name + ".log")
        # appended to, so that a resumed run's log keeps why its first start stopped
        with log.open("a") as handle:
            procs.append((subprocess.Popen([sys.executable, *command], cwd=PROJECT_ROOT, env=env,
                                           stdout=handle, stderr=subprocess.STDOUT), log))
    return [str(log) for proc, log in procs if proc.wait() != 0]


def run_in_groups(commands: Sequence[Sequence[str]], out: Path, size: int) -> list[str]:
    """:func:`run_all` on ``size`` commands at a time, in order; the logs of the failed."""
    if size < 1:
        raise ValueError(f"side_by_side must be at least 1, got {size}")
    return [log for start in range(0, len(commands), size)
            for log in run_all(commands[start:start + size], out)]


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
                         f"{cfg.data.scenes}; generate them into another --root")
    record = meta.parent / GENERATED_BY
    if not record.is_file():
        if generator_options(cfg):
            raise ValueError(f"{meta.parent}: no {GENERATED_BY}, so not known to be of the "
                             f"generator options {generator_options(cfg)} that the study asks "
                             "for; point --root at an empty folder to generate it")
        return False
    made, wanted = json.loads(record.read_text()), generator_record(cfg)
    if made != wanted:
        raise ValueError(f"{record}: the data was generated by {made}, the study's config asks "
                         f"for {wanted}; generate it into another --root")
    return True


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


def seed_table(cfg: DictConfig, ap: dict[tuple[str, int], float], base: float | None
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


def target_lines(cfg: DictConfig, ap: dict[tuple[str, int], float], base: float) -> list[str]:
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


def run_table(cfg: DictConfig, runs: dict[tuple[str, int], Run], baseline: Run | None,
              retests: dict[tuple[str, int], Run] | None = None) -> list[str]:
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


def measured_dirs(runs: dict[tuple[str, int], Run], baseline: Run | None,
                  retests: dict[tuple[str, int], Run] | None) -> dict[str, Path]:
    """The folder of every training run, retest and the baseline, by the name the document
    gives it (a retest's is below its run's)."""
    named = {run.path.name: run.path for run in runs.values()}
    named |= {f"{run.path.parent.name}/{run.path.name}": run.path
              for run in (retests or {}).values()}
    return named | ({baseline.path.name: baseline.path} if baseline else {})


def document(cfg: DictConfig, runs: dict[tuple[str, int], Run], baseline: Run | None,
             commands: Sequence[str], command_line: str, configs: Sequence[Path],
             generator_known: bool, retests: dict[tuple[str, int], Run] | None = None) -> str:
    """The markdown of the finished runs: per-seed AP, the targets, every run's row; with
    ``retests`` (the ``retest`` config), the targets read the retests' AP and train.py's own
    test is shown beside them."""
    rows, seeds = list(cfg.rows), list(cfg.seeds)
    lines = [
        f"# {cfg.title}", "",
        f"Generated by `{command_line}` on {datetime.now(timezone.utc):%Y-%m-%d %H:%M} UTC "
        "from the runs' `metrics.json` (do not edit by hand: rerun it; finished runs are "
        f"kept). Configuration: `{shown_path(configs[0])}`"
        + "".join(f", merged over `{shown_path(c)}`" for c in configs[1:]) + ".", "",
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
           + (f"; EPE3D {baseline.metrics['EPE3D']:.4f} on the test pairs ({cfg.baseline_name}'s "
              "metrics.json)" if baseline and "EPE3D" in baseline.metrics else "")]
          if (flow := exported_flow(cfg)) else []),
        f"- The unfinished training runs (then the retests) are started {cfg.side_by_side} at a "
        "time at one thread each, in the order of the commands below; one-thread training is "
        "deterministic within one CPU generation (the machine lines name it; not across two: "
        "findings, session 25), so which runs share the machine changes only their time", "",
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


def shown_plan(plan: Sequence[tuple[tuple, list[str]]],
               exports: Sequence[Sequence[str]]) -> list[str]:
    """The plan's commands as the document shows them, the exports after the generation."""
    return [shown(plan[0][1]), *(shown(c) for c in exports), *(shown(c) for _, c in plan[1:])]


def study_plan(cfg: DictConfig, root: Path, out: Path) -> list[tuple[tuple, list[str]]]:
    """(key, command) of the generation, each (row, seed)'s training run, and the baseline."""
    return [(("generate",), generate_command(cfg, root)),
            *(((row, seed), train_command(cfg, row, seed, root, out))
              for seed in cfg.seeds for row in cfg.rows),
            (("baseline",), baseline_command(cfg, root, out))]


def retest_plan(cfg: DictConfig, root: Path, training: Sequence[tuple[tuple, list[str]]],
                epochs: dict[tuple[str, int], int | None]) -> list[tuple[tuple, list[str]]]:
    """(key, command) of the retest of each training run in ``epochs`` (its tested epoch, or
    None for a placeholder), none without a ``retest`` config."""
    return [(key, retest_command(cfg, *key, root, run_dir_of(c), epochs[key]))
            for key, c in training if cfg.get("retest") and key in epochs]


def finished_runs(training: Sequence[tuple[tuple, list[str]]]) -> dict[tuple, Run]:
    return {key: run for key, c in training if (run := finished(c))}


def tested_epochs(runs: dict[tuple, Run]) -> dict[tuple, int]:
    return {key: int(run.metrics["tested_epoch"]) for key, run in runs.items()}


@contextmanager
def study_lock(out: Path) -> Iterator[None]:
    """Hold ``out/scale_study.lock`` while a study runs into ``out``: the default study and
    its retest variant share run folders, and two studies training into one folder would
    corrupt it. A lock whose process is gone (a killed study) is taken over."""
    lock = out / "scale_study.lock"
    while True:
        try:
            handle = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
            break
        except FileExistsError:
            holder = lock.read_text().strip()
            if holder.isdigit() and Path(f"/proc/{holder}").exists():
                raise RuntimeError(f"{lock}: the scale study of process {holder} is running "
                                   f"into {out}; wait for it to end") from None
            lock.unlink(missing_ok=True)
    os.write(handle, str(os.getpid()).encode())
    os.close(handle)
    try:
        yield
    finally:
        lock.unlink(missing_ok=True)


def run_study(cfg: DictConfig, configs: Sequence[Path], root: Path, out: Path, doc: Path,
              command_line: str, train: bool = True) -> str:
    """Generate the data if missing, train the unfinished runs (unless not ``train``: the
    document then names them as not finished), test the baseline, retest, and write the
    document (returned); raises at the end if a run failed."""
    plan = study_plan(cfg, root, out)
    training = plan[1:-1]
    # a retest folder of another command is refused now, not after hours of training
    for _, command in retest_plan(cfg, root, training, tested_epochs(finished_runs(training))):
        finished(command, recorded=True)
    if not (root / "mbs-sapien" / "meta.json").is_file():
        subprocess.run([sys.executable, *plan[0][1]], cwd=PROJECT_ROOT, check=True)
        (root / "mbs-sapien" / GENERATED_BY).write_text(json.dumps(generator_record(cfg)) + "\n")
    known = check_data(root, cfg)
    exports = export_commands(cfg, root, out)
    if exports and not flow_exported(cfg, root) and run_all(exports, out):
        raise RuntimeError(f"the flow export failed, see {out}/export_flow_shard*.log")
    failed = run_in_groups([resumed(c) for _, c in training if train and finished(c) is None],
                           out, cfg.side_by_side)
    if finished(plan[-1][1]) is None:
        failed += run_all([plan[-1][1]], out)
    runs = finished_runs(training)
    commands = shown_plan(plan, exports)
    retests = None
    if cfg.get("retest"):
        planned = retest_plan(cfg, root, training, tested_epochs(runs))
        todo = [c for _, c in planned if finished(c, recorded=True) is None]
        lost = [c for c in todo if not checkpoint_of(c).is_file()]
        failed += [f"{checkpoint_of(c)} (no checkpoint to retest)" for c in lost]
        failed += run_in_groups([c for c in todo if c not in lost], out, cfg.side_by_side)
        retests = {key: run for key, c in planned if (run := finished(c, recorded=True))}
        commands += [shown(c) for _, c in planned]
    text = document(cfg, runs, finished(plan[-1][1]), commands, command_line, configs, known,
                    retests)
    doc.parent.mkdir(parents=True, exist_ok=True)
    doc.write_text(text)
    print(text)
    if failed:
        raise RuntimeError(f"runs failed (the document lists the others), see {', '.join(failed)}")
    return text


def main(argv: Sequence[str] | None = None) -> str:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--config", default=str(CONF_DIR / "scale_study/articulated300.yaml"))
    parser.add_argument("--root", help="the generated data (default: the config's data.root)")
    parser.add_argument("--out", help="run directories (default: the config's out)")
    parser.add_argument("--seeds", type=int, nargs="+", help="default: the config's seeds")
    parser.add_argument("--doc", help="document to write (default: the config's doc)")
    parser.add_argument("--dry-run", action="store_true", help="print the commands only")
    parser.add_argument("--no-train", action="store_true",
                        help="start no training run: test, retest and report the finished ones")
    args = parser.parse_args(argv)
    cfg, configs = load_config(args.config)
    if args.seeds:
        cfg.seeds = args.seeds
    root, out = Path(args.root or cfg.data.root).resolve(), Path(args.out or cfg.out).resolve()
    if args.dry_run:
        plan = study_plan(cfg, root, out)
        retests = retest_plan(cfg, root, plan[1:-1], {key: None for key, _ in plan[1:-1]})
        text = "\n".join([*shown_plan(plan, export_commands(cfg, root, out)),
                          *(shown(c) for _, c in retests)])
        print(text)
        return text
    command_line = "python scripts/scale_study.py " + " ".join(
        shlex.quote(a) for a in (argv if argv is not None else sys.argv[1:]))
    out.mkdir(parents=True, exist_ok=True)
    with study_lock(out):
        return run_study(cfg, configs, root, out, Path(args.doc or cfg.doc), command_line.strip(),
                         train=not args.no_train)


if __name__ == "__main__":
    main()
