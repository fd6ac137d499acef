"""User-facing errors: one clear line on stderr and a non-zero exit, no traceback unless
``--debug``."""

from __future__ import annotations


class UsageError(ValueError):
    """A command-line argument is wrong; the message says which and what is allowed."""
