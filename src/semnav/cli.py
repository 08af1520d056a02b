"""The `semnav` command. Each module that owns a command group registers it through a
`commands.py` with `register(subparsers)`; user mistakes end as one line and exit status 2."""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import sys

from semnav.errors import SemnavError

# Modules whose `commands.register(subparsers)` adds subcommands, in --help order.
COMMAND_MODULES = (
    "semnav.world.commands",
    "semnav.sim.commands",
    "semnav.perception.commands",
    "semnav.maps.commands",
    "semnav.policy.commands",
    "semnav.experiments.mission_commands",
    "semnav.experiments.commands",
    "semnav.io.commands",
    "semnav.sim3d.commands",
    "semnav.carla.commands",
    "semnav.bench",
    "semnav.demo",
)


class _OneLineErrorParser(argparse.ArgumentParser):
    """argparse, but a usage mistake is one line on stderr (exit status 2), not a usage dump."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _OneLineErrorParser(
        prog="semnav",
        description="Semantic-centric robot navigation on maps that cannot be trusted.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name in COMMAND_MODULES:
        if importlib.util.find_spec(name) is not None:
            importlib.import_module(name).register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        result = args.func(args)
    except SemnavError as e:
        print(f"semnav: error: {_one_line(e)}", file=sys.stderr)
        return 2
    except OSError as e:  # disk full, read-only folder, a file that vanished (issue 17): one line
        where = f"{e.filename}: " if e.filename else ""
        print(f"semnav: error: {where}{e.strerror or _one_line(e)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("semnav: interrupted", file=sys.stderr)
        return 130
    return int(result or 0)


def _one_line(e: BaseException) -> str:
    """The message on one line: a library's multi-line text (torch, GEOS) folded."""
    return " ".join(line.strip() for line in str(e).splitlines() if line.strip())


if __name__ == "__main__":
    sys.exit(main())
