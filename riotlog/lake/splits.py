"""Splits: a DuckDB query over the lake's tables labels windows train / val / test / any.

``make_split`` runs a query over three views, ``sequences``, ``samples`` and ``windows``
(the lake's Parquet tables; DuckDB reads only the columns a query uses). The query returns
either

- ``(seq_id, split)`` rows: a label per sequence, given to every window of that sequence, or
- ``(seq_id, win, split)`` rows: a label per window.

A window the query does not label (or labels NULL) is not in the split; a window or sequence
labelled twice, or one that is not in the lake, is an error. The split is saved as
``LAKE/splits/<name>.parquet``: one row a labelled window (:data:`SPLIT_SCHEMA`, sorted by
``seq_id, win``), with a JSON record under the Parquet key-value metadata key
``names.SPLIT_METADATA_KEY``: the SQL text after parameter substitution and its sha256, the
parameters, the built-in's name, the hashes of the tables it read, the counts per label and
the leakage report.

Leakage: for each label other than train, how many of its windows share at least one sample
with a train window (same sequence, overlapping ``[start, start + window)``).

Table hashes (``meta["tables"]``): ``sequences`` is the sha256 of ``sequences.parquet``;
``samples`` and ``windows`` are the sha256 of the lines ``<file name>\\t<file sha256>\\n`` of
the table's files (``<seq_id>.parquet`` for each sequence of the sequences table), sorted by
file name. A split records all three always: labels expand over the windows, and a window's
values are its samples' rows. :func:`verify_split` recomputes them.

Parameters: ``${name}`` in the SQL text is replaced before the query runs. A header comment
line ``-- @param NAME KIND [= DEFAULT][: description]`` declares one, KIND being

- ``column``: a column of the sequences table, substituted as a quoted identifier;
- ``string``: substituted as an SQL string literal (quotes escaped);
- ``integer``: substituted as an integer literal.

An undeclared placeholder is a required ``string``. A parameter given but not in the SQL, or
in the SQL with no value and no default, is an error naming it.

Built-in splits are the ``.sql`` files of ``riotlog/lake/splits_sql/``, run by name; each says what
it does and declares its parameters in its header.
"""

from __future__ import annotations

import collections

import hashlib
import json
import re
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from datetime import datetime, timezone
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from riotlog import __version__, atomic
from riotlog.lake import catalog, lock, tables
from riotlog.errors import RiotlogError
from riotlog.schemas import names
from riotlog.schemas.tables import SPLIT_SCHEMA

_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,127}")
_PLACEHOLDER = re.compile(r"\$\{([A-Za-z_][A-Za-z0-9_]*)\}")
_PARAM_DECL = re.compile(
    r"^\s*--\s*@param\s+([A-Za-z_][A-Za-z0-9_]*)\s+(column|string|integer)"
    r"(?:\s*=\s*([^\s:]+))?\s*(?::\s*(.*))?$")
_INTEGER = re.compile(r"[+-]?[0-9]+")
_VIEWS = (names.TABLE_SEQUENCES, names.TABLE_SAMPLES, names.TABLE_WINDOWS)


# --- records --------------------------------------------------------------------------------

@dataclass(frozen=True)
class SplitInfo:
    """A saved split, as :func:`list_splits` and :func:`make_split` describe it."""

    name: str
    path: Path
    counts: dict[str, int]  #: windows per label, train / val / test first
    leakage: dict[str, int]  #: per non-train label: its windows sharing samples with train
    sql_sha256: str
    builtin: str | None  #: the built-in it ran, or None for the user's SQL
    created: str  #: ISO 8601, UTC
    params: dict[str, str] = field(default_factory=dict)

    @property
    def n_windows(self) -> int:
        return sum(self.counts.values())

    @property
    def leaks(self) -> bool:
        return any(self.leakage.values())

    @classmethod
    def from_meta(cls, path: Path, meta: dict[str, Any]) -> SplitInfo:
        return cls(name=meta["name"], path=path, counts=dict(meta["counts"]),
                   leakage=dict(meta["leakage"]), sql_sha256=meta["sql_sha256"],
                   builtin=meta.get("builtin"), created=meta["created"],
                   params=dict(meta.get("params") or {}))


@dataclass(frozen=True)
class Param:
    """A ``-- @param`` declaration of a split's SQL."""

    name: str
    kind: str  #: column, string or integer
    default: str | None = None
    doc: str = ""


