"""The foundation for everything semnav writes and reads back (DESIGN.md sections 2 and 5):
artifact folders (a `manifest.json` plus tensors in safetensors or npz; loading never
unpickles), and atomic writes (`atomic_path` for a file, `staged_folder` for a folder), so
no half-written output survives a crash or a kill. Imported downward by world, maps,
perception, policy, io and the commands; it imports only `semnav` and `semnav.errors`."""

from __future__ import annotations

import contextlib
import glob
import hashlib
import json
import os
import platform
import shutil
import sys
import tempfile
import zipfile
import zlib
from pathlib import Path
from typing import Any

import numpy as np

from semnav import __version__
from semnav.errors import SemnavError

MANIFEST = "manifest.json"


class ArtifactError(SemnavError, ValueError):
    """A model or checkpoint folder with a missing, corrupt or inconsistent file (issue 17):
    the message names the file and what is wrong with it, on one line."""


def artifact_file(folder: str | Path, name: str) -> Path:
    """`folder/name`, refused when it is missing, not a plain file, or a symlink that leads
    out of the folder (a model folder is read only from inside itself)."""
    folder = Path(folder)
    path = folder / name
    if not path.exists():
        raise ArtifactError(f"{path} is missing")
    if path.is_symlink() or any(p.is_symlink() for p in path.relative_to(folder).parents if str(p) != "."):
        try:
            inside = path.resolve(strict=True).is_relative_to(folder.resolve(strict=True))
        except (OSError, RuntimeError):  # a loop of links
            inside = False
        if not inside:
            raise ArtifactError(f"{path} is a symlink that leads out of the folder {folder}; refused")
    if not path.is_file():
        raise ArtifactError(f"{path} is not a file")
    return path


def check_arrays(path: str | Path, arrays: dict[str, np.ndarray],
                 shapes: dict[str, tuple[int, ...]] | None = None, extra_ok: bool = False,
                 shapes_from: str = "") -> None:
    """Every array numeric and finite and, where `shapes` is given, exactly the expected
    names with the expected shapes (`shapes_from` says where they come from, for the
    message); the error names the file and the tensor."""
    for name, a in arrays.items():
        if a.dtype.kind not in "fiub":
            raise ArtifactError(f"{path}: tensor {name!r} has dtype {a.dtype}, expected numbers")
        if a.dtype.kind == "f" and not np.isfinite(a).all():
            bad = int((~np.isfinite(a)).sum())
            raise ArtifactError(f"{path}: tensor {name!r} holds {bad} NaN or infinite value(s)")
    if shapes is None:
        return
    missing = [k for k in shapes if k not in arrays]
    if missing:
        raise ArtifactError(f"{path} lacks tensor(s) {', '.join(missing[:5])}"
                            + (f" and {len(missing) - 5} more" if len(missing) > 5 else ""))
    unexpected = [k for k in arrays if k not in shapes]
    if unexpected and not extra_ok:
        raise ArtifactError(f"{path} holds unexpected tensor(s) {', '.join(unexpected[:5])}")
    for name, shape in shapes.items():
        if tuple(arrays[name].shape) != tuple(shape):
            raise ArtifactError(f"{path}: tensor {name!r} has shape {tuple(arrays[name].shape)}, "
                                f"expected {tuple(shape)}" + (f" by {shapes_from}" if shapes_from else ""))


def load_safetensors(path: str | Path, shapes: dict[str, tuple[int, ...]] | None = None,
                     extra_ok: bool = False, shapes_from: str = "") -> dict[str, np.ndarray]:
    """The tensors of a safetensors file as numpy arrays, checked (see `check_arrays`): a
    zero-byte, truncated or foreign file, a NaN or infinite weight and a tensor of the wrong
    shape are refused with an ArtifactError naming the file."""
    from safetensors import SafetensorError
    from safetensors.numpy import load_file

    path = Path(path)
    if path.stat().st_size == 0:
        raise ArtifactError(f"{path} is empty (0 bytes)")
    try:
        arrays = load_file(str(path))
    except (SafetensorError, OSError, ValueError, TypeError) as e:
        raise ArtifactError(f"{path} is truncated or not a safetensors file: {one_line(e)}") from e
    check_arrays(path, arrays, shapes, extra_ok, shapes_from)
    return arrays


def one_line(e: BaseException) -> str:
    return " ".join(str(e).split())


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


