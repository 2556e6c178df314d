"""argparse types for counts and lengths, checked when the command line is parsed (standard
library only). Each calls the rule of :mod:`tactile_rl.config` that the library's own
functions call, so a rule is written once; argparse names the option in its error, e.g.
``argument --k: must be an integer >= 1, got 0``.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from typing import Any

from tactile_rl.config import check_at_least, check_positive, check_unit_interval


def integer_at_least(minimum: int) -> Callable[[str], int]:
    """The type of a count that is at least ``minimum`` (``integer_at_least(1)``: a count of
    runs, repeats, clusters; ``0``: of extras)."""
    def count(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        try:
            check_at_least("", value, minimum)
        except ValueError as error:
            raise argparse.ArgumentTypeError(str(error).strip()) from None
        return value

    count.__name__ = f"integer >= {minimum}"
    return count


def positive_number(text: str) -> float:
    """The type of a finite number > 0 (seconds, a rate in Hz)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    try:
        check_positive("", value)
    except ValueError as error:
        raise argparse.ArgumentTypeError(str(error).strip()) from None
    return value


def non_negative_number(text: str) -> float:
    """The type of a finite number >= 0 (a cut-off where 0 means none)."""
    try:
        return 0.0 if float(text) == 0.0 else positive_number(text)
    except (ValueError, argparse.ArgumentTypeError):
        raise argparse.ArgumentTypeError(f"must be 0 or a positive number, got "
                                         f"{text!r}") from None


def unit_interval(text: str) -> float:
    """The type of a probability in [0, 1] (an epsilon)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    try:
        check_unit_interval("", value)
    except ValueError as error:
        raise argparse.ArgumentTypeError(str(error).strip()) from None
    return value


def config_field(cls: type, field: str, convert: Callable[[str], Any]) -> Callable[[str], Any]:
    """The type of an option that sets ``field`` of the config ``cls`` without being one of
    its generated options (e.g. ``exploit --ex-skill-epsilon``): ``convert(text)``, checked
    by making ``cls(field=value)``, so the config's own check refuses a bad value when the
    command line is parsed. For a field whose check does not depend on other fields."""
    def value(text: str) -> Any:
        try:
            converted = convert(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {getattr(convert, '__name__', 'a value')}"
                                             f", got {text!r}") from None
        try:
            cls(**{field: converted})
        except ValueError as error:
            raise argparse.ArgumentTypeError(str(error)) from None
        return converted

    value.__name__ = field
    return value