# --- built-ins ------------------------------------------------------------------------------

def _builtin_files() -> dict[str, Any]:
    folder = resources.files("riotlog.lake") / names.SPLITS_SQL_PACKAGE_DIR
    return {p.name[:-len(".sql")]: p for p in folder.iterdir() if p.name.endswith(".sql")}


def builtin_names() -> list[str]:
    return sorted(_builtin_files())


def builtin_sql(name: str) -> str:
    """The SQL text of built-in split ``name`` (before parameter substitution)."""
    files = _builtin_files()
    if name not in files:
        raise RiotlogError(f"unknown built-in split {name!r} (known: {', '.join(sorted(files))})")
    return files[name].read_text(encoding="utf-8")


def builtin_summaries() -> dict[str, str]:
    """Built-in name -> the first line of its header comment (what it does)."""
    out = {}
    for name in builtin_names():
        first = builtin_sql(name).lstrip().splitlines()[0]
        out[name] = first.lstrip("-").strip().removeprefix(f"{name}:").strip()
    return out


# --- parameters -----------------------------------------------------------------------------

def parse_params(items: list[str] | tuple[str, ...]) -> dict[str, str]:
    """``["column=user", "value=user2"]`` (the CLI's ``--param`` values) -> a dict."""
    out: dict[str, str] = {}
    for item in items:
        key, sep, value = item.partition("=")
        key = key.strip()
        if not sep or not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", key):
            raise RiotlogError(f"--param {item!r}: expected NAME=VALUE")
        if key in out:
            raise RiotlogError(f"--param {key} given twice")
        out[key] = value
    return out


def declared_params(sql: str) -> dict[str, Param]:
    """The ``-- @param NAME KIND [= DEFAULT][: doc]`` lines of ``sql``, by name."""
    out: dict[str, Param] = {}
    for line in sql.splitlines():
        m = _PARAM_DECL.match(line)
        if m:
            out[m[1]] = Param(m[1], m[2], m[3], (m[4] or "").strip())
    return out


def _quote_ident(name: str) -> str:
    return '"' + name.replace('"', '""') + '"'


def _quote_str(value: str) -> str:
    return "'" + value.replace("'", "''") + "'"


def substitute(sql: str, params: dict[str, str], columns: list[str],
               split: str) -> tuple[str, dict[str, str]]:
    """Replace the ``${name}`` placeholders; returns the SQL and the values used (defaults
    included). ``columns`` are the sequences table's, which a ``column`` param must name."""
    decls = declared_params(sql)
    used = list(dict.fromkeys(_PLACEHOLDER.findall(sql)))
    unknown = sorted(set(params) - set(used))
    if unknown:
        known = ", ".join(used) or "none"
        raise RiotlogError(f"split {split}: unknown param {unknown[0]!r} (this SQL takes: {known})")
    values: dict[str, str] = {}
    literals: dict[str, str] = {}
    for name in used:
        decl = decls.get(name, Param(name, "string"))
        value = params.get(name, decl.default)
        if value is None:
            raise RiotlogError(f"split {split}: missing param {name!r} ({decl.kind}"
                               f"{': ' + decl.doc if decl.doc else ''}); give --param {name}=...")
        if decl.kind == "column":
            if value not in columns:
                raise RiotlogError(f"split {split}: param {name}: {value!r} is not a column of "
                                   f"{names.TABLE_SEQUENCES} (columns: {', '.join(columns)})")
            literals[name] = _quote_ident(value)
        elif decl.kind == "integer":
            if not _INTEGER.fullmatch(value.strip()):
                raise RiotlogError(f"split {split}: param {name}: {value!r} is not an integer")
            literals[name] = str(int(value))
        else:
            literals[name] = _quote_str(value)
        values[name] = value
    return _PLACEHOLDER.sub(lambda m: literals[m[1]], sql), values


# --- the lake's tables ----------------------------------------------------------------------

def splits_dir(lake: Path) -> Path:
    return Path(lake) / names.LAKE_SPLITS


def split_path(lake: Path, name: str) -> Path:
    return splits_dir(lake) / f"{check_name(name)}{names.SPLIT_SUFFIX}"


