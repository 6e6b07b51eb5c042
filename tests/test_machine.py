"""multibody.machine: the machine line of the documents and each run's record of it."""

from __future__ import annotations

from pathlib import Path

import pytest

import multibody.machine as machines
from multibody.machine import machine, machine_lines, recorded_machine, write_machine


def test_machine_names_the_cpu_family_and_model():
    """One model name ("AMD EPYC") covers CPU generations whose runs differ (findings,
    session 25), so the documents name the family and model numbers too."""
    cpuinfo = Path("/proc/cpuinfo")
    if not cpuinfo.is_file() or "cpu family" not in cpuinfo.read_text():
        pytest.skip("no /proc/cpuinfo with a cpu family on this machine")
    family = next(line.split(":")[1].strip() for line in cpuinfo.read_text().splitlines()
                  if line.startswith("cpu family"))
    text = machine()
    assert f"(family {family}, model " in text
    assert "torch 2.13.0" in text and ", numpy 2." in text and ", lightning 2." in text


def test_each_run_not_measured_here_is_named_with_its_machine(tmp_path, monkeypatch):
    """A study continued on another machine (or holding runs from before runs recorded theirs)
    says which runs ran where, instead of naming only the machine that wrote the document."""
    monkeypatch.setattr(machines, "machine", lambda: "machine A")
    runs = {name: tmp_path / name for name in ("full_s15", "abl_s15", "full_s19", "old")}
    for name in ("full_s15", "abl_s15", "full_s19"):
        write_machine(runs[name])
    assert machine_lines(runs | {"old": tmp_path / "old"}) == [
        "- Machine of this document (and of every run not listed below): machine A",
        "- Machine not recorded (runs from before runs wrote machine.txt): old"]
    del runs["old"]
    assert machine_lines(runs) == ["- Machine: machine A"]
    monkeypatch.setattr(machines, "machine", lambda: "machine B")
    write_machine(runs["full_s19"])
    assert recorded_machine(runs["full_s19"]) == "machine B"
    assert machine_lines(runs) == [
        "- Machine of this document (and of every run not listed below): machine B",
        "- Measured on machine A: full_s15, abl_s15"]
