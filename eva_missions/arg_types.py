"""Argument types for the command lines: each turns text into a value or raises
``argparse.ArgumentTypeError`` with a one-line reason, which argparse prints as
``eva CMD: argument --OPTION: REASON`` with exit status 2.

They exist for the values whose bad forms Python's ``float`` and ``int`` accept: a
duration of ``nan`` or ``-1``, a speed of ``inf``, a negative seed, a path that cannot
be written. The simulator's, the ROS 1 simulator's and the bridge's ``--speed`` share
:func:`time_factor`, each with its own maximum.
"""

from __future__ import annotations

import argparse
import math
import os
from collections.abc import Callable
from pathlib import Path

SEED_MAX = 2**63 - 1  # numpy's generators take any non-negative integer; keep it sane


def positive_seconds(text: str) -> float:
    """A finite duration above 0 (``--max-time``, ``--duration``, ``--timeout``): 0, a
    negative, nan or inf is bad input, not a run that ends at once or never."""
    value = _number(text, "seconds")
    if not 0.0 < value < math.inf:
        raise argparse.ArgumentTypeError(f"must be a number of seconds above 0, got '{text}'")
    return value


def bounded_seconds(text: str) -> float:
    """A duration from 0 to an hour (``--reconnect-s``)."""
    value = _number(text, "seconds")
    if not 0.0 <= value <= 3600.0:
        raise argparse.ArgumentTypeError("must be between 0 and 3600 seconds")
    return value


def time_factor(maximum: float) -> Callable[[str], float]:
    """A factor of real time in (0, ``maximum``] (``--speed``): nan, inf, 0 and negatives
    are refused."""

    def parse(text: str) -> float:
        value = _number(text, "a number")
        if not 0.0 < value <= maximum:
            raise argparse.ArgumentTypeError(
                f"must be in (0, {maximum:g}] times real time, got '{text}'"
            )
        return value

    return parse


def _number(text: str, expected: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected {expected}, got '{text}'") from None


def seed(text: str) -> int:
    """A random seed: an integer from 0 (the simulator's generators refuse negatives)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got '{text}'") from None
    if not 0 <= value <= SEED_MAX:
        raise argparse.ArgumentTypeError(f"must be from 0 to {SEED_MAX}, got '{text}'")
    return value


def folder(text: str) -> Path:
    """A folder to write in (``--report``): a name; an empty one would be the current
    folder, which nobody means."""
    if not text.strip():
        raise argparse.ArgumentTypeError("expected a folder, got ''")
    return Path(text)


def output_file(text: str) -> Path:
    """A file to write at the end (``--truth``): not a folder, and under a folder that
    exists or can be made (the writer makes the missing ones; ``eva run`` makes the
    report folder after it starts the simulator), so that the data is not lost then."""
    path = Path(text)
    if path.is_dir():
        raise argparse.ArgumentTypeError(f"'{text}' is a folder, not a file")
    above = path.absolute().parent
    while not above.exists():
        above = above.parent
    if not above.is_dir():
        raise argparse.ArgumentTypeError(f"'{text}': '{above}' is a file, not a folder")
    if not os.access(above, os.W_OK | os.X_OK):
        raise argparse.ArgumentTypeError(f"'{text}': cannot write in '{above}'")
    return path
