"""Small helpers shared by every command: argument types and the bounds on what they accept.
Atomic output files live in the foundation module `semnav.artifacts`; coordinate types, which
check the world extent `semnav.world.model.MAX_EXTENT`, in `semnav.world.commands`."""

from __future__ import annotations

import argparse
import math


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

