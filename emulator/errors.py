"""Errors of the emulator's command line."""

from __future__ import annotations


class UsageError(ValueError):
    """Bad input to the emulator; printed as one line, exit code 2."""


__all__ = ["UsageError"]
