"""What a cell file keeps when a run adds methods to a finished cell."""
from __future__ import annotations

from mortar_bench.harness.results import to_store

FAILED_CF = {"methods": ["mortar-cf"], "reason": "branch predictor: degenerate", "code_version": "x",
             "code_digest": "y", "machine": {}}


def _cell(methods: list[str], status: str = "done", **extra) -> dict:
    return {"status": status, "config": {"methods": methods}, "methods": dict.fromkeys(methods, {}),
            "code_version": "x", "code_digest": "y", "machine": {}, **extra}


def test_a_failed_extension_keeps_the_finished_cell_and_notes_why():
    earlier = _cell(["none", "mortar"])
    kept = to_store(_cell(["none", "mortar", "mortar-cf"], "failed", reason="degenerate"), earlier)
    assert kept["methods"] == earlier["methods"]
    assert [(f["methods"], f["reason"]) for f in kept["failed_extensions"]] == [(["mortar-cf"], "degenerate")]


def test_adding_another_method_keeps_the_note_of_a_method_still_missing():
    earlier = _cell(["none", "mortar"], failed_extensions=[FAILED_CF])
    stored = to_store(_cell(["none", "mortar", "co100"]), earlier)
    assert set(stored["methods"]) == {"none", "mortar", "co100"}
    assert stored["failed_extensions"] == [FAILED_CF]


def test_measuring_the_method_that_failed_drops_its_note():
    earlier = _cell(["none", "mortar"], failed_extensions=[FAILED_CF])
    stored = to_store(_cell(["none", "mortar", "mortar-cf"]), earlier)
    assert "failed_extensions" not in stored
