"""The Ray backend of the sweeps (issue 19, point 5): a tiny table run as Ray tasks on a
local Ray is the process pool's table, byte for byte (its run record aside, which says
which backend ran it)."""

from __future__ import annotations

import json

import pytest

from semnav.experiments.reproduce import ReproduceConfig, reproduce_table

ray = pytest.importorskip("ray", reason="the Ray backend needs ray (pip install 'semnav[test]' or 'semnav[ray]')")

TABLE = "table2"  # 3 towns x short and long plans: 6 one-trial chunks
# The baseline alone: the backend does not see the method, and with the semantic method too
# the test takes 100 s instead of 30 s on the 2-core project machine (it passes as well).
CFG = ReproduceConfig(trials=1, workers=2, methods=("baseline",))


def test_a_sweep_on_a_local_ray_writes_the_process_pools_table(tmp_path, monkeypatch):
    monkeypatch.delenv("RAY_ADDRESS", raising=False)  # a local Ray, never a cluster the shell points at
    pool, on_ray = tmp_path / "pool", tmp_path / "ray"
    reproduce_table(TABLE, CFG, pool, progress=False)
    # Started here, sized to this machine (2 cores, shared): run_sweep uses a Ray that is
    # already up and leaves it running, so the test owns its start and its end.
    submitted = []  # the chunks sent as Ray tasks: proof that the Ray path ran them
    as_task = ray.remote

    def counting_remote(*args, **options):
        if options or len(args) != 1:  # Ray's own uses, e.g. ray.remote(num_cpus=...)
            return as_task(*args, **options)
        task = as_task(args[0])

        class Counted:
            def remote(self, *args):
                submitted.append(args)
                return task.remote(*args)

        return Counted()

    monkeypatch.setattr(ray, "remote", counting_remote)
    ray.init(num_cpus=2, object_store_memory=100 * 2 ** 20, include_dashboard=False, log_to_driver=False)
    try:
        reproduce_table(TABLE, ReproduceConfig(trials=CFG.trials, methods=CFG.methods, backend="ray"), on_ray,
                        progress=False)
        assert ray.is_initialized()
    finally:
        ray.shutdown()
    assert len(submitted) == 6
    for ext in ("md", "csv"):
        assert (on_ray / f"{TABLE}.{ext}").read_bytes() == (pool / f"{TABLE}.{ext}").read_bytes(), ext
    # The JSON too, but for its run record of how it ran (issue 19, point 6): backend and workers.
    ray_json, pool_json = (json.loads((d / f"{TABLE}.json").read_text()) for d in (on_ray, pool))
    ray_run, pool_run = (j["run"]["configs"].pop("reproduce") for j in (ray_json, pool_json))
    assert (ray_run["backend"], ray_run["workers"], pool_run["backend"], pool_run["workers"]) == ("ray", None, "process", 2)
    assert {k: v for k, v in ray_run.items() if k not in ("backend", "workers")} == {
        k: v for k, v in pool_run.items() if k not in ("backend", "workers")}
    assert ray_json == pool_json
    trials = sorted(p.name for p in (pool / "trials").glob("*.json"))
    assert len(trials) == 6 and trials == sorted(p.name for p in (on_ray / "trials").glob("*.json"))
    for name in trials:  # each trial's record too, not only the aggregate
        assert (on_ray / "trials" / name).read_bytes() == (pool / "trials" / name).read_bytes(), name
