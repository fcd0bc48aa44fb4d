"""Writing benchmark rows: ``results.json`` (machine-readable) and ``results.md`` (a table)."""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any


def _cell(value: Any) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        if math.isnan(value):
            return "-"
        if value != 0 and (abs(value) >= 1e5 or abs(value) < 1e-3):
            return f"{value:.3g}"
        return f"{value:.4g}" if abs(value) < 10 else f"{value:.5g}"
    return str(value)


def markdown_table(rows: Sequence[dict[str, Any]], columns: Sequence[str]) -> str:
    """A GitHub-flavoured markdown table of ``rows`` restricted to ``columns``."""
    lines = ["| " + " | ".join(columns) + " |", "|" + "|".join("---" for _ in columns) + "|"]
    for row in rows:
        lines.append("| " + " | ".join(_cell(row.get(c)) for c in columns) + " |")
    return "\n".join(lines)


def write_results(out: Path, rows: Sequence[dict[str, Any]], markdown: str) -> None:
    """Write (or extend) ``results.json`` and ``results.md`` in ``out``.

    Rows and sections of the same experiment replace the earlier ones, so ``bench all`` and single
    runs agree.
    """
    out.mkdir(parents=True, exist_ok=True)
    path = out / "results.json"
    experiments = {r["experiment"] for r in rows}
    kept: list[dict[str, Any]] = []
    if path.exists():
        try:
            kept = [r for r in json.loads(path.read_text()) if r.get("experiment") not in experiments]
        except (json.JSONDecodeError, AttributeError, TypeError):
            kept = []
    path.write_text(json.dumps(kept + list(rows), indent=1, default=float) + "\n")
    # results.md: one "## <experiment>" section per experiment, replaced when it runs again
    md = out / "results.md"
    sections = [sec for sec in (md.read_text().split("\n## ") if md.exists() else []) if sec.strip()]
    sections = [sec if sec.startswith("## ") else "## " + sec for sec in sections]
    sections = [sec for sec in sections if sec[3:].split(":")[0].strip() not in experiments]
    sections.append(markdown.strip())
    md.write_text("\n\n".join(sec.strip() for sec in sections) + "\n")

