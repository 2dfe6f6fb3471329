"""Errors that command lines turn into a one-line message and exit code 2."""


class BadInput(ValueError):
    """Input that cannot be used (a file, a field, an argument); the message is one line
    that names it."""
