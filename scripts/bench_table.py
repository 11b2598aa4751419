#!/usr/bin/env python3
"""Prints the criterion medians of the last run as README's table: one row per group and
contender, with the ratio of each contender's median to the group's first contender."""
import json
import pathlib
import sys

root = pathlib.Path(__file__).resolve().parent.parent / "target" / "criterion"
ORDER = ["dense", "dense_warm", "dense_factored", "generated", "clarabel", "generic_clarabel", "osqp", "osqp_warm", "open", "open_shift"]


def fmt(ns):
    return f"{ns / 1000:.2f} us" if ns >= 1000 else f"{ns:.0f} ns"


groups = sys.argv[1:] or sorted(p.name for p in root.iterdir() if p.is_dir() and p.name != "report")
print("| group | contender | median | vs first | operations | operations per ns |")
print("| --- | --- | --- | --- | --- | --- |")
for group in groups:
    medians = {}
    for est in (root / group).glob("*/new/estimates.json"):
        medians[est.parent.parent.name] = json.loads(est.read_text())["median"]["point_estimate"]
    names = sorted(medians, key=lambda n: ORDER.index(n) if n in ORDER else len(ORDER))
    if not names:
        continue
    base = medians[names[0]]
    ops_file = root / group / "operations.json"
    operations = json.loads(ops_file.read_text()) if ops_file.exists() else {}
    for name in names:
        ops = operations.get(name)
        ops_cells = f"{ops:,.0f} | {ops / medians[name]:.2f}" if ops else " | "
        print(f"| {group} | {name} | {fmt(medians[name])} | {medians[name] / base:.1f}x | {ops_cells} |")
