"""Argument types shared by the scripts' command lines: a bad value fails in argparse, naming the flag."""

from __future__ import annotations

import argparse


def positive_int(text: str) -> int:
    """An integer >= 1 (a count of steps, rounds, iterations, env copies)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {value}")
    return value


def known_env_id(text: str) -> str:
    """An env id the registry builds (:func:`~sb3_ma3po.envs.registry.check_env_id`: an unknown id, MaMuJoCo
    scenario or partition fails here with the registry's list of the known ones)."""
    from sb3_ma3po.envs.registry import check_env_id

    try:
        check_env_id(text)
    except ValueError as error:
        raise argparse.ArgumentTypeError(str(error)) from None
    return text
