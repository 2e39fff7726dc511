"""The results database: one SQLite row per evaluated episode.

Every worker process opens its own connection and writes its episodes as they
finish. WAL journaling lets those writers and any reader (``v2w leaderboard``
while an eval runs) proceed without "database is locked" errors; a busy timeout
covers the short exclusive moment of each commit.

An episode is identified by :data:`KEY_COLUMNS`. The unique index on them is
what makes kill-and-resume exact: a resumed run skips every recorded key, and a
second write of the same key (a re-queued episode, an orphaned worker finishing
after its parent died) is ignored instead of duplicated. Absent values use
sentinels (``factor=''``, ``variant=-1``) because SQLite treats NULLs as
distinct in a unique index.
"""

from __future__ import annotations

import hashlib
import os
import socket
import sqlite3
import time
from pathlib import Path
from typing import Iterable

SCHEMA_VERSION = 1
BUSY_TIMEOUT_MS = 60_000

KEY_COLUMNS = ("suite", "policy", "checkpoint_hash", "task_key", "trial", "factor", "variant", "seed")

# (name, SQL type); order is the table's column order.
COLUMNS: tuple[tuple[str, str], ...] = (
    ("suite", "TEXT NOT NULL"),  # suite name (suites/<name>.yaml)
    ("benchmark", "TEXT NOT NULL"),  # libero | libero-plus | metaworld
    ("task_suite", "TEXT NOT NULL"),  # spatial|object|goal|long, or the Meta-World set
    ("task_id", "INTEGER NOT NULL"),  # the paper's task id (-1 when a task is named only)
    ("task_name", "TEXT NOT NULL"),
    ("task_key", "TEXT NOT NULL"),  # "goal/3", "reach-v3": unique per task within a benchmark
    ("instruction", "TEXT NOT NULL DEFAULT ''"),
    ("trial", "INTEGER NOT NULL"),  # init-state index
    ("factor", "TEXT NOT NULL DEFAULT ''"),  # LIBERO-Plus perturbation factor, '' for none
    ("variant", "INTEGER NOT NULL DEFAULT -1"),  # index into the factor's catalog, -1 for none
    ("regime", "TEXT NOT NULL"),
    ("split", "TEXT NOT NULL DEFAULT ''"),
    ("is_novel", "INTEGER NOT NULL DEFAULT 0"),
    ("policy", "TEXT NOT NULL"),  # the label rows are reported under (default: policy name)
    ("policy_name", "TEXT NOT NULL"),  # registry name
    ("policy_args", "TEXT NOT NULL DEFAULT '{}'"),  # JSON
    ("checkpoint", "TEXT NOT NULL DEFAULT ''"),
    ("checkpoint_hash", "TEXT NOT NULL"),  # sha256 of the checkpoint contents, or 'none'
    ("seed", "INTEGER NOT NULL"),
    ("success", "INTEGER NOT NULL"),
    ("steps", "INTEGER NOT NULL"),
    ("act_calls", "INTEGER NOT NULL DEFAULT 0"),
    ("act_time_s", "REAL NOT NULL DEFAULT 0"),  # time spent inside policy.act
    ("wall_time_s", "REAL NOT NULL"),
    ("error", "TEXT"),  # NULL when the episode ran to its end
    ("error_type", "TEXT"),  # policy | chunk | timeout | env | worker
    ("video", "TEXT"),
    ("run_id", "TEXT NOT NULL"),
    ("worker", "TEXT NOT NULL DEFAULT ''"),  # host:pid
    ("started_at", "REAL NOT NULL"),  # unix time
    ("finished_at", "REAL NOT NULL"),
    # Added after schema 1; connect() adds them to older databases (ALTER TABLE ... ADD COLUMN).
    ("latency", "TEXT NOT NULL DEFAULT ''"),  # JSON: act_ms (p50/p95/max), remote: round_trip_ms, server_ms
    ("provenance", "TEXT NOT NULL DEFAULT ''"),  # JSON: versions, render and step settings (suites.provenance)
    # The benchmark's label of the variant catalog the episode ran on (LIBERO-Plus: official | procedural;
    # '' where a benchmark has none). Added after the first release: older databases get it on open.
    ("catalog", "TEXT NOT NULL DEFAULT ''"),
)
COLUMN_NAMES = tuple(name for name, _ in COLUMNS)

