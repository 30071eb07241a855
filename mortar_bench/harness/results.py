"""Cell result files: one JSON per cell, written atomically; reading them back for resuming,
the report and the CSV export."""
from __future__ import annotations

import csv
import io
import json
from pathlib import Path
from typing import Any, Iterable

from mortar_bench.harness.cell import CellConfig, CellResult
from mortar_bench.io import InputFileError, read_json, write_atomic

FORMAT = "mortar-bench cell"
_EXPECTED = "a cell result written by `mortar-bench run` or `mortar-bench sweep`"
_REMEDY = "Remake it with: mortar-bench run (or delete it and rerun the sweep)"


def cell_path(folder: str | Path, config: CellConfig) -> Path:
    return Path(folder) / f"{config.cell_id}.json"


def write_cell(folder: str | Path, result: CellResult, earlier: dict[str, Any] | None = None) -> Path:
    """Store ``result`` (see :func:`to_store` for what a failed extension of ``earlier`` keeps)."""
    return write_result(folder, result.config, result.to_json(), earlier)


def write_result(folder: str | Path, config: CellConfig, result: dict[str, Any],
                 earlier: dict[str, Any] | None = None) -> Path:
    return write_atomic(cell_path(folder, config), json.dumps(to_store(result, earlier)) + "\n")


def to_store(result: dict[str, Any], earlier: dict[str, Any] | None) -> dict[str, Any]:
    """What the cell file keeps after a run: its result, except that a run which failed while
    adding methods to ``earlier`` (the cell's finished result) keeps ``earlier`` and notes the
    failure under ``failed_extensions``, so that adding a method can never destroy what a
    cell has; a sweep still counts it as failed and a rerun tries again. ``earlier`` comes
    from :func:`stored`, which returns finished results only. A run that succeeds keeps the
    notes of earlier failures whose methods the cell still lacks: adding one method must not
    erase why another one is missing."""
    if earlier is None:
        return result
    if result["status"] == "done":
        pending = [f for f in earlier.get("failed_extensions", []) if not set(f["methods"]) <= set(result["methods"])]
        return {**result, "failed_extensions": pending} if pending else result
    note = {"methods": [m for m in result["config"]["methods"] if m not in earlier["methods"]],
            "reason": result["reason"], **{k: result[k] for k in ("code_version", "code_digest", "machine")}}
    return {**earlier, "failed_extensions": [*earlier.get("failed_extensions", []), note]}


def read_cell(path: str | Path) -> dict[str, Any]:
    data = read_json(path, _EXPECTED, _REMEDY, keys=("format", "config", "status", "methods"))
    if data["format"] != FORMAT:
        raise InputFileError(path, f"a {data['format']!r} file, not a cell result", _EXPECTED, _REMEDY)
    return data


def stored(folder: str | Path, config: CellConfig) -> dict[str, Any] | None:
    """The stored result of ``config``'s cell if it is done, with whatever methods it has."""
    path = cell_path(folder, config)
    if not path.exists():
        return None
    data = read_cell(path)
    return data if data["status"] == "done" else None


def covers(data: dict[str, Any] | None, config: CellConfig) -> bool:
    """Whether a stored result (from :func:`stored`) has every method ``config`` asks for,
    with any settings tuned on validation seeds chosen among today's candidates."""
    return data is not None and set(config.methods) <= set(data["methods"]) and not _tuned_elsewhere(data, config)


def _tuned_elsewhere(data: dict[str, Any], config: CellConfig) -> bool:
    """A method's stored settings were chosen among other candidates than today's (cell.TUNED):
    the cell is extended, which tunes again and re-runs what the new choice changes."""
    from mortar_bench.harness.cell import TUNED
    from mortar_bench.repairers import artefacts_needed

    needs = artefacts_needed([m for m in config.methods if m != "none"])
    for kind, (_, candidates) in TUNED.items():
        tried = data["pipeline"].get(kind, {}).get("validation", [])
        if kind in needs and [{k: t[k] for k in candidates[0]} for t in tried] != list(candidates):
            return True
    return False


def finished(folder: str | Path, config: CellConfig) -> dict[str, Any] | None:
    """The stored result of ``config`` if it is done and covers all its methods."""
    data = stored(folder, config)
    return data if covers(data, config) else None


def read_cells(folder: str | Path) -> list[dict[str, Any]]:
    return [read_cell(p) for p in sorted(Path(folder).glob("*.json"))]


CSV_FIELDS = ("cell_id", "backend", "task", "policy", "spec", "seed", "fault", "profile", "status", "method",
              "episodes", "success_rate", "ci_low", "ci_high", "gained", "lost", "p_value", "repair_rate",
              "policy_median_us", "repair_median_us", "repair_mean_us", "repair_p99_us", "mean_action_shift")


def csv_rows(cells: Iterable[dict[str, Any]]) -> list[dict[str, Any]]:
    rows = []
    for cell in cells:
        c = cell["config"]
        base = {"cell_id": cell["cell_id"], **{k: c[k] for k in ("backend", "task", "policy", "spec", "seed", "fault",
                                                                  "profile")}, "status": cell["status"]}
        for method, m in cell["methods"].items():
            vs = m.get("vs_none", {})
            rows.append({**base, "method": method, "episodes": m["episodes"], "success_rate": m["success_rate"],
                         "ci_low": m["success_ci95"][0], "ci_high": m["success_ci95"][1],
                         "gained": vs.get("gained", ""), "lost": vs.get("lost", ""), "p_value": vs.get("p_value", ""),
                         "repair_rate": m["repair_rate"], "policy_median_us": m["policy_time"]["median_us"],
                         "repair_median_us": m["repair_time"]["median_us"], "repair_mean_us": m["repair_time"]["mean_us"],
                         "repair_p99_us": m["repair_time"]["p99_us"],
                         # largest per-dimension move of a repaired action; blank for cells made before it was kept
                         "mean_action_shift": m.get("mean_action_shift", "")})
        if not cell["methods"]:
            rows.append(base)
    return rows


def write_csv(cells: Iterable[dict[str, Any]], path: str | Path) -> Path:
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=CSV_FIELDS, lineterminator="\n")
    writer.writeheader()
    writer.writerows(csv_rows(cells))
    return write_atomic(path, buffer.getvalue())
