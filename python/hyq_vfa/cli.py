"""Argument types the command-line front ends share: a bad number is an argparse error
(a one-line message and exit 2), never a traceback or a run that cannot end."""
from __future__ import annotations

import argparse
import math


def positive_float(text: str) -> float:
    """A finite number above zero (a duration, a stop time, a step, a rate)."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number")
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"{text} must be a finite number above 0")
    return v


def positive_int(text: str) -> int:
    """A whole number of 1 or more (trials, workers, a chunk, pixels)."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number")
    if v < 1:
        raise argparse.ArgumentTypeError(f"{text} must be 1 or more")
    return v


def existing_file(text: str):
    """A path to a file that is there (an FMU, an SSP, a log)."""
    import pathlib

    p = pathlib.Path(text)
    if not p.is_file():
        raise argparse.ArgumentTypeError(f"{text}: no such file")
    return p


class Refused(Exception):
    """What a front end refuses before it runs anything (a scheduler it cannot reach, an
    output folder it must not write in): its main prints the one-line reason and exits 2,
    as argparse does for a bad argument."""

    def __init__(self, reason: str):
        super().__init__(" ".join(str(reason).split()))
