"""Collect runs' ``metrics.json`` into the paper's result tables (markdown) and a CSV.

``python -m studies.report RUN_DIR [RUN_DIR ...] [--out docs/baselines.md] [--csv results.csv]``

Each RUN_DIR holds ``metrics.json`` (flat keys AP, PQ, F1, Pre, Rec, mIoU, RI, EPE3D, ...:
fractions in [0, 1] except EPE3D and timings) and, when written by Hydra,
``.hydra/hydra.yaml`` (the chosen ``model`` / ``dataset`` config names),
``.hydra/config.yaml`` (the seed) and ``.hydra/overrides.yaml`` (the command line). Without
them the dataset is "unknown" and the model is the run directory's name. A Hydra sweep
directory (the one holding ``multirun.yaml``) stands for all its jobs. Runs are grouped by
dataset, model and every override whose value differs between the runs collected (but the
seed and ``ckpt_path``), so the cells of an alpha x tau sweep are rows of their own and the
seeds of a cell are aggregated as mean ± sample standard deviation. One markdown table per
dataset, as the paper's Tables 2-4: percentages with one decimal, EPE3D in scene units.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from omegaconf import OmegaConf

#: table columns in the paper's order; all but EPE3D are fractions shown as percentages
TABLE_KEYS = ("AP", "PQ", "F1", "Pre", "Rec", "mIoU", "RI", "EPE3D")
FRACTION_KEYS = ("AP", "PQ", "F1", "Pre", "Rec", "mIoU", "RI", "AccS", "AccR", "Outlier")


@dataclass(frozen=True)
class Run:
    """One run directory's identity and metrics."""

    path: Path
    dataset: str
    model: str
    seed: int | None
    metrics: dict[str, float]
    #: the run's command-line overrides as (key, value), in the order given
    overrides: tuple[tuple[str, str], ...] = ()


#: overrides that never split a row: the dataset and model name it, and the seeds (or, for
#: eval.py runs, the checkpoints) it averages over
ROW_KEYS = ("dataset", "model", "seed", "ckpt_path")


@dataclass(frozen=True)
class Row:
    """All runs of one (dataset, model): per-key mean and std (NaN std for a single run)."""

    dataset: str
    model: str
    n_runs: int
    mean: dict[str, float]
    std: dict[str, float]


def read_metrics(path: Path) -> dict[str, float]:
    """Read a flat ``metrics.json``; checks it is a dict of numbers with fractions in [0, 1]."""
    if not path.is_file():
        raise FileNotFoundError(f"missing metrics file: {path}")
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as err:
        raise ValueError(f"{path}: not valid JSON: {err}") from err
    if not isinstance(data, dict):
        raise ValueError(f"{path}: expected a flat JSON object of metrics")
    metrics = {}
    for key, value in data.items():
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ValueError(f"{path}: metric {key!r} is not a number: {value!r}")
        if key in FRACTION_KEYS and not (0.0 <= value <= 1.0 or math.isnan(value)):
            raise ValueError(f"{path}: {key} = {value} is not a fraction in [0, 1]")
        metrics[key] = float(value)
    return metrics


def read_run(run_dir: str | Path) -> Run:
    """A run's metrics plus its (dataset, model, seed) from the Hydra files, when present."""
    run_dir = Path(run_dir)
    metrics = read_metrics(run_dir / "metrics.json")
    dataset, model, seed = "unknown", run_dir.name, None
    hydra_file = run_dir / ".hydra" / "hydra.yaml"
    if hydra_file.is_file():
        choices = OmegaConf.select(OmegaConf.load(hydra_file), "hydra.runtime.choices") or {}
        dataset = str(choices.get("dataset") or dataset)
        model = str(choices.get("model") or model)
    config_file = run_dir / ".hydra" / "config.yaml"
    if config_file.is_file():
        value = OmegaConf.select(OmegaConf.load(config_file), "seed")
        seed = int(value) if value is not None else None
    return Run(run_dir, dataset, model, seed, metrics, read_overrides(run_dir))


def read_overrides(run_dir: str | Path) -> tuple[tuple[str, str], ...]:
    """The command-line overrides of a run's last start, as (key, value) in the order given,
    from ``.hydra/overrides.yaml`` (empty without one)."""
    path = Path(run_dir) / ".hydra" / "overrides.yaml"
    if not path.is_file():
        return ()
    return tuple(parse_override(str(item)) for item in OmegaConf.load(path))


def parse_override(text: str) -> tuple[str, str]:
    """``(key, value)`` of a Hydra override: ``+``/``++`` (add, force-add) leave the key as it
    is; ``~key`` (delete) is the value ``~`` of its key."""
    if text.startswith("~"):
        return text[1:].split("=", 1)[0], "~"
    key, _, value = text.partition("=")
    return key.lstrip("+"), value


