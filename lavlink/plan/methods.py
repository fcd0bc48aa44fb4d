"""The planning methods' names: what a scenario file, the bridge config and the CLI may ask for.

Kept apart from the planner so that reading a setting needs no optimiser (nor numba) loaded."""

from __future__ import annotations

METHODS: tuple[str, ...] = ("efwa-pk", "efwa", "facpso", "dp")
