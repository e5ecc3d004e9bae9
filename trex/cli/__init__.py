"""The `trex` command: a thin shell over the `trex` library's calls.

Each sub-command lives in its own module with `add_parser(subparsers)` and
`run(args) -> int`, and may name `FLAGS`, its library parameters' flags: a library error
that starts with a parameter's name (`duration_s must be …`) is printed with the flag
(`--duration must be …`). Every error a user can fix is one line on stderr and exit 2.
"""

from __future__ import annotations

import argparse
import importlib
import os
import re
import signal
import sys
from collections.abc import Sequence

from controller.errors import TrexError

COMMANDS = ("model", "view", "cpg", "evolve", "replay", "emulate", "deploy", "calibrate",
            "parity", "identify", "evaluate", "genome")
EXIT_USAGE = 2


class OneLineParser(argparse.ArgumentParser):
    """argparse whose errors are one line (usage stays available through --help)."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(EXIT_USAGE, f"{self.prog}: {message} (see '{self.prog} --help')\n")


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(prog="trex", description=__doc__.splitlines()[0] if __doc__ else "")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=OneLineParser)
    sub.required = True
    for name in COMMANDS:
        module = importlib.import_module(f"trex.cli.{name}_cmd")
        module.add_parser(sub)
    return parser


def as_flags(message: str, command: str) -> str:
    """A library message in the command's own terms: parameter names become flags."""
    flags: dict[str, str] = getattr(importlib.import_module(f"trex.cli.{command}_cmd"),
                                    "FLAGS", {})
    for parameter, flag in sorted(flags.items(), key=lambda kv: -len(kv[0])):
        message = re.sub(rf"^{re.escape(parameter)}\b", flag, message)
    return " ".join(message.split())  # one line, whatever the message held


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.run(args) or 0)
    except TrexError as e:
        print(f"trex {args.command}: {as_flags(str(e), args.command)}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print(f"trex {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # `trex … | head`: the reader left; stop quietly, as cat does
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 128 + signal.SIGPIPE
    except RecursionError:
        print(f"trex {args.command}: an input file is nested too deeply to read",
              file=sys.stderr)
        return EXIT_USAGE


if __name__ == "__main__":
    sys.exit(main())
