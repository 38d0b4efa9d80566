"""``armctl.sweep``: a sweep file run into its folder by the same code as ``armctl sweep``, returned as a table."""

import csv
import os

import numpy as np

from . import _armctl


def _table(path):
    """``results.csv`` as a pandas DataFrame when pandas is installed, else a dict of columns (numpy float arrays
    for numeric columns, lists of strings for the others)."""
    try:
        import pandas as pd
    except ImportError:
        pd = None
    if pd is not None:
        return pd.read_csv(path, keep_default_na=False, na_values=[""])
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    header, body = rows[0], rows[1:]
    out = {}
    for k, name in enumerate(header):
        col = [r[k] for r in body]
        try:
            out[name] = np.array([float(x) if x != "" else np.nan for x in col])
        except ValueError:
            out[name] = col
    return out


def _progress_bar(enabled):
    if enabled is False:
        return None, None
    try:
        from tqdm.auto import tqdm
    except ImportError:
        if enabled:
            raise ImportError("progress=True needs tqdm (pip install tqdm)") from None
        return None, None
    bar = tqdm(total=0, unit="run", desc="sweep")

    def update(done, todo):
        if bar.total != todo:
            bar.total = todo
        bar.n = done
        bar.refresh()

    return bar, update


def sweep(path, out=None, threads=None, resume=False, shard=None, figures=True, progress=None):
    """Runs the sweep file ``path`` (the format of ``armctl sweep``) into ``out`` (default
    ``out/sweeps/<sweep name>``) on ``threads`` worker threads (default: every core), and returns its results table
    (``results.csv``: one row per run, the axis values, status, reason and metrics) as a pandas DataFrame when
    pandas is installed, else a dict of columns. The folder is the one ``armctl sweep`` writes (journal, table,
    figures unless ``figures=False``, report, ``sweep.json``); ``resume=True`` continues an interrupted one,
    ``shard="K/N"`` runs one part. ``progress``: a tqdm bar when tqdm is installed (``None``, the default), always
    (``True``) or never (``False``). A DataFrame carries the folder's ``sweep.json`` in ``attrs["sweep"]``;
    ``armctl.sweep_manifest(out)`` reads it from any sweep folder.

    Raises ``ScenarioError`` for an invalid sweep file and ``OutputError`` when the folder holds another sweep (or
    this one and ``resume`` is false), is a symbolic link or is in use by another armctl command."""
    bar, update = _progress_bar(progress)
    try:
        results, manifest = _armctl._sweep(
            os.fspath(path),
            None if out is None else os.fspath(out),
            threads,
            resume,
            shard,
            figures,
            update,
        )
    finally:
        if bar is not None:
            bar.close()
    table = _table(results)
    if hasattr(table, "attrs"):
        table.attrs["sweep"] = manifest
    return table


def sweep_manifest(out):
    """The ``sweep.json`` of the sweep folder ``out`` as a dict (name, fingerprint, state, summary, axes)."""
    import json

    with open(os.path.join(os.fspath(out), "sweep.json")) as f:
        return json.load(f)