def check_name(name: str) -> str:
    if not _NAME.fullmatch(name) or ".." in name:
        raise RiotlogError(f"split name {name!r} is not filesystem-safe: use letters, digits, "
                           f"'.', '_' and '-', starting with a letter or digit")
    return name


def _check_lake(lake: Path) -> None:
    if not tables.sequences_path(lake).is_file():
        raise RiotlogError(f"{lake}: no lake here (no {names.LAKE_TABLES}/"
                           f"{names.TABLE_SEQUENCES}.parquet); run riotlog ingest first")


def _table_files(lake: Path, seq_ids: list[str]) -> dict[str, list[Path]]:
    """The files of the samples and windows tables: one a sequence of sequences.parquet."""
    out: dict[str, list[Path]] = {}
    for table, path_of in ((names.TABLE_SAMPLES, tables.samples_path),
                           (names.TABLE_WINDOWS, tables.windows_path)):
        files = [path_of(lake, s) for s in seq_ids]
        missing = [p for p in files if not p.is_file()]
        if missing:
            raise RiotlogError(f"{missing[0]}: missing, though {missing[0].stem} is in "
                               f"{names.TABLE_SEQUENCES}.parquet; run riotlog ingest again")
        out[table] = files
    return out


#: files hashed at once: hashlib drops the GIL on large buffers, so threads hash side by side
#: and overlap each other's reads; 8 keeps a workstation's cores busy without a thread for
#: every file of a large lake
HASH_THREADS = 8


def table_hashes(lake: Path, which: tuple[str, ...] = _VIEWS) -> dict[str, str]:
    """sha256 per table of the lake (see the module docstring for what each one covers)."""
    lake = Path(lake)
    _check_lake(lake)
    seq_path = tables.sequences_path(lake)
    seq_ids = pq.read_table(seq_path, columns=["seq_id"])["seq_id"].to_pylist()
    files = _table_files(lake, seq_ids)
    jobs: list[Path] = [seq_path] + [p for t in which if t in files for p in files[t]]
    with ThreadPoolExecutor(max_workers=HASH_THREADS) as pool:
        digests = dict(zip(jobs, pool.map(tables.sha256_file, jobs)))
    out = {}
    for table in which:
        if table == names.TABLE_SEQUENCES:
            out[table] = digests[seq_path]
            continue
        listing = sorted((p.name, digests[p]) for p in files[table])
        lines = "".join(f"{file_name}\t{digest}\n" for file_name, digest in listing)
        out[table] = hashlib.sha256(lines.encode()).hexdigest()
    return out


def _connect(lake: Path, seqs: pa.Table):
    """A DuckDB connection with the lake's tables as the views sequences, samples, windows
    (the catalog's, :func:`riotlog.lake.catalog.connect`), over the files of the sequences
    sequences.parquet lists; with no sequences, samples and windows are empty."""
    files = _table_files(lake, seqs["seq_id"].to_pylist())
    return catalog.connect(lake, [names.TABLE_SEQUENCES, *files], files=files)


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


def _window_and_stride(seqs: pa.Table, lake: Path) -> tuple[int, int]:
    pairs = sorted(set(zip(seqs["window"].to_pylist(), seqs["stride"].to_pylist())))
    if len(pairs) > 1:
        raise RiotlogError(f"{lake}: the sequences have different window/stride "
                           f"({', '.join(f'{w}/{s}' for w, s in pairs)}); ingest them again "
                           f"with one --window and --stride")
    return pairs[0] if pairs else (names.DEFAULT_WINDOW, names.DEFAULT_STRIDE)


# --- running a query ------------------------------------------------------------------------

def _arrow(con, query: str) -> pa.Table:
    rel = con.sql(query)
    out = rel.to_arrow_table() if hasattr(rel, "to_arrow_table") else rel.arrow()
    return out.read_all() if isinstance(out, pa.RecordBatchReader) else out


