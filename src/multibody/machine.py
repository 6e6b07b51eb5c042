"""Where a number was measured: the machine line that the documents print, and the
``machine.txt`` that every run writes beside its ``metrics.json``, so that a document built
from runs of several machines (a study continued in a later session) names each run's."""

from __future__ import annotations

import os
import platform
from collections.abc import Mapping
from importlib import metadata
from pathlib import Path

import torch

#: the numerical packages whose versions the machine line names beside torch's
UNPINNED_NUMERICS = ("numpy", "scipy", "lightning", "scikit-learn")

#: the file, beside a run's metrics.json, that names the machine it ran on
MACHINE_FILE = "machine.txt"


def machine() -> str:
    """CPU model (with its family and model numbers: one model name can cover CPU generations
    whose float kernels differ, so that one-thread training repeats only within one), core
    count, memory, OS, and the versions of torch and of the unpinned numerical packages."""
    model = platform.processor() or "unknown CPU"
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.is_file():
        fields: dict[str, str] = {}
        for line in cpuinfo.read_text().splitlines():
            key, _, value = line.partition(":")
            fields.setdefault(key.strip(), value.strip())
        model = fields.get("model name", model)
        if "cpu family" in fields and "model" in fields:
            model += f" (family {fields['cpu family']}, model {fields['model']})"
    memory = ""
    meminfo = Path("/proc/meminfo")
    if meminfo.is_file():
        kib = int(meminfo.read_text().split()[1])
        memory = f", {kib / 2**20:.0f} GiB RAM"
    gpu = torch.cuda.get_device_name(0) if torch.cuda.is_available() else "no GPU"
    # only torch is pinned: another build of these changes the float results too
    packages = ", ".join(f"{name} {metadata.version(name)}" for name in UNPINNED_NUMERICS)
    return (f"{model}, {os.cpu_count()} CPU cores{memory}, {gpu}; {platform.platform()}; "
            f"Python {platform.python_version()}, torch {torch.__version__}, {packages}")


def write_machine(run_dir: str | Path) -> Path:
    """Record :func:`machine` in ``run_dir/machine.txt``."""
    path = Path(run_dir) / MACHINE_FILE
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(machine() + "\n")
    return path


def recorded_machine(run_dir: str | Path) -> str | None:
    """The machine a run recorded (None for a run from before runs recorded it)."""
    path = Path(run_dir) / MACHINE_FILE
    return path.read_text().strip() if path.is_file() else None


def machine_lines(runs: Mapping[str, str | Path]) -> list[str]:
    """A document's machine lines for ``runs`` (name -> run folder): this machine, and which
    runs were measured on another one or did not record theirs, grouped by machine."""
    here = machine()
    elsewhere: dict[str | None, list[str]] = {}
    for name, run_dir in runs.items():
        if (recorded := recorded_machine(run_dir)) != here:
            elsewhere.setdefault(recorded, []).append(name)
    if not elsewhere:
        return [f"- Machine: {here}"]
    lines = [f"- Machine of this document (and of every run not listed below): {here}"]
    for recorded, names in elsewhere.items():
        where = (f"Measured on {recorded}" if recorded else
                 f"Machine not recorded (runs from before runs wrote {MACHINE_FILE})")
        lines.append(f"- {where}: " + ", ".join(names))
    return lines
