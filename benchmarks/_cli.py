"""Command-line input shared by the benchmark scripts: the error they print (exit status 2) and seed lists."""

from __future__ import annotations


class UsageError(Exception):
    """Bad command-line input: the scripts print it and exit with status 2."""


def parse_seeds(text: str, flag: str = "--seeds") -> list[int]:
    """
    :param text: ``"0-9"``, ``"0,3,5"`` or one seed ``"4"``
    :param flag: the option the text came from, for the error
    :return: the distinct seeds, all >= 0
    :raises UsageError: for anything else, naming ``flag``
    """
    try:
        if "-" in text:
            low, high = (int(part) for part in text.split("-"))
            seeds = list(range(low, high + 1))
        else:
            seeds = [int(part) for part in text.split(",")]
    except ValueError:
        raise UsageError(f"{flag} {text!r}: use a list '0,3,5', a range '0-9' or one seed '4' of integers >= 0") from None
    if not seeds or min(seeds) < 0 or len(set(seeds)) != len(seeds):
        raise UsageError(f"{flag} {text!r}: need at least one seed, all distinct and >= 0")
    return seeds
