"""Sweeps: many seeded trials, run in a local process pool or as Ray tasks, each result
written atomically as it finishes so that a killed sweep resumes without rerunning them.

A trial is a frozen `Trial`; work is done in chunks of trials that share a condition so
the mission runner can step them in one batch simulator.
"""

from __future__ import annotations

import json
import os
import tempfile
import threading
import time
from collections.abc import Callable, Iterable
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass
from pathlib import Path

from tqdm import tqdm

from semnav.errors import ConfigError, SemnavError


@dataclass(frozen=True)
class Trial:
    """One seeded mission of a table cell."""

    table: str  # table1, table2, table3, transfer
    condition: str  # a distortion name such as rotation:30, a town, or a clutter level
    plan: str  # short or long
    method: str  # semantic or baseline
    index: int  # trial number within the cell
    seed: int  # mission seed (the same for both methods, so they face the same missions)
    town: str = "suburban"
    distortion: str = "none"
    clutter: str = "original"

    @property
    def key(self) -> str:
        return f"{self.table}__{self.condition.replace(':', '-')}__{self.plan}__{self.method}__{self.index:04d}"

    @property
    def cell(self) -> tuple[str, str, str, str]:
        return self.table, self.condition, self.plan, self.method


BatchRunner = Callable[[list[Trial]], list[dict]]


def _write_atomic(path: Path, record: dict) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")
    with os.fdopen(fd, "w") as f:
        json.dump(record, f)
    os.replace(tmp, path)


def _exit_with_parent(parent: int) -> None:
    """Pool worker initializer: exit as soon as the sweep's own process is gone. A kill -9
    of `semnav reproduce` closes the workers' pipe without a word; without this they stay
    blocked on it, holding their memory."""
    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(0.5)
        os._exit(1)

    threading.Thread(target=watch, name="exit-with-parent", daemon=True).start()


def _remove_stale_temporaries(results_dir: Path) -> None:
    """A sweep owns its results folder: half-written records of a killed run go."""
    for leftover in results_dir.glob(".*.json.*"):
        leftover.unlink(missing_ok=True)


def load_results(results_dir: Path, trials: Iterable[Trial]) -> dict[str, dict]:
    out = {}
    for t in trials:
        path = results_dir / f"{t.key}.json"
        if path.is_file():
            try:
                out[t.key] = json.loads(path.read_text())
            except json.JSONDecodeError:
                path.unlink()  # a file cut short by a crash of an older writer: rerun it
    return out


def chunk_trials(trials: list[Trial], size: int) -> list[list[Trial]]:
    """Group trials by cell, then cut each cell into chunks of at most `size`."""
    cells: dict[tuple, list[Trial]] = {}
    for t in trials:
        cells.setdefault((t.cell, t.town, t.distortion, t.clutter), []).append(t)
    return [group[i:i + size] for group in cells.values() for i in range(0, len(group), size)]


def run_sweep(trials: list[Trial], run_batch: BatchRunner, results_dir: str | Path, workers: int | None = None,
              backend: str = "process", ray_address: str | None = None, chunk: int = 10,
              progress: bool = True) -> dict[str, dict]:
    """Run every trial not already in `results_dir`; return all results by trial key.

    backend "process": a local pool of `workers` processes (default: all cores; 1 runs
    in this process). backend "ray": Ray tasks on the cluster at `ray_address` (None: the
    one RAY_ADDRESS names, else a local Ray started for the sweep; README, "Sweeps on a Ray
    cluster"). A Ray already initialised in this process is used and left running."""
    results_dir = Path(results_dir)
    results_dir.mkdir(parents=True, exist_ok=True)
    _remove_stale_temporaries(results_dir)
    done = load_results(results_dir, trials)
    todo = [t for t in trials if t.key not in done]
    chunks = chunk_trials(todo, chunk)
    bar = tqdm(total=len(trials), initial=len(done), desc="trials", disable=not progress, unit="trial")

    def record(batch: list[Trial], results: list[dict]) -> None:
        for t, r in zip(batch, results):
            rec = {"trial": asdict(t), **r}
            _write_atomic(results_dir / f"{t.key}.json", rec)
            done[t.key] = rec
        bar.update(len(batch))

    if backend == "ray":
        _run_ray(chunks, run_batch, ray_address, record)
    elif backend == "process":
        workers = workers or os.cpu_count() or 1
        if workers == 1 or len(chunks) <= 1:
            for batch in chunks:
                record(batch, run_batch(batch))
        else:
            with ProcessPoolExecutor(max_workers=workers, initializer=_exit_with_parent,
                                     initargs=(os.getpid(),)) as pool:
                futures = {pool.submit(run_batch, batch): batch for batch in chunks}
                for fut in as_completed(futures):
                    record(futures[fut], fut.result())
    else:
        raise ConfigError(f"unknown backend {backend!r}; expected 'process' or 'ray'")
    bar.close()
    return done


def _run_ray(chunks, run_batch: BatchRunner, address: str | None, record) -> None:
    try:
        import ray
    except ImportError as e:
        raise SemnavError("the Ray backend needs the optional extra: pip install 'semnav[ray]'") from e
    started = False
    if not ray.is_initialized():
        ray.init(address=address, include_dashboard=False, log_to_driver=False)
        started = True
    try:
        remote = ray.remote(run_batch)
        pending = {remote.remote(batch): batch for batch in chunks}
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            for ref in ready:
                record(pending.pop(ref), ray.get(ref))
    finally:
        if started:
            ray.shutdown()