def run_directories(paths: Sequence[str | Path]) -> list[Path]:
    """The run directories that ``paths`` name: each path is one, or a Hydra sweep directory
    (holding ``multirun.yaml``) that stands for its job directories in job-number order."""
    found = []
    for path in map(Path, paths):
        if path.is_file():
            raise ValueError(f"{path}: a file, not a run directory (a run directory holds "
                             "metrics.json, a sweep directory multirun.yaml)")
        if (path / "multirun.yaml").is_file() and not (path / "metrics.json").exists():
            jobs = [d for d in path.iterdir() if (d / ".hydra").is_dir()]
            if not jobs:
                raise FileNotFoundError(f"{path}: sweep directory without job directories")
            found += sorted(jobs, key=lambda d: (not d.name.isdigit(),
                                                 int(d.name) if d.name.isdigit() else 0, d.name))
        else:
            found.append(path)
    return found


def row_labels(runs: Sequence[Run]) -> list[str]:
    """Each run's model name followed by its values of the overrides that differ between the
    runs of its (dataset, model) (an override some of them lack differs)."""
    split_keys: dict[tuple[str, str], set[str]] = {}
    for model in {(r.dataset, r.model) for r in runs}:
        members = [dict(r.overrides) for r in runs if (r.dataset, r.model) == model]
        keys = {k for given in members for k in given} - set(ROW_KEYS)
        split_keys[model] = {k for k in keys if len({given.get(k) for given in members}) > 1}
    return [" ".join([r.model] + [f"{k}={v}" for k, v in sorted(r.overrides)
                                  if k in split_keys[r.dataset, r.model]]) for r in runs]


def aggregate(runs: Sequence[Run]) -> list[Row]:
    """One row per (dataset, model, differing overrides) in first-seen order; keys missing
    from a run are skipped."""
    groups: dict[tuple[str, str], list[Run]] = {}
    for run, label in zip(runs, row_labels(runs), strict=True):
        groups.setdefault((run.dataset, label), []).append(run)
    rows = []
    for (dataset, model), members in groups.items():
        keys = sorted({k for r in members for k in r.metrics})
        mean, std = {}, {}
        for key in keys:
            values = np.array([r.metrics[key] for r in members if key in r.metrics])
            mean[key] = float(values.mean())
            std[key] = float(values.std(ddof=1)) if len(values) > 1 else float("nan")
        rows.append(Row(dataset, model, len(members), mean, std))
    return rows


def format_cell(row: Row, key: str) -> str:
    """``63.8`` / ``63.8 ± 1.2`` (percent) or ``0.0123 ± 0.0004`` (an EPE3D: ``EPE3D``,
    ``cold_EPE3D``, ``head_EPE3D``, in scene units); ``-`` if missing."""
    if key not in row.mean:
        return "-"
    scale, fmt = (1.0, "{:.4f}") if key.endswith("EPE3D") else (100.0, "{:.1f}")
    text = fmt.format(scale * row.mean[key])
    if not math.isnan(row.std[key]):
        text += " ± " + fmt.format(scale * row.std[key])
    return text


def to_markdown(rows: Sequence[Row]) -> str:
    """One table per dataset: Model | runs | AP ... RI (%) | EPE3D."""
    out = []
    for dataset in dict.fromkeys(r.dataset for r in rows):
        out += [f"## {dataset}", "", "| Model | runs | " + " | ".join(TABLE_KEYS) + " |",
                "|---|---:|" + "---:|" * len(TABLE_KEYS)]
        for row in (r for r in rows if r.dataset == dataset):
            cells = [format_cell(row, key) for key in TABLE_KEYS]
            out.append(f"| {row.model} | {row.n_runs} | " + " | ".join(cells) + " |")
        out.append("")
    return "\n".join(out)


def write_csv(rows: Sequence[Row], path: str | Path) -> None:
    """Raw values (fractions, not percent): dataset, model, n_runs, <key>_mean, <key>_std."""
    keys = sorted({k for r in rows for k in r.mean}, key=lambda k: (k not in TABLE_KEYS, k))
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["dataset", "model", "n_runs"]
                        + [f"{k}_{s}" for k in keys for s in ("mean", "std")])
        for r in rows:
            writer.writerow([r.dataset, r.model, r.n_runs]
                            + [v for k in keys for v in (r.mean.get(k, ""), r.std.get(k, ""))])


def main(argv: Sequence[str] | None = None) -> str:
    parser = argparse.ArgumentParser(prog="python -m studies.report", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run_dirs", nargs="+",
                        help="run directories holding metrics.json, or sweep directories")
    parser.add_argument("--out", help="write the markdown tables to this file")
    parser.add_argument("--csv", help="write the aggregated rows to this CSV file")
    args = parser.parse_args(argv)
    rows = aggregate([read_run(d) for d in run_directories(args.run_dirs)])
    text = to_markdown(rows)
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(text)
    if args.csv:
        write_csv(rows, args.csv)
    print(text)
    return text


if __name__ == "__main__":
    main()
