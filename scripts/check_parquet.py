#!/usr/bin/env python3
"""Checks a sweep's results.parquet against its results.csv: same columns, rows and values, typed columns.

Usage: check_parquet.py DIR   (DIR holds results.csv and results.parquet, from a build with --features parquet)
"""
import csv
import math
import sys

import pyarrow.parquet as pq


def main() -> int:
    d = sys.argv[1]
    table = pq.read_table(f"{d}/results.parquet")
    with open(f"{d}/results.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert table.num_rows == len(rows), (table.num_rows, len(rows))
    assert table.column_names == list(rows[0].keys()), "columns differ"
    assert str(table.schema.field("run_id").type) == "uint64"
    checked = 0
    for name in table.column_names:
        col = table.column(name).to_pylist()
        typ = str(table.schema.field(name).type)
        for r, v in zip(rows, col):
            cell = r[name]
            if typ == "double":
                if cell == "":
                    assert v is None, (name, cell, v)
                else:
                    x = float(cell)
                    assert (math.isnan(x) and math.isnan(v)) or x == v, (name, cell, v)
            elif typ == "uint64":
                assert (v is None and cell == "") or int(cell) == v, (name, cell, v)
            else:
                assert cell == v, (name, cell, v)
            checked += 1
    print(f"results.parquet matches results.csv: {table.num_rows} rows, {len(table.column_names)} columns, "
          f"{checked} cells")
    return 0


if __name__ == "__main__":
    sys.exit(main())
