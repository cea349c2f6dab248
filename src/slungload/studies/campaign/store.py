"""Storing a campaign's results: the runs table as Parquet parts, the plan, text files.

The runs table lives in ``out/runs/part-*.parquet``: rows are buffered in the client
(:class:`RowSink`) and appended as new parts, each written whole and renamed in, so a
crash loses at most the rows not yet flushed and never leaves a partial part. Reading
(:func:`read_runs`) keeps the latest row per ``run_id``, which is how a campaign resumes:
the runs stored ``ok`` (and ``failed``, unless retried) are not run again.
"""

from __future__ import annotations

import os
import sys
import time
import uuid
from pathlib import Path

from slungload.studies.campaign.columns import ID_COLUMNS, RESERVED, RESULT_COLUMNS
from slungload.studies.campaign.plan import RunTask
from slungload.studies.campaign.spec import CampaignSpec

__all__ = ["RowSink", "RunStore", "arrow_schema", "read_runs", "write_plan", "write_text"]

_FLUSH_ROWS = 64


def arrow_schema(spec: CampaignSpec, tasks: list[RunTask]):
    import pyarrow as pa

    fields = [("run_id", pa.string()), ("index", pa.int64()), ("point", pa.int64()),
              ("replicate", pa.int64()), ("controller", pa.string()), ("seed", pa.int64()),
              ("status", pa.string()), ("error", pa.string())]  # fmt: skip
    for col in spec.param_columns:
        values = [t.params[col] for t in tasks[:: max(1, len(spec.controllers) * len(spec.seeds))]]
        if all(isinstance(v, bool) for v in values):
            fields.append((col, pa.bool_()))
        elif all(isinstance(v, float) for v in values):
            fields.append((col, pa.float64()))
        else:
            fields.append((col, pa.string()))
    for col in RESULT_COLUMNS:
        fields.append((col, pa.bool_() if col == "completed" else pa.float64()))
    return pa.schema(fields)


class RunStore:
    """The runs table: Parquet parts in ``out/runs``, each written whole and renamed in."""

    def __init__(self, directory: Path, schema=None) -> None:
        self.directory = Path(directory)
        self.schema = schema
        self._count = 0

    def parts(self) -> list[Path]:
        if not self.directory.is_dir():
            return []
        return sorted(self.directory.glob("part-*.parquet"))

    def _arrow(self):
        """Every stored row, the latest per run_id (a pyarrow Table, file order), or None."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        tables = [t for t in (pq.read_table(p) for p in self.parts()) if t.num_rows]
        if not tables:
            return None
        table = tables[0] if len(tables) == 1 else pa.concat_tables(
            tables, promote_options="permissive")
        ids = table.column("run_id").to_pylist()
        last = {rid: i for i, rid in enumerate(ids)}
        if len(last) < len(ids):
            table = table.take(sorted(last.values()))
        return table

    def read(self):
        """Every stored row, the latest per run_id (pandas DataFrame, file order)."""
        import pandas as pd

        table = self._arrow()
        if table is None:
            return pd.DataFrame({c: pd.Series(dtype=object) for c in ID_COLUMNS})
        return table.to_pandas()

    def append(self, rows: list[dict]) -> Path | None:
        if not rows:
            return None
        import pyarrow as pa

        return self._write(pa.Table.from_pylist(rows, schema=self.schema))

    def _write(self, table) -> Path:
        import pyarrow.parquet as pq

        self.directory.mkdir(parents=True, exist_ok=True)
        self._count += 1
        name = f"part-{time.time_ns():020d}-{os.getpid()}-{self._count:05d}.parquet"
        tmp = self.directory / f".{name}.{uuid.uuid4().hex}.tmp"
        pq.write_table(table, tmp)
        final = self.directory / name
        os.replace(tmp, final)
        return final

    def compact(self) -> None:
        """Rewrite the parts as one (the latest row per run), then drop the old parts
        (a crash in between leaves duplicates, which reading resolves)."""
        old = self.parts()
        if len(old) <= 1:
            return
        self._write(self._arrow())
        for p in old:
            p.unlink(missing_ok=True)


def read_runs(out: str | Path):
    """The runs table stored in a campaign's ``out`` directory (latest row per run),
    sorted by run_id (pandas DataFrame)."""
    df = RunStore(Path(out) / "runs").read()
    return df.sort_values("run_id", kind="stable").reset_index(drop=True)


class RowSink:
    """Collects rows in the client: buffers, flushes to the store, counts, reports."""

    def __init__(self, store: RunStore, total: int, *, progress, name: str,
                 on_result=None, flush_every_s: float = 2.0) -> None:  # fmt: skip
        self.store = store
        self.buffer: list[dict] = []
        self.flush_every_s = flush_every_s
        self.last_flush = time.monotonic()
        self.done = 0
        self.failed = 0
        self.on_result = on_result
        self.bar = None
        if progress is not False and total:
            from tqdm.auto import tqdm

            self.bar = tqdm(total=total, desc=name, unit="run", file=sys.stderr,
                            disable=None if progress is None else False, dynamic_ncols=True,
                            smoothing=0.1)  # fmt: skip
            self.bar.set_postfix(failed=0)

    def __call__(self, row: dict) -> None:
        self.buffer.append(row)
        self.done += 1
        if row["status"] != "ok":
            self.failed += 1
        if self.bar is not None:
            self.bar.update(1)
            if row["status"] != "ok":
                self.bar.set_postfix(failed=self.failed)
        now = time.monotonic()
        if len(self.buffer) >= _FLUSH_ROWS or now - self.last_flush >= self.flush_every_s:
            self.flush()
        if self.on_result is not None:
            self.on_result(row)

    def flush(self) -> None:
        rows, self.buffer = self.buffer, []
        self.store.append(rows)
        self.last_flush = time.monotonic()

    def close(self) -> None:
        try:
            self.flush()
        finally:
            if self.bar is not None:
                self.bar.close()


def write_text(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex}.tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)


def write_plan(path: Path, tasks: list[RunTask], schema) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    names = ["run_id", "index", "point", "replicate", "controller", "seed"]
    cols = names + [f.name for f in schema if f.name not in RESERVED]
    rows = [{"run_id": t.run_id, "index": t.index, "point": t.point, "replicate": t.replicate,
             "controller": t.controller.name, "seed": t.seed, **t.params} for t in tasks]
    table = pa.Table.from_pylist(rows, schema=pa.schema([schema.field(c) for c in cols]))
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex}.tmp")
    pq.write_table(table, tmp)
    os.replace(tmp, path)