def _run_query(con, sql: str, split: str) -> tuple[pa.Table, bool]:
    """Run the user's query; returns its labels (seq_id, [win,] split) and whether they are
    per window."""
    import duckdb

    try:
        statements = con.extract_statements(sql)
        if len(statements) != 1 or statements[0].type != duckdb.StatementType.SELECT:
            kinds = ", ".join(s.type.name for s in statements) or "nothing"
            raise RiotlogError(f"split {split}: the SQL must be one SELECT query (got {kinds})")
        result = _arrow(con, sql)
    except duckdb.Error as e:
        raise RiotlogError(f"split {split}: {_one_line(e)}") from e
    cols = [c.lower() for c in result.column_names]
    if sorted(cols) == ["seq_id", "split"]:
        per_window = False
    elif sorted(cols) == ["seq_id", "split", "win"]:
        per_window = True
    else:
        got = ", ".join(result.column_names)
        raise RiotlogError(f"split {split}: the query must return the columns (seq_id, split) "
                           f"or (seq_id, win, split); it returned ({got})")
    return result.rename_columns(cols), per_window


def _where(row: tuple, per_window: bool) -> str:
    return f"window {row[1]} of sequence {row[0]!r}" if per_window else f"sequence {row[0]!r}"


def _expand(con, labels: pa.Table, per_window: bool, split: str) -> pa.Table:
    """Labels -> one row a labelled window (SPLIT_SCHEMA), after the checks."""
    import duckdb

    keys = "seq_id, win" if per_window else "seq_id"
    what = "window" if per_window else "sequence"
    con.register("__raw_labels", labels)
    try:
        win = "CAST(win AS INTEGER) AS win, " if per_window else ""
        con.execute(f"CREATE TEMP TABLE __labels AS SELECT CAST(seq_id AS VARCHAR) AS seq_id, "
                    f"{win}CAST(split AS VARCHAR) AS split FROM __raw_labels")
        nulls = con.execute(f"SELECT count(*) FROM __labels WHERE seq_id IS NULL"
                            f"{' OR win IS NULL' if per_window else ''}").fetchone()[0]
        if nulls:
            raise RiotlogError(f"split {split}: the query returned a NULL seq_id"
                               f"{' or win' if per_window else ''} ({nulls} rows)")
        con.execute("DELETE FROM __labels WHERE split IS NULL")
        dup = con.execute(f"SELECT {keys}, count(*) FROM __labels GROUP BY {keys} "
                          f"HAVING count(*) > 1 ORDER BY {keys} LIMIT 1").fetchone()
        if dup:
            raise RiotlogError(f"split {split}: {_where(dup, per_window)} is labelled "
                               f"{dup[-1]} times; label each {what} once")
        con.execute("CREATE TEMP TABLE __keys AS SELECT seq_id, win, start FROM windows")
        ref = "__keys" if per_window else "sequences"
        stray = con.execute(f"SELECT {keys}, count(*) OVER () FROM __labels "
                            f"ANTI JOIN {ref} USING ({keys}) ORDER BY {keys} LIMIT 1").fetchone()
        if stray:
            raise RiotlogError(f"split {split}: the query labels {what}s that are not in the "
                               f"lake ({stray[-1]} of them, e.g. {_where(stray, per_window)})")
        out = _arrow(con, f"SELECT k.seq_id, k.win, k.start, l.split FROM __keys k "
                          f"JOIN __labels l USING ({keys}) ORDER BY k.seq_id, k.win")
    except duckdb.Error as e:
        raise RiotlogError(f"split {split}: {_one_line(e)}") from e
    return out.cast(SPLIT_SCHEMA)


def leakage(split: pa.Table, windows: dict[str, int]) -> dict[str, int]:
    """Per label other than train: how many of its windows share a sample with a train
    window of the same sequence, i.e. their ``[start, start + window)`` ranges overlap.

    ``windows``: window length per sequence id. Vectorised: every window becomes a key
    ``sequence index * M + start`` with M larger than any start plus two window lengths, so
    one sorted search over the train keys finds, for each window, the nearest train start
    above ``start - window``; the window leaks if that start is below ``start + window``."""
    labels = np.asarray(split["split"].to_numpy(zero_copy_only=False), dtype=object)
    others = [lab for lab in _ordered(set(labels.tolist())) if lab != names.SPLIT_TRAIN]
    if not others:
        return {}
    seq_ids = np.asarray(split["seq_id"].to_numpy(zero_copy_only=False), dtype=object)
    codes, seq_index = np.unique(seq_ids, return_inverse=True)
    length = np.array([windows[s] for s in codes], dtype=np.int64)[seq_index]
    start = split["start"].to_numpy().astype(np.int64)
    m = int(start.max(initial=0)) + 2 * int(length.max(initial=0)) + 1
    key = seq_index.astype(np.int64) * m + start
    is_train = labels == names.SPLIT_TRAIN
    train = np.sort(key[is_train])
    first_above = np.searchsorted(train, key - length, side="right")
    nearest = train[np.minimum(first_above, max(len(train) - 1, 0))] if len(train) else key
    leaks = (first_above < len(train)) & (nearest < key + length) & ~is_train
    return {lab: int(np.count_nonzero(leaks & (labels == lab))) for lab in others}


