"""The calibration store: every finished run with its estimates, in SQLite (WAL, transactions).

One row per run, grouped by what makes runs comparable (task, material, tool
diameter and teeth, spindle speed). A twin writes each finished run in one
transaction, so a restart — or a ``kill -9`` in the middle of a run — finds every
finished run intact, and the recommendation picks up where it left off.
"""

from __future__ import annotations

import json
import math
import os
import sqlite3
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from .errors import TwinError

SCHEMA_VERSION = 1

_SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS runs (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    created REAL NOT NULL,
    task TEXT NOT NULL,
    material TEXT NOT NULL,
    rpm REAL NOT NULL,
    teeth INTEGER NOT NULL,
    diameter REAL NOT NULL,
    robot TEXT NOT NULL,
    feed_rate REAL NOT NULL,
    effective_mass REAL NOT NULL,
    effective_mass_std REAL NOT NULL,
    effective_inertia REAL NOT NULL,
    effective_inertia_std REAL NOT NULL,
    linear_impulse REAL NOT NULL,
    angular_impulse REAL NOT NULL,
    mean_force REAL NOT NULL,
    mean_torque REAL NOT NULL,
    chip_windows INTEGER NOT NULL,
    source TEXT NOT NULL,
    extra TEXT NOT NULL DEFAULT '{}'
);
CREATE INDEX IF NOT EXISTS runs_group ON runs (task, material, rpm, teeth, diameter);
"""


class StoreError(TwinError):
    """The calibration store cannot be opened, read or written (path and cause in the message)."""


@dataclass(frozen=True)
class GroupKey:
    """What makes runs comparable."""

    task: str
    material: str
    rpm: float
    teeth: int
    diameter: float


@dataclass(frozen=True)
class StoredRun:
    """One finished run (SI units)."""

    task: str
    material: str
    rpm: float
    teeth: int
    diameter: float
    robot: str
    feed_rate: float
    effective_mass: float
    effective_mass_std: float
    effective_inertia: float
    effective_inertia_std: float
    linear_impulse: float
    angular_impulse: float
    mean_force: float
    mean_torque: float
    chip_windows: int
    source: str = "live"
    extra: str = "{}"
    created: float = 0.0
    id: int | None = None

    @property
    def group(self) -> GroupKey:
        """The run's group."""
        return GroupKey(self.task, self.material, self.rpm, self.teeth, self.diameter)


_COLUMNS = [f for f in StoredRun.__dataclass_fields__ if f != "id"]


