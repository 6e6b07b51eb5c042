"""Report: fake run directories -> markdown tables and CSV, seeds aggregated."""

from __future__ import annotations

import csv
import json
import subprocess
import sys

import pytest

from multibody.report import aggregate, main, read_run


def make_run(root, name, metrics, model=None, dataset=None, seed=None):
    run = root / name
    (run / ".hydra").mkdir(parents=True)
    (run / "metrics.json").write_text(json.dumps(metrics))
    if model:
        (run / ".hydra" / "hydra.yaml").write_text(
            f"hydra:\n  runtime:\n    choices:\n      model: {model}\n      dataset: {dataset}\n")
    if seed is not None:
        (run / ".hydra" / "config.yaml").write_text(f"seed: {seed}\n")
    return run


BASE = {"AP": 0.638, "PQ": 0.5, "F1": 0.6, "Pre": 0.7, "Rec": 0.5, "mIoU": 0.55, "RI": 0.8,
        "EPE3D": 0.0123}


def test_table_and_csv_from_fake_runs(tmp_path):
    runs = [
        make_run(tmp_path, "a", {**BASE, "AP": 0.60}, "ours_unsup", "sapien", 1),
        make_run(tmp_path, "b", {**BASE, "AP": 0.64}, "ours_unsup", "sapien", 2),
        make_run(tmp_path, "c", {**BASE, "AP": 0.063, "EPE3D": 0.02}, "dbscan", "sapien", 1),
        make_run(tmp_path, "d", {k: v for k, v in BASE.items() if k != "EPE3D"}, "ogc_style",
                 "ogcdr", 1),
    ]
    out, table = tmp_path / "docs" / "t.md", tmp_path / "t.csv"
    text = main([str(r) for r in runs] + ["--out", str(out), "--csv", str(table)])
    assert out.read_text() == text
    lines = text.splitlines()
    assert lines[0] == "## sapien" and "## ogcdr" in lines
    assert lines[2] == "| Model | runs | AP | PQ | F1 | Pre | Rec | mIoU | RI | EPE3D |"
    ours = next(line for line in lines if line.startswith("| ours_unsup"))
    # mean 62.0, sample std of (60, 64) = 2.83; EPE3D std 0 over identical seeds
    assert ours.startswith("| ours_unsup | 2 | 62.0 ± 2.8 | 50.0 ± 0.0 |")
    assert ours.endswith("| 0.0123 ± 0.0000 |")
    assert "| dbscan | 1 | 6.3 | 50.0 |" in text and text.count("0.0200 |") == 1
    assert next(line for line in lines if line.startswith("| ogc_style")).endswith("| - |")
    rows = list(csv.DictReader(table.open()))
    assert [r["model"] for r in rows] == ["ours_unsup", "dbscan", "ogc_style"]
    assert float(rows[0]["AP_mean"]) == pytest.approx(0.62)
    assert rows[2]["EPE3D_mean"] == ""


def test_run_without_hydra_files(tmp_path):
    run = read_run(make_run(tmp_path, "plain", BASE))
    assert (run.dataset, run.model, run.seed) == ("unknown", "plain", None)
    assert aggregate([run])[0].n_runs == 1


def test_bad_metrics_are_reported(tmp_path):
    with pytest.raises(FileNotFoundError, match="metrics.json"):
        read_run(tmp_path)
    bad = make_run(tmp_path, "pct", {**BASE, "AP": 63.8})
    with pytest.raises(ValueError, match="AP = 63.8 is not a fraction"):
        read_run(bad)


def test_module_entry_point(tmp_path):
    run = make_run(tmp_path, "r", BASE, "ward", "ogcdr", 0)
    proc = subprocess.run([sys.executable, "-m", "multibody.report", str(run)],
                          capture_output=True, text=True, check=True)
    assert "| ward | 1 | 63.8 |" in proc.stdout
