"""The results file: one Parquet row per variant, written as results arrive.

Rows go out in batches, each batch a complete Parquet file of its own under
<output>.parts/ (written to a temporary name, then renamed), so a sweep killed at any moment
leaves every batch it wrote readable. At the end the batches and any earlier output merge,
sorted by variant, into <output>; --resume reads them all back and plans only what is
missing. The spec, and its fingerprint, ride in the file's metadata."""

from __future__ import annotations

import json
import os
import time
import uuid
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from .spec import Sweep, Variant
from .variant import METRIC_COLUMNS

FLUSH_PERIOD = 5.0  # s: a batch goes out at least this often while rows arrive
META_KEY = b"tandem.sweep"


class ResultsError(ValueError):
    """An output that cannot be written or resumed; the message says why."""


def _axis_type(values: tuple[Any, ...]) -> pa.DataType:
    if all(isinstance(v, bool) for v in values):
        return pa.bool_()
    if all(isinstance(v, int | float) and not isinstance(v, bool) for v in values):
        return pa.float64()
    return pa.string()  # text as it is; lists and objects as JSON


def _axis_cell(value: Any, kind: pa.DataType) -> Any:
    if kind == pa.string() and not isinstance(value, str):
        return json.dumps(value)
    return float(value) if kind == pa.float64() else value


def results_schema(sweep: Sweep) -> pa.Schema:
    axes = [
        pa.field(path, _axis_type(values)) for path, values in zip(sweep.paths, sweep.axis_values)
    ]
    text = [pa.field(name, pa.string()) for name in ("mode", "status", "failure_kind", "reason")]
    figures = [pa.field(name, pa.float64()) for name in METRIC_COLUMNS]
    tail = [pa.field("worker", pa.string()), pa.field("worker_time", pa.float64())]
    meta = {
        META_KEY: json.dumps(
            {
                "fingerprint": sweep.fingerprint,
                "variants": sweep.count,
                "spec": sweep.spec.model_dump(mode="json"),
            }
        ).encode()
    }
    fields = [pa.field("variant", pa.int64()), *axes, *text, *figures, *tail]
    return pa.schema([*fields, pa.field("run", pa.string())], metadata=meta)


class Results:
    """The rows of one sweep: those stored before (--resume) and those arriving now."""

    def __init__(self, output: Path, sweep: Sweep, resume: bool, batch: int = 64):
        self.output, self.sweep, self.batch = output, sweep, batch
        self.parts = output.with_name(output.name + ".parts")
        self.schema = results_schema(sweep)
        self.run = uuid.uuid4().hex[:12]
        self.pending: list[dict[str, Any]] = []
        self.last_flush = time.monotonic()
        self.sequence = 0
        if not resume and (output.exists() or self.parts.exists()):
            raise ResultsError(f"{output} exists: --resume completes it; remove it to start again")
        self.done = self._stored_variants() if resume else set()

    def _stored_files(self) -> list[Path]:
        files = sorted(self.parts.glob("*.parquet")) if self.parts.is_dir() else []
        return ([self.output] if self.output.is_file() else []) + files

    def _stored_variants(self) -> set[int]:
        done: set[int] = set()
        for file in self._stored_files():
            try:
                schema = pq.read_schema(file)
            except (OSError, pa.ArrowInvalid) as error:
                raise ResultsError(f"{file}: not a readable Parquet file ({error})") from None
            stored = json.loads((schema.metadata or {}).get(META_KEY, b"{}"))
            if stored.get("fingerprint") != self.sweep.fingerprint:
                raise ResultsError(
                    f"{file} holds another spec's results: --resume needs the same spec"
                )
            done.update(pq.read_table(file, columns=["variant"]).column("variant").to_pylist())
        return done

    def missing(self) -> list[Variant]:
        return [v for v in self.sweep.variants() if v.index not in self.done]

    def add(self, variant: Variant, row: dict[str, Any]) -> None:
        cells = {"variant": variant.index, "mode": variant.mode, "run": self.run, **row}
        for field, value in zip(self.schema.names[1:], variant.values):
            cells[field] = _axis_cell(value, self.schema.field(field).type)
        self.pending.append(cells)
        self.done.add(variant.index)
        if len(self.pending) >= self.batch or time.monotonic() - self.last_flush >= FLUSH_PERIOD:
            self.flush()

    def flush(self) -> None:
        """The pending rows out as one batch file."""
        self.last_flush = time.monotonic()
        if not self.pending:
            return
        self.parts.mkdir(parents=True, exist_ok=True)
        table = pa.Table.from_pylist(self.pending, schema=self.schema)
        name = f"{self.run}-{self.sequence:06d}.parquet"
        temporary = self.parts / (name + ".tmp")
        pq.write_table(table, temporary)
        with open(temporary, "rb") as written:
            os.fsync(written.fileno())
        temporary.rename(self.parts / name)
        self.sequence += 1
        self.pending = []

    def finish(self) -> pa.Table:
        """Every stored row merged into the output, sorted by variant; the batches removed."""
        self.flush()
        files = self._stored_files()
        tables = [pq.read_table(file, schema=self.schema) for file in files]
        table = pa.concat_tables(tables) if tables else self.schema.empty_table()
        # A batch merged before a crash and still on disk: one row per variant all the same.
        _, first = np.unique(table.column("variant").to_numpy(), return_index=True)
        table = table.take(first).replace_schema_metadata(self.schema.metadata)
        temporary = self.output.with_name(self.output.name + ".tmp")
        pq.write_table(table, temporary)
        temporary.replace(self.output)
        for file in files:
            if file != self.output:
                file.unlink()
        for leftover in self.parts.glob("*.tmp") if self.parts.is_dir() else []:
            leftover.unlink()
        if self.parts.is_dir():
            self.parts.rmdir()
        return table