# Errors the policy is responsible for count as failed episodes; infrastructure
# errors (simulator crash, worker killed) are excluded from success rates.
POLICY_ERROR_TYPES = ("policy", "chunk", "timeout")
INFRA_ERROR_TYPES = ("env", "worker", "remote")  # remote: a policy server unreachable or gone


def _problem(path: Path, what: str) -> ValueError:
    return ValueError(f"results database {str(path)!r}: {what}")


def _tables(conn: sqlite3.Connection, path: Path) -> set[str]:
    try:
        return {r[0] for r in conn.execute("SELECT name FROM sqlite_master WHERE type='table'")}
    except sqlite3.DatabaseError as err:  # "file is not a database", "database disk image is malformed"
        if isinstance(err, sqlite3.OperationalError) and "locked" in str(err):
            raise  # busy, not foreign: the caller retries
        conn.close()
        raise _problem(path, f"not a SQLite database ({err})") from None


def connect(path: str | os.PathLike, *, create: bool = True) -> sqlite3.Connection:
    """A connection for writing episodes (``create=True``), else :func:`open_readonly`.

    A file that is not SQLite, or a SQLite database of something else (tables but
    no ``episodes``), is refused before anything is written to it.
    """
    path = Path(path)
    if not create:
        return open_readonly(path)
    if path.is_dir():
        raise _problem(path, "is a directory; give a file name such as results.db")
    if path.parent and not path.parent.exists():
        path.parent.mkdir(parents=True, exist_ok=True)
    try:
        # URI mode, so merge() can ATTACH its sources read-only.
        conn = sqlite3.connect(path.resolve().as_uri(), uri=True, timeout=BUSY_TIMEOUT_MS / 1000)
    except sqlite3.Error as err:
        raise _problem(path, f"cannot be opened ({err})") from None
    conn.row_factory = sqlite3.Row
    conn.execute(f"PRAGMA busy_timeout={BUSY_TIMEOUT_MS}")
    # Look before writing, through SQLite itself: a file of something else is refused untouched.
    # (Never open the database file with a plain open() here: closing any descriptor of it drops
    # every POSIX lock this process holds on it, so another process closing last would delete
    # the write-ahead log under this process's live connections and lose their commits.)
    try:
        tables = _retry(lambda: _tables(conn, path))
    except sqlite3.OperationalError as err:  # still locked after the busy timeout and the retries
        conn.close()
        raise _problem(path, f"is locked by another process ({err}) for over {BUSY_TIMEOUT_MS / 1000:g} s; close "
                             "it (a rollback-journal database is locked while anyone reads it), then re-run") from None
    if tables and "episodes" not in tables:
        conn.close()
        raise _problem(path, f"is a SQLite database of something else (tables: {', '.join(sorted(tables))}, "
                             "no 'episodes'); use a new file")
    if "episodes" in tables:
        have = {r[1] for r in conn.execute("PRAGMA table_info(episodes)")}
        # Columns with a default were added after the first release: _create adds them to older databases.
        missing = [c for c, kind in COLUMNS if c not in have and "DEFAULT" not in kind]
        if missing:
            conn.close()
            raise _problem(path, f"has an 'episodes' table of another schema (missing columns "
                                 f"{', '.join(missing)}); use a new file")
    try:
        _retry(lambda: conn.execute("PRAGMA journal_mode=WAL"))
        conn.execute("PRAGMA synchronous=NORMAL")  # WAL + NORMAL is durable against process kills
        _retry(lambda: _create(conn))
    except sqlite3.DatabaseError as err:
        conn.close()
        raise _problem(path, f"not a usable SQLite database ({err})") from None
    return conn


def db_file(conn: sqlite3.Connection) -> str:
    """The file behind a connection (for error messages)."""
    try:
        return next((r[2] for r in conn.execute("PRAGMA database_list") if r[1] == "main"), "") or "?"
    except sqlite3.Error:
        return "?"


