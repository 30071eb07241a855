"""Argument helpers and the usage error that every command group shares."""
from __future__ import annotations

import argparse
import os


class UsageError(ValueError):
    """Bad command-line input that argparse cannot see (a missing file, say)."""


def positive_int(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {value}")
    return value


def csv_list(text: str) -> list[str]:
    items = [t.strip() for t in text.split(",") if t.strip()]
    if not items:
        raise argparse.ArgumentTypeError("must name at least one item")
    return items


def add_jobs(p: argparse.ArgumentParser) -> None:
    p.add_argument("--jobs", type=positive_int, default=os.cpu_count() or 1, help="worker processes (default: all cores)")


def add_json(p: argparse.ArgumentParser) -> None:
    p.add_argument("--json", action="store_true", help="print one JSON object and nothing else on stdout")
