"""Run records: what a table or mission output was made with (issue 19, point 6) — every
config dataclass of the runner, navigator, baseline, judge and mission sampler, a short
hash of each shipped model's manifest, and the library versions."""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict
from pathlib import Path


def shipped_models() -> dict:
    """Which shipped models a run used: a short hash of each manifest, and each policy's
    training iteration."""
    import semnav

    root = Path(semnav.__file__).parent / "models"
    out = {}
    for manifest in sorted(root.glob("**/manifest.json")):
        text = manifest.read_bytes()
        entry = {"manifest_sha256": hashlib.sha256(text).hexdigest()[:12]}
        data = json.loads(text)
        if "iteration" in data:
            entry["iteration"] = data["iteration"]
        out[str(manifest.parent.relative_to(root))] = entry
    return out


def run_record() -> dict:
    """The configs (as their defaults stand in this checkout), model hashes and library
    versions, JSON-ready."""
    from semnav.artifacts import library_versions
    from semnav.experiments.runner import RunConfig
    from semnav.maps.missions import MissionConfig
    from semnav.nav.baseline import PurePursuitConfig
    from semnav.nav.navigator import NavigatorConfig

    configs = {"run": RunConfig(), "navigator": NavigatorConfig(), "baseline": PurePursuitConfig(),
               "missions": MissionConfig()}
    return {"configs": json.loads(json.dumps({k: asdict(v) for k, v in configs.items()}, default=float)),
            "models": shipped_models(), "libraries": library_versions()}
