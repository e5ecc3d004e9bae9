"""How the calibration procedure talks to a person: a small, injectable interface.

Library code never calls input(); the CLI passes `TerminalPrompts`, tests pass a script.
"""

from __future__ import annotations

import sys
import threading
from collections.abc import Callable
from typing import Protocol

from controller.errors import TrexError


class Prompts(Protocol):
    def say(self, text: str) -> None: ...

    def wait(self, text: str, live: Callable[[], str] | None = None) -> None:
        """Show `text`, refresh `live()` until the person confirms (Enter)."""


class TerminalPrompts:
    def __init__(self, stream=sys.stderr, refresh_s: float = 0.1):
        self.stream, self.refresh_s = stream, refresh_s

    def say(self, text: str) -> None:
        print(text, file=self.stream, flush=True)

    def wait(self, text: str, live: Callable[[], str] | None = None) -> None:
        print(f"{text} [Enter]", file=self.stream, flush=True)
        done = threading.Event()
        got: list[str] = []

        def read_line() -> None:
            got.append(sys.stdin.readline())
            done.set()

        reader = threading.Thread(target=read_line, daemon=True)
        reader.start()
        while not done.wait(self.refresh_s):
            if live is not None:
                print("\r  " + live().ljust(70), end="", file=self.stream, flush=True)
        if live is not None:
            print(file=self.stream)
        if got == [""]:  # end of input: nobody will ever press Enter
            raise TrexError("standard input is closed: the guided calibration needs someone "
                            "at the keyboard to press Enter; nothing was saved")


class ScriptedPrompts:
    """Runs one scripted action per `wait` (tests: move the virtual joints, then 'Enter')."""

    def __init__(self, actions: list[Callable[[], None]]):
        self.actions = list(actions)
        self.said: list[str] = []
        self.live_lines: list[str] = []

    def say(self, text: str) -> None:
        self.said.append(text)

    def wait(self, text: str, live: Callable[[], str] | None = None) -> None:
        self.said.append(text)
        if not self.actions:
            raise AssertionError(f"script ran out at prompt: {text}")
        self.actions.pop(0)()
        if live is not None:
            self.live_lines.append(live())
