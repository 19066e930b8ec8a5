"""Checked command-line values of the benchmark and validation scripts.

``type=`` callables for :mod:`argparse`: a value outside its range (or not finite) is
refused before a script starts work or opens an output, with argparse's usage line and one
error line (exit 2), so that a bad argument never costs the results of an earlier run.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
import math


def _ranged(kind: type, lo: float | None, hi: float | None, text: str) -> float | int:
    try:
        v = kind(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'{text!r} is not a{"n" if kind is int else ""} '
                                          f'{kind.__name__}') from None
    # an open end is 'inf' text ('inf' with the :g of a bound raised ValueError, which
    # argparse showed as "invalid int value" for any --seed0)
    span = f'{"-inf" if lo is None else f"{lo:g}"} .. {"inf" if hi is None else f"{hi:g}"}'
    if not math.isfinite(v) or (lo is not None and v < lo) or (hi is not None and v > hi):
        raise argparse.ArgumentTypeError(f'{text} is outside its valid range {span}')
    return v


def integer(lo: int | None = None, hi: int | None = None) -> Callable[[str], int]:
    """An int within [lo, hi]."""
    def parse(text: str) -> int:
        return int(_ranged(int, lo, hi, text))
    parse.__name__ = 'int'
    return parse


def real(lo: float | None = None, hi: float | None = None) -> Callable[[str], float]:
    """A finite float within [lo, hi]."""
    def parse(text: str) -> float:
        return float(_ranged(float, lo, hi, text))
    parse.__name__ = 'float'
    return parse


def reals(lo: float | None = None, hi: float | None = None) -> Callable[[str], list[float]]:
    """A comma list of finite floats, each within [lo, hi]."""
    one = real(lo, hi)

    def parse(text: str) -> list[float]:
        items = [x.strip() for x in text.split(',')]
        if not text.strip() or any(not x for x in items):
            raise argparse.ArgumentTypeError(f'{text!r}: give a comma list of numbers')
        return [one(x) for x in items]
    parse.__name__ = 'list of floats'
    return parse


def add_seed_arguments(parser: argparse.ArgumentParser, default: int) -> None:
    """``--seeds`` (seeds per cell, 1 .. 100000) and ``--seed0`` (the first, >= 0) of the
    hidden-effect benchmarks."""
    parser.add_argument('--seeds', type=integer(1, 100000), default=default,
                        help=f'seeds per cell, 1 .. 100000 (default {default})')
    parser.add_argument('--seed0', type=integer(0), default=0, help='first seed, >= 0')
