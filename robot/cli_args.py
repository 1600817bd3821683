"""argparse value types that every part's commands share (`robot` is the layer they all import)."""

from __future__ import annotations

import argparse


def positive_int(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {value}")
    return value


def nice_list(text: str) -> tuple[int, ...]:
    """Comma-separated nice values ("0,-10"), each -20 to 19."""
    try:
        values = tuple(int(part) for part in text.split(","))
    except ValueError as error:
        raise argparse.ArgumentTypeError(f"expected nice values separated by commas, got {text!r}") from error
    if not all(-20 <= value <= 19 for value in values):
        raise argparse.ArgumentTypeError(f"a nice value is between -20 and 19, got {text!r}")
    return values


def int_list(text: str) -> tuple[int, ...]:
    """Comma-separated positive integers ("8,32,64")."""
    try:
        values = tuple(positive_int(part) for part in text.split(","))
    except ValueError as error:
        raise argparse.ArgumentTypeError(f"expected numbers separated by commas, got {text!r}") from error
    return values


def float_list(text: str) -> tuple[float, ...]:
    """Comma-separated positive numbers ("1,0.5,0.25")."""
    try:
        values = tuple(float(part) for part in text.split(","))
    except ValueError as error:
        raise argparse.ArgumentTypeError(f"expected numbers separated by commas, got {text!r}") from error
    if not all(0 < value < float("inf") for value in values):
        raise argparse.ArgumentTypeError(f"every number must be positive and finite, got {text!r}")
    return values
