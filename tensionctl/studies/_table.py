"""The sweep's tables on disk: Parquet through pyarrow (typed, compressed, read back exactly)
and CSV for a spreadsheet; in memory a mapping of column name to numpy array."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Sequence

import numpy as np

__all__ = ["write_parquet", "read_parquet", "concat_parquet", "write_csv"]


def _arrow(columns: dict[str, Sequence[Any]]):
    import pyarrow as pa

    return pa.table({name: pa.array(list(values)) for name, values in columns.items()})


def write_parquet(path: str | os.PathLike[str], columns: dict[str, Sequence[Any]]) -> None:
    """Write ``columns`` (name -> values, all of one length) as a Parquet file."""
    import pyarrow.parquet as pq

    pq.write_table(_arrow(columns), os.fspath(path))


def read_parquet(path: str | os.PathLike[str]) -> dict[str, np.ndarray]:
    """A Parquet file's columns as numpy arrays."""
    import pyarrow.parquet as pq

    t = pq.read_table(os.fspath(path))
    return {name: t.column(name).to_numpy(zero_copy_only=False) for name in t.column_names}


def concat_parquet(paths: Sequence[Path], columns: Sequence[str]) -> dict[str, np.ndarray]:
    """The rows of several Parquet files of the same ``columns``, in file order."""
    parts = [read_parquet(p) for p in paths]
    if not parts:
        return {c: np.array([]) for c in columns}
    return {c: np.concatenate([p[c] for p in parts]) for c in columns}


def write_csv(path: str | os.PathLike[str], table: dict[str, np.ndarray]) -> None:
    """Write ``table`` as CSV (floats with repr precision: the file reads back to the same numbers)."""
    import csv

    names = list(table)
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(names)
        w.writerows(zip(*(_csv_cells(np.asarray(table[c])) for c in names)))


def _csv_cells(col: np.ndarray) -> list:
    """A column's CSV cells, a column at a time: floats as their repr, integers and booleans as
    integers, anything else (an object column) value by value the same way."""
    if col.dtype.kind == "f":
        return [repr(v) for v in col.tolist()]
    if col.dtype.kind in "iub":
        return [int(v) for v in col.tolist()]
    return [repr(float(v)) if isinstance(v, (float, np.floating)) else
            (int(v) if isinstance(v, (np.integer, np.bool_, bool)) else v) for v in col]