class CalibrationStore:
    """A SQLite calibration store at ``path`` (":memory:" for a throw-away one).

    Raises StoreError when the file is not a usable SQLite database (corrupt, not
    SQLite, locked by another writer, unwritable location). Every write is one
    transaction; the journal is WAL so readers never block the writer.
    """

    def __init__(self, path: str | os.PathLike[str], *, timeout: float = 0.5) -> None:
        self.path = str(path)
        if self.path != ":memory:":
            parent = Path(self.path).expanduser().parent
            try:
                parent.mkdir(parents=True, exist_ok=True)
            except OSError as exc:
                raise StoreError(f"calibration store {self.path}: cannot create {parent}: {exc.strerror}") from None
        try:
            self._db = sqlite3.connect(self.path, timeout=timeout, isolation_level=None)
        except sqlite3.Error as exc:
            raise StoreError(f"calibration store {self.path}: {self._why(exc)}") from None
        try:
            # Read-only checks first: a file that is not a sound SQLite database is refused
            # before anything is written to it.
            if self.path != ":memory:" and os.path.getsize(self.path) > 0:
                verdict = [str(r[0]) for r in self._db.execute("PRAGMA quick_check").fetchall()]
                if verdict != ["ok"]:
                    raise StoreError(
                        f"calibration store {self.path}: corrupt ({'; '.join(verdict[:3])}); left untouched"
                    )
                tables = {r[0] for r in self._db.execute("SELECT name FROM sqlite_master WHERE type='table'")}
                if tables and "runs" not in tables:
                    raise StoreError(
                        f"calibration store {self.path}: a SQLite database of something else (tables "
                        f"{', '.join(sorted(tables))}); left untouched"
                    )
            self._db.execute("PRAGMA journal_mode=WAL")
            self._db.execute("PRAGMA synchronous=FULL")
            with self._transaction():
                for stmt in filter(None, (s.strip() for s in _SCHEMA.split(";"))):
                    self._db.execute(stmt)
                self._db.execute(
                    "INSERT OR IGNORE INTO meta (key, value) VALUES ('schema_version', ?)", (str(SCHEMA_VERSION),)
                )
            self._check()
        except StoreError:
            self._db.close()
            raise
        except sqlite3.Error as exc:
            self._db.close()
            raise StoreError(f"calibration store {self.path}: {self._why(exc)}") from None
        except OSError as exc:
            self._db.close()
            raise StoreError(f"calibration store {self.path}: {exc.strerror or exc}") from None

    @staticmethod
    def _why(exc: sqlite3.Error) -> str:
        text = str(exc)
        if "not a database" in text or "malformed" in text:
            return f"not a usable SQLite database ({text})"
        if "locked" in text or "busy" in text:
            return f"locked by another process ({text})"
        if "readonly" in text or "unable to open" in text:
            return f"cannot be written ({text})"
        if "full" in text:
            return f"no space left ({text})"
        return text

    def _check(self) -> None:
        row = self._db.execute("SELECT value FROM meta WHERE key='schema_version'").fetchone()
        if row is None or int(row[0]) != SCHEMA_VERSION:
            raise StoreError(f"calibration store {self.path}: schema version {row and row[0]} is not {SCHEMA_VERSION}")
        cols = {r[1] for r in self._db.execute("PRAGMA table_info(runs)")}
        missing = set(_COLUMNS) - cols
        if missing:
            raise StoreError(f"calibration store {self.path}: table runs lacks columns {sorted(missing)}")

    @contextmanager
    def _transaction(self) -> Iterator[None]:
        self._db.execute("BEGIN IMMEDIATE")
        try:
            yield
        except BaseException:
            if self._db.in_transaction:  # SQLite rolls back by itself on some errors (SQLITE_FULL)
                self._db.execute("ROLLBACK")
            raise
        else:
            self._db.execute("COMMIT")

    def add(self, run: StoredRun) -> int:
        """Write one finished run in one transaction; return its id."""
        values = asdict(run)
        values.pop("id")
        values["created"] = values["created"] or time.time()
        placeholders = ", ".join("?" for _ in _COLUMNS)
        try:
            with self._transaction():
                cur = self._db.execute(
                    f"INSERT INTO runs ({', '.join(_COLUMNS)}) VALUES ({placeholders})",
                    [values[c] for c in _COLUMNS],
                )
        except sqlite3.Error as exc:
            raise StoreError(f"calibration store {self.path}: cannot write the run: {self._why(exc)}") from None
        return int(cur.lastrowid or 0)

    def runs(self, group: GroupKey | None = None) -> list[StoredRun]:
        """Finished runs, oldest first (of one group if given)."""
        query = f"SELECT id, {', '.join(_COLUMNS)} FROM runs"
        args: Sequence[Any] = ()
        if group is not None:
            query += " WHERE task=? AND material=? AND abs(rpm-?)<1e-6 AND teeth=? AND abs(diameter-?)<1e-9"
            args = (group.task, group.material, group.rpm, group.teeth, group.diameter)
        try:
            rows = self._db.execute(query + " ORDER BY id", args).fetchall()
        except sqlite3.Error as exc:
            raise StoreError(f"calibration store {self.path}: cannot read: {self._why(exc)}") from None
        return [StoredRun(id=r[0], **dict(zip(_COLUMNS, r[1:], strict=True))) for r in rows]

    def count(self) -> int:
        """Number of stored runs."""
        try:
            return int(self._db.execute("SELECT count(*) FROM runs").fetchone()[0])
        except sqlite3.Error as exc:
            raise StoreError(f"calibration store {self.path}: cannot read: {self._why(exc)}") from None

    def clear(self, group: GroupKey | None = None) -> int:
        """Delete the runs (of one group); return how many."""
        where, args = "", ()
        if group is not None:
            where = " WHERE task=? AND material=? AND abs(rpm-?)<1e-6 AND teeth=? AND abs(diameter-?)<1e-9"
            args = (group.task, group.material, group.rpm, group.teeth, group.diameter)  # type: ignore[assignment]
        try:
            with self._transaction():
                cur = self._db.execute("DELETE FROM runs" + where, args)
        except sqlite3.Error as exc:
            raise StoreError(f"calibration store {self.path}: cannot delete: {self._why(exc)}") from None
        return int(cur.rowcount)

    def close(self) -> None:
        """Close the database."""
        try:
            self._db.close()
        except sqlite3.Error:
            pass

    def __enter__(self) -> CalibrationStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def extra_json(**values: Any) -> str:
    """Extra per-run facts as a compact JSON string (non-finite floats become null)."""
    clean = {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in values.items()}
    return json.dumps(clean, allow_nan=False, default=str)
