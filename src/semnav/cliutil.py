"""Small helpers shared by every command: argument types, atomic output files."""

from __future__ import annotations

import argparse
import contextlib
import glob
import math
import os
import shutil
import tempfile
from pathlib import Path

from semnav.errors import SemnavError


def _argument_type(convert, accept, expected: str, name: str):
    """An argparse `type=` that converts the text and checks it, naming what was expected."""

    def parse(text: str):
        try:
            value = convert(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {expected}, got {text!r}") from None
        if not accept(value):
            raise argparse.ArgumentTypeError(f"expected {expected}, got {value}")
        return value

    parse.__name__ = name  # argparse names the type in some messages
    return parse


positive_int = _argument_type(int, lambda v: v > 0, "a positive integer", "positive_int")
non_negative_int = _argument_type(int, lambda v: v >= 0, "a non-negative integer", "non_negative_int")
finite_float = _argument_type(float, math.isfinite, "a finite number", "finite_float")
non_negative_float = _argument_type(float, lambda v: 0.0 <= v < math.inf, "a non-negative number",
                                    "non_negative_float")
fraction = _argument_type(float, lambda v: 0.0 <= v <= 1.0, "a number in [0, 1]", "fraction")

# Issue 17: upper bounds on counts and sizes, sized to the project machine (2 cores, 23 GB):
# past them a run would take days or exhaust memory instead of failing in a second.
MAX_SEED = 2 ** 63 - 1  # numpy seeds are unsigned; keep them to int64 for manifests and CSVs
MAX_EXTENT = 10_000.0  # m: every coordinate a world, map or command takes lies within +-10 km


def int_in(low: int, high: int, name: str = "bounded_int"):
    """An argparse `type=` for an integer in [low, high] (say the bounds in the help)."""
    expected = {0: f"a non-negative integer up to {high:,}", 1: f"a positive integer up to {high:,}"}.get(
        low, f"an integer in [{low}, {high:,}]")
    return _argument_type(int, lambda v: low <= v <= high, expected, name)


def float_in(low: float, high: float, name: str = "bounded_float"):
    """An argparse `type=` for a finite number in [low, high] (say the bounds in the help)."""
    return _argument_type(float, lambda v: math.isfinite(v) and low <= v <= high,
                          f"a finite number in [{low:g}, {high:g}]", name)


seed_int = int_in(0, MAX_SEED, "seed_int")


def xy_pair(text: str) -> tuple[float, float]:
    """argparse type for 'X,Y' in metres: finite, each within +-MAX_EXTENT."""
    try:
        x, y = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected X,Y in metres, got {text!r}") from None
    if not all(math.isfinite(v) and abs(v) <= MAX_EXTENT for v in (x, y)):
        raise argparse.ArgumentTypeError(f"expected X,Y in metres, finite and within +-{MAX_EXTENT:g}, got {text!r}")
    return x, y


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