def _ordered(labels: set[str]) -> list[str]:
    known = [lab for lab in names.SPLIT_LABELS if lab in labels]
    return known + sorted(labels - set(known))


def _counts(split: pa.Table) -> dict[str, int]:
    values, counts = np.unique(np.asarray(split["split"].to_numpy(zero_copy_only=False),
                                          dtype=object).astype(str), return_counts=True)
    by_label = dict(zip(values.tolist(), counts.tolist()))
    return {lab: int(by_label[lab]) for lab in _ordered(set(by_label))}


# --- the public API -------------------------------------------------------------------------

def make_split(lake: Path, name: str, *, sql: str | None = None, sql_file: Path | None = None,
               builtin: str | None = None, params: dict[str, str] | None = None,
               wait: bool = True) -> SplitInfo:
    """Run a split's query over the lake's tables and save ``LAKE/splits/<name>.parquet``.

    Exactly one of ``sql`` (the query text), ``sql_file`` or ``builtin`` (a built-in's name);
    with none, ``name`` must be a built-in's name and that built-in runs. Replaces a split of
    the same name. Any problem raises :class:`RiotlogError` and writes nothing. Holds the
    lake's lock, so that the tables do not change under the query (``wait=False``: fail at
    once if another writer has it)."""
    with lock.lake_locked(lake, f"riotlog split {name}", wait=wait):
        return _make_split(Path(lake), name, sql, sql_file, builtin, params)


def _make_split(lake: Path, name: str, sql: str | None, sql_file: Path | None,
                builtin: str | None, params: dict[str, str] | None) -> SplitInfo:
    check_name(name)
    given = [x for x in (sql, sql_file, builtin) if x is not None]
    if len(given) > 1:
        raise RiotlogError(f"split {name}: give one of the SQL text, an SQL file or a built-in, "
                           f"not {len(given)}")
    if not given:
        if name not in builtin_names():
            raise RiotlogError(f"split {name}: no SQL given and {name!r} is no built-in split "
                               f"(built-ins: {', '.join(builtin_names())})")
        builtin = name
    if builtin is not None:
        template = builtin_sql(builtin)
    elif sql_file is not None:
        try:
            template = Path(sql_file).read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as e:
            raise RiotlogError(f"{sql_file}: cannot read the split's SQL ({e})") from e
    else:
        template = str(sql)
    _check_lake(lake)
    seqs = tables.read_sequences(lake)
    window, stride = _window_and_stride(seqs, lake)
    text, used = substitute(template, dict(params or {}), seqs.column_names, name)

    con = _connect(lake, seqs)
    try:
        labels, per_window = _run_query(con, text, name)
        split = _expand(con, labels, per_window, name)
    finally:
        con.close()
    counts = _counts(split)
    if not counts.get(names.SPLIT_TRAIN):
        raise RiotlogError(f"split {name}: no window is labelled {names.SPLIT_TRAIN}")
    lengths = dict(zip(seqs["seq_id"].to_pylist(), seqs["window"].to_pylist()))
    which = _VIEWS  # a window's values are its samples' rows: samples always count
    meta = {
        "name": name,
        "sql": text,
        "sql_sha256": hashlib.sha256(text.encode("utf-8")).hexdigest(),
        "params": used,
        "builtin": builtin,
        "labels_per": "window" if per_window else "sequence",
        "tables": table_hashes(lake, which),
        "counts": counts,
        "leakage": leakage(split, lengths),
        "unlabelled": int(sum(seqs["n_windows"].to_pylist()) - split.num_rows),
        "window": int(window),
        "stride": int(stride),
        "created": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "riotlog_version": __version__,
    }
    path = split_path(lake, name)
    atomic.remove_stale(path.parent)  # what killed runs left (under the lake's lock)
    table = split.replace_schema_metadata({names.SPLIT_METADATA_KEY: json.dumps(meta)})
    atomic.write_parquet(path, table, compression="zstd")
    return SplitInfo.from_meta(path, meta)


