"""Errors a user can act on. The CLI prints their message as one line and exits 2."""

from __future__ import annotations


class TrexError(Exception):
    """Base of every error whose message tells the user what is wrong and what to do."""


class ConfigError(TrexError):
    """A bad name, number or combination of settings."""


class GenomeError(TrexError):
    """A genome file or vector that does not fit the controller it is meant for."""


class FileFormatError(TrexError):
    """A file that is missing, corrupt, truncated or of the wrong kind."""
