"""kill -9 of `semnav reproduce` leaves no worker behind, and a rerun resumes to the very
table an uninterrupted run writes, byte for byte."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

ARGS = ["reproduce", "table2", "--trials", "1", "--workers", "2", "--methods", "semantic,baseline"]


def _semnav(out: Path) -> list[str]:
    return [sys.executable, "-c", "import sys; from semnav.cli import main; sys.exit(main())", *ARGS, "--out", str(out)]


def _children(pid: int) -> list[int]:
    kids = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            kids.append(int(stat.parent.name))
    return kids


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def test_kill_leaves_no_worker_and_the_rerun_equals_an_uninterrupted_run(tmp_path):
    whole = tmp_path / "whole"
    subprocess.run(_semnav(whole), check=True, capture_output=True, timeout=600)
    killed = tmp_path / "killed"
    run = subprocess.Popen(_semnav(killed), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 300
    while not list((killed / "trials").glob("*.json")) and time.time() < deadline:
        time.sleep(0.2)
    workers = _children(run.pid)
    assert workers, "the sweep should run in worker processes"
    os.kill(run.pid, signal.SIGKILL)
    run.wait(timeout=30)
    deadline = time.time() + 15
    while any(_alive(w) for w in workers) and time.time() < deadline:
        time.sleep(0.2)
    assert not any(_alive(w) for w in workers), "workers outlived the killed sweep"
    written = len(list((killed / "trials").glob("*.json")))
    assert 0 < written < 12 and not (killed / "table2.json").exists()
    subprocess.run(_semnav(killed), check=True, capture_output=True, timeout=600)
    assert not list((killed / "trials").glob(".*"))
    for name in ("table2.json", "table2.md", "table2.csv"):
        assert (killed / name).read_bytes() == (whole / name).read_bytes(), name
    record = json.loads((whole / "table2.json").read_text())["run"]  # what the table was made with
    assert {"run", "navigator", "baseline", "missions"} <= set(record["configs"])
    assert "judge" in record["configs"]["run"] and "perception" in record["models"] and "numpy" in record["libraries"]
    assert record["configs"]["reproduce"]["trials"] == 1 and record["configs"]["reproduce"]["workers"] == 2
