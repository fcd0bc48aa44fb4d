"""Command-line words as argparse should see them: option values that start with a minus."""

from __future__ import annotations

import re
from collections.abc import Sequence

_NUMBER_LIST = re.compile(r"^-[0-9.]+(?:[eE][-+]?[0-9]+)?(?:,[-+]?[0-9.]+(?:[eE][-+]?[0-9]+)?)+$")


def join_option_values(argv: Sequence[str]) -> list[str]:
    """``--target -35.3,149.2`` as ``--target=-35.3,149.2``: argparse takes a word that starts with
    a minus for an option unless it is a single number, and ArduPilot's default SITL home is in the
    southern hemisphere. A comma-separated list of numbers is never an option."""
    out: list[str] = []
    for word in argv:
        if _NUMBER_LIST.match(word) and out and out[-1].startswith("--") and "=" not in out[-1]:
            out[-1] = f"{out[-1]}={word}"
        else:
            out.append(word)
    return out
