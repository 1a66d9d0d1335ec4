"""The sweep's table written a column at a time and its worst points sorted on arrays give the
same bytes and the same order as the row-by-row forms they replaced (kept here as references),
on a table with ties, nan, ±inf, the smallest floats, every status, booleans and quoted text."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from tensionctl.studies._table import write_csv
from tensionctl.studies.montecarlo_summary import worst_order


def _csv_by_rows(path: Path, table: dict) -> None:
    names = list(table)
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(names)
        for k in range(len(table[names[0]])):
            w.writerow([repr(float(v)) if isinstance(v, (float, np.floating)) else
                        (int(v) if isinstance(v, (np.integer, np.bool_)) else v) for v in (table[c][k] for c in names)])


def _order_by_rows(table: dict, metric: str) -> list[int]:
    rank = {"invalid": 3, "diverged": 2, "slack": 1}
    return sorted(range(len(table["status"])),
                  key=lambda i: (-rank.get(str(table["status"][i]), 0), bool(table["meets_requirements"][i]),
                                 -np.nan_to_num(float(table[metric][i]), nan=np.inf)))


def _table(n: int = 3000) -> dict:
    rng = np.random.default_rng(2)
    x = rng.choice([0.1, 0.2, np.nan, np.inf, -np.inf, 5e-324, 3.0, 0.0, -0.0], n) * rng.choice([1.0, 1.5], n)
    return {"sample": np.arange(n), "x": x, "flag": rng.random(n) < 0.3,
            "status": np.array(rng.choice(["ok", "slack", "diverged", "invalid"], n), object),
            "meets_requirements": rng.random(n) < 0.5,
            "failure": np.array(rng.choice(["", "overshoot 7 % > 6 %, settling", 'a "quoted" one'], n), object)}


def test_the_csv_is_the_same_bytes(tmp_path: Path):
    t = _table()
    _csv_by_rows(tmp_path / "rows.csv", t)
    write_csv(tmp_path / "columns.csv", t)
    assert (tmp_path / "columns.csv").read_bytes() == (tmp_path / "rows.csv").read_bytes()


def test_the_worst_order_is_the_same():
    t = _table()
    assert worst_order(t, "x") == _order_by_rows(t, "x")
    assert worst_order(t, "sample") == _order_by_rows(t, "sample")