def write_error(conn: sqlite3.Connection, err: sqlite3.Error) -> ValueError:
    """One line naming the database and what to do, for a write that SQLite refused."""
    text = str(err)
    if "full" in text or "disk I/O" in text:
        hint = ("the disk is full, a file-size limit (ulimit -f) was reached, or the disk failed: free space, then "
                "re-run the same command")
    elif "locked" in text or "busy" in text:
        hint = (f"another process held a lock on it for over {BUSY_TIMEOUT_MS // 1000} s (a rollback-journal "
                "database lets no one write while it is read): close that process, then re-run the same command")
    elif "readonly" in text or "read-only" in text:
        hint = "it is not writable here: check the file's permissions, or give another --db"
    else:
        hint = "re-run the same command; if it persists, copy the rows out with `v2w results merge` into a new file"
    return _problem(Path(db_file(conn)), f"could not record an episode ({text}); {hint}. Every episode "
                                        "committed before this one is kept")


def open_readonly(path: str | os.PathLike, *, require_episodes: bool = True) -> sqlite3.Connection:
    """Open an existing results database for reading only: the file is never changed
    (no journal-mode switch, no tables created; a 0-byte file stays 0 bytes)."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"results database {str(path)!r} does not exist (run `v2w eval` first)")
    if path.is_dir():
        raise _problem(path, "is a directory, not a results database file")
    if require_episodes and path.stat().st_size == 0:
        raise _problem(path, "is an empty file (0 bytes), not a results database (run `v2w eval` first)")
    try:
        conn = sqlite3.connect(readonly_uri(path), uri=True, timeout=BUSY_TIMEOUT_MS / 1000)
    except sqlite3.Error as err:
        raise _problem(path, f"cannot be opened ({err})") from None
    conn.row_factory = sqlite3.Row
    tables = _tables(conn, path)
    if require_episodes and "episodes" not in tables:
        conn.close()
        raise _problem(path, "has no 'episodes' table, so it is not a v2w results database"
                             + (f" (tables: {', '.join(sorted(tables))})" if tables else ""))
    return conn


def readonly_uri(path: str | os.PathLike) -> str:
    """The SQLite URI that reads ``path`` without leaving anything beside it.

    A reader of a WAL-mode database creates ``-wal`` and ``-shm`` files next to it and,
    being read-only, cannot remove them when it closes. Where neither exists, no
    connection has the database open and every write is in the main file (the last
    writer to close checkpoints and removes them), so the file is read as immutable:
    nothing is created. Where they exist (an eval is writing), the reader shares them
    as any WAL reader does. A rollback-journal database (``journal_mode=delete``, e.g.
    the committed ones) is read with ordinary locking: a reader creates nothing there.
    (An immutable read takes no lock: a writer that opens the file, writes and closes,
    checkpointing, inside that one read could make it fail with "malformed"; rerun.
    The file itself is never written by a reader.)
    """
    path = Path(path).resolve()
    uri = path.as_uri() + "?mode=ro"
    if any(Path(f"{path}{s}").exists() for s in ("-wal", "-shm")):
        # Live WAL connections: share them, and leave the file's descriptors to SQLite (closing a
        # plain open() of it would drop this process's locks on it, see connect()).
        return uri
    try:
        with open(path, "rb") as f:
            header = f.read(20)
    except OSError:
        return uri  # let sqlite3 say what is wrong
    wal_mode = len(header) == 20 and header[:16] == b"SQLite format 3\x00" and header[18] == 2
    return uri + "&immutable=1" if wal_mode else uri


def _retry(fn, attempts: int = 20):
    # Switching to WAL needs a moment of exclusive access; concurrent openers retry.
    for i in range(attempts):
        try:
            return fn()
        except sqlite3.OperationalError as err:
            if "locked" not in str(err) or i == attempts - 1:
                raise
            time.sleep(0.05 * (i + 1))


def _create(conn: sqlite3.Connection) -> None:
    cols = ",\n  ".join(f"{name} {kind}" for name, kind in COLUMNS)
    with conn:
        conn.execute(f"CREATE TABLE IF NOT EXISTS episodes (\n  id INTEGER PRIMARY KEY AUTOINCREMENT,\n  {cols}\n)")
        have = _columns(conn, "main")
        for name, kind in COLUMNS:  # a database of an earlier release: add the columns it lacks
            if name not in have:
                conn.execute(f"ALTER TABLE episodes ADD COLUMN {name} {kind}")
        conn.execute(f"CREATE UNIQUE INDEX IF NOT EXISTS episodes_key ON episodes ({', '.join(KEY_COLUMNS)})")
        conn.execute("CREATE INDEX IF NOT EXISTS episodes_suite ON episodes (suite, policy, checkpoint_hash)")
        conn.execute("CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT)")
        conn.execute("INSERT OR IGNORE INTO meta VALUES ('schema_version', ?)", (str(SCHEMA_VERSION),))
        conn.execute(
            "CREATE TABLE IF NOT EXISTS checkpoint_hashes "
            "(path TEXT PRIMARY KEY, size INTEGER, mtime REAL, sha256 TEXT)"
        )
        # Concurrent runs of the same policy share the work: each claims an episode before running it.
        conn.execute(
            "CREATE TABLE IF NOT EXISTS runs (run_id TEXT PRIMARY KEY, host TEXT, pid INTEGER, heartbeat REAL)"
        )
        conn.execute(f"CREATE TABLE IF NOT EXISTS claims ({', '.join(KEY_COLUMNS)}, run_id TEXT NOT NULL, "
                     f"PRIMARY KEY ({', '.join(KEY_COLUMNS)}))")


def _columns(conn: sqlite3.Connection, schema: str) -> set[str]:
    return {r[1] for r in conn.execute(f"PRAGMA {schema}.table_info(episodes)")}


def episode_key(row: dict) -> tuple:
    return tuple(row[c] for c in KEY_COLUMNS)


def insert_episode(conn: sqlite3.Connection, row: dict) -> bool:
    """Record one episode; returns False if that key was already recorded."""
    missing = [c for c, kind in COLUMNS if "NOT NULL" in kind and "DEFAULT" not in kind and c not in row]
    if missing:
        raise ValueError(f"episode record is missing columns {missing}")
    unknown = set(row) - set(COLUMN_NAMES)
    if unknown:
        raise ValueError(f"episode record has unknown columns {sorted(unknown)}; valid: {', '.join(COLUMN_NAMES)}")
    names = list(row)
    sql = f"INSERT OR IGNORE INTO episodes ({', '.join(names)}) VALUES ({', '.join('?' * len(names))})"
    try:
        with conn:
            cur = _retry(lambda: conn.execute(sql, [row[n] for n in names]))
    except sqlite3.OperationalError as err:
        raise write_error(conn, err) from None
    return cur.rowcount == 1


def recorded_keys(conn: sqlite3.Connection, suite: str, policy: str, checkpoint_hash: str,
                  include_errors: bool = True, errors_only: bool = False) -> set[tuple]:
    sql = f"SELECT {', '.join(KEY_COLUMNS)} FROM episodes WHERE suite=? AND policy=? AND checkpoint_hash=?"
    if not include_errors:
        sql += " AND error IS NULL"
    if errors_only:
        sql += " AND error IS NOT NULL"
    return {tuple(r) for r in conn.execute(sql, (suite, policy, checkpoint_hash))}


def delete_errors(conn: sqlite3.Connection, suite: str, policy: str, checkpoint_hash: str) -> int:
    with conn:
        cur = conn.execute(
            "DELETE FROM episodes WHERE suite=? AND policy=? AND checkpoint_hash=? AND error IS NOT NULL",
            (suite, policy, checkpoint_hash),
        )
    return cur.rowcount


def delete_keys(conn: sqlite3.Connection, keys: Iterable[tuple]) -> int:
    """Delete the episodes with these keys (``v2w eval --rerun``); returns how many were recorded."""
    where = " AND ".join(f"{c}=?" for c in KEY_COLUMNS)
    n = 0
    with conn:
        for key in keys:
            n += conn.execute(f"DELETE FROM episodes WHERE {where}", tuple(key)).rowcount
    return n


def recorded_counts(conn: sqlite3.Connection, suite: str, policy: str, checkpoint_hash: str) -> tuple[int, int]:
    """(episodes, successes) recorded for one (suite, policy, checkpoint)."""
    n, k = conn.execute(
        "SELECT COUNT(*), IFNULL(SUM(success), 0) FROM episodes WHERE suite=? AND policy=? AND checkpoint_hash=?",
        (suite, policy, checkpoint_hash)).fetchone()
    return int(n), int(k)


def summary_by_policy(conn: sqlite3.Connection, suite: str | None = None, policy: str | None = None) -> list:
    """Episodes, successes and errors per (suite, policy, checkpoint), optionally filtered."""
    where, params = [], []
    if suite:
        where.append("suite=?")
        params.append(suite)
    if policy:
        where.append("policy=?")
        params.append(policy)
    sql = ("SELECT suite, policy, checkpoint_hash, COUNT(*) n, SUM(success) k, SUM(error IS NOT NULL) e "
           "FROM episodes" + (" WHERE " + " AND ".join(where) if where else "") +
           " GROUP BY suite, policy, checkpoint_hash ORDER BY suite, policy")
    return conn.execute(sql, params).fetchall()


def remember_meta(conn: sqlite3.Connection, key: str, value: str) -> str:
    """Store ``value`` under ``key`` unless a value is there already; return the stored value."""
    row = conn.execute("SELECT value FROM meta WHERE key=?", (key,)).fetchone()
    if row is not None:
        return row[0]
    with conn:
        conn.execute("INSERT OR IGNORE INTO meta VALUES (?, ?)", (key, value))
    return conn.execute("SELECT value FROM meta WHERE key=?", (key,)).fetchone()[0]


def rows(conn: sqlite3.Connection, where: str = "", params: Iterable = ()) -> list[dict]:
    sql = "SELECT * FROM episodes" + (f" WHERE {where}" if where else "") + " ORDER BY id"
    return [dict(r) for r in conn.execute(sql, tuple(params))]


# --------------------------------------------------------------------------- claims
# A run claims an episode just before it runs it. A claim counts while its run is
# alive: its heartbeat (refreshed every HEARTBEAT_S by a thread) is recent and, on
# this host, its process still exists, so a killed run's claims free up at once
# and a resumed run redoes them.
HEARTBEAT_S = 5.0
STALE_S = 30.0


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def register_run(conn: sqlite3.Connection, run_id: str) -> None:
    with conn:
        _retry(lambda: conn.execute("INSERT OR REPLACE INTO runs VALUES (?, ?, ?, ?)",
                                    (run_id, socket.gethostname(), os.getpid(), time.time())))


def heartbeat(conn: sqlite3.Connection, run_id: str) -> None:
    with conn:
        _retry(lambda: conn.execute("UPDATE runs SET heartbeat=? WHERE run_id=?", (time.time(), run_id)))


def end_run(conn: sqlite3.Connection, run_id: str) -> None:
    try:
        with conn:
            _retry(lambda: conn.execute("DELETE FROM claims WHERE run_id=?", (run_id,)))
            _retry(lambda: conn.execute("DELETE FROM runs WHERE run_id=?", (run_id,)))
    except sqlite3.OperationalError:
        pass  # best effort (a full disk): a run that stops beating is expired by the others anyway


def _run_alive(conn: sqlite3.Connection, run_id: str) -> bool:
    row = conn.execute("SELECT host, pid, heartbeat FROM runs WHERE run_id=?", (run_id,)).fetchone()
    if row is None or time.time() - row[2] > STALE_S:
        return False
    return row[0] != socket.gethostname() or _pid_alive(int(row[1]))


def claim(conn: sqlite3.Connection, run_id: str, key: tuple) -> bool:
    """Claim the episode ``key`` (in :data:`KEY_COLUMNS` order) for ``run_id``.

    False when it is already recorded or claimed by another live run.
    """
    where = " AND ".join(f"{c}=?" for c in KEY_COLUMNS)

    def attempt() -> bool:
        conn.execute("BEGIN IMMEDIATE")  # one claimer at a time: check and write atomically
        try:
            if conn.execute(f"SELECT 1 FROM episodes WHERE {where}", key).fetchone():
                return False
            row = conn.execute(f"SELECT run_id FROM claims WHERE {where}", key).fetchone()
            if row is not None and row[0] != run_id and _run_alive(conn, row[0]):
                return False
            conn.execute(f"INSERT OR REPLACE INTO claims VALUES ({', '.join('?' * (len(key) + 1))})", (*key, run_id))
            return True
        finally:
            conn.execute("COMMIT")

    return _retry(attempt)


# --------------------------------------------------------------------------- checkpoints
def _hash_path(path: Path) -> str:
    h = hashlib.sha256()
    if path.is_file():
        with open(path, "rb") as f:
            for block in iter(lambda: f.read(1 << 20), b""):
                h.update(block)
        return h.hexdigest()
    # A directory: relative names and contents, in sorted order, so the hash does
    # not depend on where the checkpoint was copied to or on listing order.
    for file in sorted(p for p in path.rglob("*") if p.is_file()):
        h.update(str(file.relative_to(path).as_posix()).encode() + b"\0")
        with open(file, "rb") as f:
            for block in iter(lambda: f.read(1 << 20), b""):
                h.update(block)
        h.update(b"\0")
    return h.hexdigest()


def _stat_signature(path: Path) -> tuple[int, float]:
    if path.is_file():
        st = path.stat()
        return st.st_size, st.st_mtime
    files = [p.stat() for p in path.rglob("*") if p.is_file()]
    return sum(s.st_size for s in files), max((s.st_mtime for s in files), default=0.0)


def checkpoint_hash(checkpoint: str | os.PathLike | None, conn: sqlite3.Connection | None = None) -> str:
    """sha256 of a checkpoint file or directory, ``"none"`` without one.

    Hashing a multi-GB checkpoint takes a while, so the result is cached in the
    database keyed by path, size and mtime.
    """
    if checkpoint in (None, "", "none"):
        return "none"
    path = Path(checkpoint)
    if not path.exists():
        raise FileNotFoundError(f"checkpoint {str(checkpoint)!r} does not exist")
    resolved = str(path.resolve())
    size, mtime = _stat_signature(path)
    if conn is not None:
        hit = conn.execute(
            "SELECT sha256 FROM checkpoint_hashes WHERE path=? AND size=? AND mtime=?", (resolved, size, mtime)
        ).fetchone()
        if hit:
            return hit[0]
    digest = _hash_path(path)
    if conn is not None:
        with conn:
            conn.execute(
                "INSERT OR REPLACE INTO checkpoint_hashes VALUES (?, ?, ?, ?)", (resolved, size, mtime, digest)
            )
    return digest


# --------------------------------------------------------------------------- merge
def merge(sources: list[str | os.PathLike], into: str | os.PathLike) -> dict:
    """Copy every episode of ``sources`` into ``into`` (created if needed).

    Episodes already in the target (same key) are kept; a source row whose key
    exists with a *different* outcome is counted as a conflict and reported.
    """
    into = Path(into)
    for src in sources:
        if not Path(src).exists():
            raise FileNotFoundError(f"results database {str(src)!r} does not exist")
        if Path(src).resolve() == into.resolve():
            raise ValueError(f"--into {str(into)!r} is also one of the sources; choose a new file")
        open_readonly(src).close()  # a named error for a source that is not a results database, before any write
    target = connect(into)
    stats = {"sources": len(sources), "inserted": 0, "duplicates": 0, "conflicts": 0}
    key_match = " AND ".join(f"t.{c} = s.{c}" for c in KEY_COLUMNS)
    for i, src in enumerate(sources):
        alias = f"src{i}"
        target.execute(f"ATTACH DATABASE ? AS {alias}", (readonly_uri(src),))
        try:
            cols = ", ".join(c for c in COLUMN_NAMES if c in _columns(target, alias))  # older sources lack some
            conflicts = target.execute(
                f"SELECT COUNT(*) FROM {alias}.episodes s JOIN main.episodes t ON {key_match} "
                "WHERE t.success != s.success OR t.steps != s.steps OR IFNULL(t.error,'') != IFNULL(s.error,'')"
            ).fetchone()[0]
            total = target.execute(f"SELECT COUNT(*) FROM {alias}.episodes").fetchone()[0]
            present = {r[1] for r in target.execute(f"PRAGMA {alias}.table_info(episodes)")}
            cols = ", ".join(c for c in COLUMN_NAMES if c in present)  # an older source lacks the newer columns
            with target:
                cur = target.execute(
                    f"INSERT OR IGNORE INTO main.episodes ({cols}) SELECT {cols} FROM {alias}.episodes ORDER BY id"
                )
            stats["inserted"] += cur.rowcount
            stats["duplicates"] += total - cur.rowcount - conflicts
            stats["conflicts"] += conflicts
        finally:
            target.execute(f"DETACH DATABASE {alias}")
    target.close()
    return stats