def shipped_models() -> dict:
    """Which shipped models (`semnav/models/`) a run used: a short hash of each manifest,
    and each policy's training iteration (the run records of `semnav.experiments.records`)."""
    root = Path(__file__).parent / "models"
    out = {}
    for manifest in sorted(root.glob("**/manifest.json")):
        text = manifest.read_bytes()
        entry = {"manifest_sha256": hashlib.sha256(text).hexdigest()[:12]}
        data = json.loads(text)
        if "iteration" in data:
            entry["iteration"] = data["iteration"]
        out[str(manifest.parent.relative_to(root))] = entry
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
        if Path(folder).exists():
            raise ArtifactError(f"model folder {folder} is not a folder")
        raise ArtifactError(f"model folder {folder} does not exist")
    if not path.exists():
        raise ArtifactError(f"{path} is missing: {folder} is not a semnav {kind} artifact")
    path = artifact_file(folder, MANIFEST)
    try:
        manifest = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError, OSError, RecursionError) as e:
        raise ArtifactError(f"{path} is corrupt: {one_line(e)}") from e
    if not isinstance(manifest, dict):
        raise ArtifactError(f"{path} is corrupt: expected a JSON object, got {type(manifest).__name__}")
    if manifest.get("kind") != kind:
        raise ArtifactError(f"{path} describes a {manifest.get('kind')!r} artifact, expected {kind!r}")
    if manifest.get("format_version") != format_version:
        raise ArtifactError(f"{path} has format version {manifest.get('format_version')}, "
                            f"this semnav reads {format_version}")
    return manifest


def load_npz(path: str | Path) -> dict[str, np.ndarray]:
    """Arrays of an npz file, refusing pickled objects; errors name the file."""
    path = Path(path)
    if not path.is_file():
        raise ArtifactError(f"{path} is missing" if not path.exists() else f"{path} is not a file")
    try:
        with path.open("rb") as f:
            magic = f.read(4)
        if magic not in (b"PK\x03\x04", b"PK\x05\x06", b"\x93NUM"):  # zip (npz) or .npy
            raise ValueError("no zip header" if magic else "the file is empty")
        data = np.load(path, allow_pickle=False)
        if not isinstance(data, np.lib.npyio.NpzFile):
            raise ValueError("a single .npy array, not an npz archive")
        with data:
            return {k: data[k] for k in data.files}
    except (ValueError, OSError, EOFError, zipfile.BadZipFile, zlib.error, KeyError) as e:
        raise ArtifactError(f"{path} is corrupt or not an npz file: {one_line(e)}") from e


def check_writable(path: str | Path) -> Path:
    """Fail early, before any work, when `path` cannot be written."""
    path = Path(path)
    parent = path.parent if str(path.parent) else Path(".")
    if path.is_dir():
        raise SemnavError(f"output path {path} is a directory; give a file name")
    if not parent.exists():
        raise SemnavError(f"output folder {parent} does not exist")
    if not os.access(parent, os.W_OK):
        raise SemnavError(f"output folder {parent} is not writable")
    return path


def temp_prefix(path: Path) -> str:
    """`.NAME.PID.`: the hidden temporary files and folders beside `path` carry the writer's
    process id, so that a later write can tell a dead writer's leftovers from a live one's."""
    return f".{path.name}.{os.getpid()}."


def remove_stale_temps(path: Path) -> list[Path]:
    """Remove the temporaries beside `path` left by writers that no longer run (killed with
    SIGKILL, or the machine lost power: issue 17, no temp file survives a kill). A live
    writer's files, and anything not named as `temp_prefix` names them, are left alone."""
    removed = []
    head = f".{path.name}."
    for stale in path.parent.glob(glob.escape(head) + "*"):
        pid = stale.name[len(head):].split(".", 1)[0]
        if not pid.isdigit() or _alive(int(pid)):
            continue
        with contextlib.suppress(OSError):
            if stale.is_dir() and not stale.is_symlink():
                shutil.rmtree(stale)
            else:
                stale.unlink()
            removed.append(stale)
    return removed


def _alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError, OSError):
        return True  # another user's process, or not a pid we can ask about: keep its files
    return True


@contextlib.contextmanager
def atomic_path(path: str | Path, suffix: str | None = None):
    """Yield a temporary path beside `path`; on success it replaces `path`, on failure it
    is removed, so no half-written output is ever left behind."""
    path = check_writable(path)
    remove_stale_temps(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=temp_prefix(path), suffix=suffix or path.suffix)
    os.close(fd)
    try:
        yield Path(tmp)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600 files; give the user's usual mode
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


class staged_folder:
    """Context manager: build an artifact in a temporary folder beside `target`, then move
    it into place in one rename, so a crash never leaves a half-written artifact."""

    def __init__(self, target: str | Path) -> None:
        self.target = Path(target)

    def __enter__(self) -> Path:
        self.target.parent.mkdir(parents=True, exist_ok=True)
        remove_stale_temps(self.target)  # folders a killed writer left behind
        self.tmp = Path(tempfile.mkdtemp(dir=self.target.parent, prefix=temp_prefix(self.target)))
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