def _read_meta(path: Path) -> dict[str, Any]:
    try:
        kv = pq.read_schema(path).metadata or {}
        return json.loads(kv[names.SPLIT_METADATA_KEY.encode()])
    except (OSError, pa.ArrowException, KeyError, ValueError) as e:
        raise RiotlogError(f"{path}: not a riotlog split ({_one_line(e)})") from e


def _existing(lake: Path, name: str) -> Path:
    lake = Path(lake)
    _check_lake(lake)
    path = split_path(lake, name)
    if not path.is_file():
        known = ", ".join(i.name for i in list_splits(lake)) or "none"
        raise RiotlogError(f"{lake}: no split {name} (saved splits: {known}); make it with "
                           f"riotlog split {name}")
    return path


def load_split(lake: Path, name: str, *, verify: bool = False) -> tuple[pa.Table, dict[str, Any]]:
    """The split's rows (SPLIT_SCHEMA, sorted by seq_id, win) and its JSON record;
    ``verify``: first check that the lake's tables are those it was made from."""
    meta = verify_split(lake, name) if verify else _read_meta(_existing(lake, name))
    table = pq.read_table(split_path(lake, name))
    return table.replace_schema_metadata(None), meta


def verify_split(lake: Path, name: str) -> dict[str, Any]:
    """The split's record, after checking the hashes of the tables it read against the lake's
    tables now; raises :class:`RiotlogError` if any changed."""
    path = _existing(lake, name)
    meta = _read_meta(path)
    recorded: dict[str, str] = meta["tables"]
    now = table_hashes(Path(lake), tuple(recorded))
    changed = [f"{table} hash {digest[:12]} is now {now[table][:12]}"
               for table, digest in recorded.items() if now[table] != digest]
    if changed:
        raise RiotlogError(f"{lake}: the lake's tables changed since split {name} was made "
                           f"({'; '.join(changed)}); make the split again")
    return meta


def list_splits(lake: Path) -> list[SplitInfo]:
    """The splits saved in the lake, by name."""
    lake = Path(lake)
    _check_lake(lake)
    folder = splits_dir(lake)
    if not folder.is_dir():
        return []
    paths = sorted(p for p in folder.glob(f"*{names.SPLIT_SUFFIX}")
                   if not p.name.startswith(".") and atomic.TMP_MARK not in p.name)
    return [SplitInfo.from_meta(p, _read_meta(p)) for p in paths]


#: Header of :func:`format_splits`' rows.
SPLIT_COLUMNS = ("name", "source", "windows", "labels", "leakage", "sql sha256", "created")


def _pairs(d: dict[str, int]) -> str:
    return ", ".join(f"{k} {v}" for k, v in d.items()) or "-"


def format_splits(infos: list[SplitInfo]) -> list[tuple[str, ...]]:
    """One row of strings a split, under :data:`SPLIT_COLUMNS`, for the CLI to print."""
    rows = []
    for i in infos:
        source = i.builtin or "sql"
        if i.params:
            source += " " + " ".join(f"{k}={v}" for k, v in i.params.items())
        rows.append((i.name, source, str(i.n_windows), _pairs(i.counts), _pairs(i.leakage),
                     i.sql_sha256[:12], i.created))
    return rows


def part_windows(lake: Path, split: str, part: str,
                 known: list[str] | None = None) -> dict[str, int]:
    """seq_id -> its number of windows labelled ``part`` in ``split`` (sequences with none
    are left out). A split without a ``part`` window, or one that labels a sequence not in
    ``known`` (when given), is a RiotlogError."""
    table, _ = load_split(lake, split)
    labels = table["split"].to_pylist()
    if part not in labels:
        have = ", ".join(sorted(set(labels))) or "none"
        raise RiotlogError(f"split {split!r} has no windows labelled {part!r} "
                           f"(its labels: {have})")
    counts = collections.Counter(
        s for s, lab in zip(table["seq_id"].to_pylist(), labels) if lab == part)
    if known is not None:
        unknown = sorted(set(counts) - set(known))
        if unknown:
            raise RiotlogError(f"split {split!r} labels sequence {unknown[0]!r}, which is not "
                               f"in {tables.sequences_path(lake)}")
    return dict(counts)
