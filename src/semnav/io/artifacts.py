"""Artifact folders (DESIGN.md section 5): a `manifest.json` plus tensors in safetensors or
npz. Loading never unpickles."""

from __future__ import annotations

import hashlib
import json
import os
import platform
import shutil
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from semnav import __version__
from semnav.errors import SemnavError

MANIFEST = "manifest.json"


def library_versions() -> dict[str, str]:
    out = {"python": platform.python_version(), "semnav": __version__}
    for name in ("numpy", "torch", "hdbscan", "sklearn", "shapely", "numba"):
        mod = sys.modules.get(name)
        if mod is None:
            try:
                mod = __import__(name)
            except ImportError:
                continue
        out[name] = getattr(mod, "__version__", "unknown")
    return out


def array_hash(*arrays: np.ndarray) -> str:
    """sha256 over the bytes, shapes and dtypes of the arrays: a training-data fingerprint."""
    h = hashlib.sha256()
    for a in arrays:
        a = np.ascontiguousarray(a)
        h.update(str(a.shape).encode())
        h.update(str(a.dtype).encode())
        h.update(a.tobytes())
    return h.hexdigest()


def write_manifest(folder: str | Path, kind: str, format_version: int, **fields: Any) -> dict:
    """Write `folder/manifest.json` with the kind, format version, library versions and
    whatever else the caller records (config, ScanSpec, vocabulary, data hash, metrics,
    the command that rebuilds it)."""
    manifest = {"kind": kind, "format_version": format_version, "libraries": library_versions(), **fields}
    path = Path(folder) / MANIFEST
    path.write_text(json.dumps(manifest, indent=2, sort_keys=False, default=_json_default) + "\n")
    return manifest


def read_manifest(folder: str | Path, kind: str, format_version: int) -> dict:
    """Read and check a manifest; errors name the file and what is wrong with it."""
    path = Path(folder) / MANIFEST
    if not Path(folder).is_dir():
        raise SemnavError(f"model folder {folder} does not exist")
    if not path.is_file():
        raise SemnavError(f"{path} is missing: {folder} is not a semnav {kind} artifact")
    try:
        manifest = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise SemnavError(f"{path} is corrupt: {e}") from e
    if manifest.get("kind") != kind:
        raise SemnavError(f"{path} describes a {manifest.get('kind')!r} artifact, expected {kind!r}")
    if manifest.get("format_version") != format_version:
        raise SemnavError(f"{path} has format version {manifest.get('format_version')}, this semnav reads {format_version}")
    return manifest


def load_npz(path: str | Path) -> dict[str, np.ndarray]:
    """Arrays of an npz file, refusing pickled objects; errors name the file."""
    path = Path(path)
    if not path.is_file():
        raise SemnavError(f"{path} is missing")
    try:
        with np.load(path, allow_pickle=False) as data:
            return {k: data[k] for k in data.files}
    except (ValueError, OSError, EOFError) as e:
        raise SemnavError(f"{path} is corrupt or not an npz file: {e}") from e


class staged_folder:
    """Context manager: build an artifact in a temporary folder beside `target`, then move
    it into place in one rename, so a crash never leaves a half-written artifact."""

    def __init__(self, target: str | Path) -> None:
        self.target = Path(target)

    def __enter__(self) -> Path:
        self.target.parent.mkdir(parents=True, exist_ok=True)
        self.tmp = Path(tempfile.mkdtemp(dir=self.target.parent, prefix=f".{self.target.name}."))
        return self.tmp

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is not None:
            shutil.rmtree(self.tmp, ignore_errors=True)
            return
        # mkdtemp makes the folder 0700 and safetensors writes 0600 files; an artifact (often
        # shipped package data) gets the modes any other folder and file would have.
        umask = os.umask(0)
        os.umask(umask)
        for folder, _, files in os.walk(self.tmp):
            os.chmod(folder, 0o777 & ~umask)
            for name in files:
                os.chmod(os.path.join(folder, name), 0o666 & ~umask)
        if self.target.exists():
            old = self.target.with_name(f".{self.target.name}.old")
            shutil.rmtree(old, ignore_errors=True)
            self.target.rename(old)
            self.tmp.rename(self.target)
            shutil.rmtree(old, ignore_errors=True)
        else:
            self.tmp.rename(self.target)


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"{type(obj).__name__} is not JSON serialisable")
