"""SQL over the whole lake: one DuckDB session whose views are every table a lake holds.

The views (names in :mod:`riotlog.schemas.names`), each over the lake's own files, with paths
relative to the lake folder:

``sequences``  ``tables/sequences.parquet``: one row a sequence
``samples``    ``tables/samples/*.parquet``: one row a 100 Hz sample (wide)
``windows``    ``tables/windows/*.parquet``: one row a window, where it starts (its values: samples rows)
``splits``     ``splits/*.parquet``: (name, seq_id, win, start, label), one row a labelled window
``runs``       ``runs/*/run.json``: one row a run, a column a field of
               :class:`riotlog.schemas.runinfo.RunInfo` (version, model, split, hashes, config
               as JSON, epochs, best validation loss, ...)
``estimates``  ``tables/estimates/<version>/*.parquet``: (version, seq_id, sample, t_ns,
               pos_*, quat_*, cov_* (the position's covariance, m²; NULL where the estimator
               gives none, or the table is older than the columns), honest), one row an
               estimated sample
``metrics``    ``reports/*/metrics.parquet`` (what ``riotlog eval`` writes under the lake):
               (report, seq_id, version, ATE, RTE, drift, heading errors, ...,
               cover_2sigma and sigma_xy_m (NULL without a covariance, and in reports
               older than the columns), honest)
``errors``     estimates joined to samples on (seq_id, t_ns): the position error in the x-y
               plane (``error_m``) and in 3D, and the sample's quality ``flags``, per sample and
               version; NULL where the sample has no ground truth (so aggregates skip it).
               The error is :func:`riotlog.geometry.position_error` (in SQL:
               :func:`riotlog.geometry.position_error_sql`) against the raw ground truth the
               log holds, as the ``/est/V/error`` channel has it; ``metrics`` repair its
               Vicon jumps first (:func:`riotlog.eval.metrics.repair_jumps`), so the two differ
               where a sample is flagged.

``honest`` is false for versions written with the ground truth's priors (``riotlog infer RUN
--priors truth``, versions ending in ``-truth-priors``).

Laziness: DuckDB reads a Parquet file's rows only for the columns a query uses, and a view's
files only when the query reaches the view. :func:`run_query` creates only the views a query
names (and the ones those are built on), so a query on ``sequences`` opens no samples file; in
:func:`write_catalog`'s ``lake.duckdb`` every view is stored as SQL text and bound when a query
uses it. A view whose files do not exist yet (no eval report, no run) is empty, with its
columns.

``lake.duckdb`` resolves its relative paths against the working directory (DuckDB's rule):
open it from the lake folder, or ``SET file_search_path = '/path/to/LAKE'`` first. The catalog
is a snapshot of which views are empty: make it again after a first ``train`` or ``eval``.

A lake on object storage (``--lake s3://bucket/prefix``, worked on through a stage,
:mod:`riotlog.stage`) is read where it is: a view's files are the objects the stage's listing
has under its glob, each read from the stage's local copy where the stage holds it in step
with its object (pulled by this command or an earlier one), else from its ``s3://`` URL,
through :func:`s3_filesystem` (obstore's fsspec filesystem, the store's endpoint and
credentials: DuckDB's own httpfs extension is not needed). DuckDB reads a remote Parquet
file by ranges, one GET each (:class:`_Ranges`, counted in :func:`riotlog.store.stats`):
its footer, then the column chunks a query uses. ``sql`` and ``catalog`` pull nothing into
the stage (:data:`riotlog.app.remote.PULLS`). The ``lake.duckdb`` of such a
lake is an object of the lake whose views name ``s3://`` globs: any DuckDB client with the
httpfs extension and an S3 secret for the endpoint opens it (README, "SQL over the whole
lake").
"""

from __future__ import annotations

import csv
import fnmatch
import functools
import io
import json
import math
import re
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from riotlog import atomic, geometry, stage, store
from riotlog.errors import QueryError, RiotlogError
from riotlog.lake import tables
from riotlog.schemas import names, runinfo
from riotlog.schemas import tables as ts

FORMATS = ("table", "csv", "json")
TABLE_MAX_ROWS = 100  #: rows the ``table`` format prints; csv, json and --out have them all

_LAST_DIR = r"([^/\\]+)[/\\][^/\\]+$"  # the folder a file is in
_STEM = r"([^/\\]+)\.parquet$"


def _honest(column: str = "version") -> str:
    return f"NOT ends_with({column}, '{names.TRUTH_PRIORS_SUFFIX}') AS honest"


FILES = "{files}"  #: where a view's SQL names its files: its glob, or the list it is given


@dataclass(frozen=True)
class View:
    """A view: the glob of its files (relative to the lake), its SQL when they exist (reading
    :data:`FILES`), and its columns when none does. ``needs``: the views its SQL is built on."""

    name: str
    glob: str | None
    sql: str
    empty: pa.Schema
    doc: str
    needs: tuple[str, ...] = ()


#: every Parquet read: a float column may hold NaN whatever its statistics say. pyarrow's
#: min/max leave NaN out, as the format asks; without this DuckDB takes them to mean there is
#: none and folds isnan() to false, isfinite() to true (duckdb/duckdb#25521), so the errors
#: view gave NaN for NULL and `WHERE isnan(ate_m)` found no row of a metrics table with two
_NAN = "can_have_nan = true"


def _str(name: str) -> pa.Field:
    return pa.field(name, pa.string())


def _views(window: int) -> dict[str, View]:
    seqs = f"{names.LAKE_TABLES}/{names.TABLE_SEQUENCES}.parquet"
    samples = f"{names.LAKE_TABLES}/{names.TABLE_SAMPLES}/*.parquet"
    windows = f"{names.LAKE_TABLES}/{names.TABLE_WINDOWS}/*.parquet"
    splits = f"{names.LAKE_SPLITS}/*{names.SPLIT_SUFFIX}"
    runs = f"{names.LAKE_RUNS}/*/{names.RUN_INFO}"
    est = f"{names.LAKE_TABLES}/{names.TABLE_ESTIMATES}/*/*.parquet"
    mets = f"{names.LAKE_REPORTS}/*/{names.REPORT_METRICS}"
    est_schema = pa.schema([_str("version"), *ts.ESTIMATES_SCHEMA,
                            pa.field("honest", pa.bool_())])
    cols = ", ".join(f"'{k}': '{v}'" for k, v in runinfo.SQL_COLUMNS.items())
    err = names.VIEW_ERRORS
    est_version = f"regexp_extract(filename, '{_LAST_DIR}', 1)"
    out = [
        View(names.TABLE_SEQUENCES, seqs, f"SELECT * FROM read_parquet({FILES}, {_NAN})",
             ts.SEQUENCES, "one row a sequence"),
        View(names.TABLE_SAMPLES, samples, f"SELECT * FROM read_parquet({FILES}, {_NAN})",
             ts.SAMPLES, "one row a 100 Hz sample"),
        View(names.TABLE_WINDOWS, windows, f"SELECT * FROM read_parquet({FILES}, {_NAN})",
             ts.windows_schema(window), "one row a window"),
        View(names.VIEW_SPLITS, splits,
             f"SELECT regexp_extract(filename, '{_STEM}', 1) AS name, seq_id, win, start, "
             f"split AS label FROM read_parquet({FILES}, {_NAN}, filename = true)",
             pa.schema([_str("name"), _str("seq_id"), pa.field("win", pa.int32()),
                        pa.field("start", pa.int32()), _str("label")]),
             "one row a labelled window of a saved split"),
        View(names.VIEW_RUNS, runs,
             f"SELECT * FROM read_json({FILES}, columns = {{{cols}}})",
             runinfo.ARROW_SCHEMA, "one row a trained run (run.json)"),
        View(names.TABLE_ESTIMATES, est,
             f"SELECT {est_version} AS version, * EXCLUDE (filename), {_honest(est_version)} "
             f"FROM read_parquet({FILES}, {_NAN}, filename = true, union_by_name = true)",
             est_schema, "one row an estimated sample of a version"),
        View(names.VIEW_METRICS, mets,
             f"SELECT regexp_extract(filename, '{_LAST_DIR}', 1) AS report, "
             f"* EXCLUDE (filename), {_honest()} "
             f"FROM read_parquet({FILES}, {_NAN}, filename = true, union_by_name = true)",
             pa.schema([_str("report"), *ts.EVAL_SCHEMA, pa.field("honest", pa.bool_())]),
             "one row a (report, sequence, version) of riotlog eval"),
    ]
    known = "isfinite(s.pos_x) AND isfinite(e.pos_x)"  # NULL where either has no position
    out.append(View(
        err, None,
        f"SELECT e.version, e.seq_id, e.sample, e.t_ns, "
        f"CASE WHEN {known} THEN {geometry.position_error_sql('e', 's')} END AS error_m, "
        f"CASE WHEN {known} THEN {geometry.position_error_sql('e', 's', dims=3)} END AS error_3d_m, "
        f"s.flags, e.honest FROM {names.TABLE_ESTIMATES} e "
        f"JOIN {names.TABLE_SAMPLES} s USING (seq_id, t_ns)",
        pa.schema([]), "per estimated sample and version: the position error (x-y plane, m)",
        needs=(names.TABLE_ESTIMATES, names.TABLE_SAMPLES)))
    return {v.name: v for v in out}


VIEW_NAMES = tuple(_views(names.DEFAULT_WINDOW))


def _check_lake(lake: Path) -> Path:
    lake = Path(lake)
    if not stage.exists(tables.sequences_path(lake)):
        raise RiotlogError(f"{_shown(lake, None)}: not a lake (no "
                           f"{tables.sequences_path(lake).relative_to(lake)}; run riotlog ingest "
                           "first)")
    return lake.resolve()


# --- a lake on object storage -----------------------------------------------------------------

class _Ranges:
    """An object read by ranges, one GET a read (counted in :func:`riotlog.store.stats`), each
    thread at a position of its own. DuckDB's Python filesystem reads one handle from several
    threads at once, each a ``seek`` then a ``read``; obstore's buffered file has one
    position, so a thread read where another had just sought (bytes of the wrong offset:
    "TProtocolException: Invalid data")."""

    def __init__(self, fs: Any, path: str, size: int) -> None:
        self.fs, self.path, self.size = fs, path, size
        self._at = threading.local()
        self.closed = False

    def tell(self) -> int:
        return getattr(self._at, "pos", 0)

    def seek(self, loc: int, whence: int = 0) -> int:
        base = {0: 0, 1: self.tell(), 2: self.size}[whence]
        self._at.pos = max(0, base + loc)
        return self._at.pos

    def read(self, length: int = -1) -> bytes:
        start = self.tell()
        end = self.size if length is None or length < 0 else min(self.size, start + length)
        if end <= start:
            return b""
        data = self.fs.cat_file(self.path, start=start, end=end)
        store.add_stats({"requests": 1, "bytes_down": len(data)})
        self._at.pos = start + len(data)
        return data

    def close(self) -> None:
        self.closed = True

    def __enter__(self) -> _Ranges:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


@functools.cache
def _fsspec_class() -> type:
    from obstore.fsspec import FsspecStore

    class S3Files(FsspecStore):  # type: ignore[misc]
        """obstore's fsspec filesystem for DuckDB: its ``glob`` also takes the ``s3://`` URLs
        DuckDB passes it (obstore 0.12 finds nothing for a pattern with its protocol), and a
        file opened to read is read by ranges from any thread (:class:`_Ranges`)."""

        def glob(self, path: str, **kwargs: Any) -> Any:
            store.add_stats({"requests": 1})  # a listing (more past 1000 objects)
            found = super().glob(str(path).removeprefix(store.SCHEME), **kwargs)
            return found if isinstance(found, dict) else [store.SCHEME + p for p in found]

        def _open(self, path: str, mode: str = "rb", **kwargs: Any) -> Any:
            if mode != "rb":
                return super()._open(path, mode, **kwargs)
            store.add_stats({"requests": 1})  # its size: a HEAD
            return _Ranges(self, path, int(self.size(path)))

    return S3Files


def s3_filesystem() -> Any:
    """An fsspec filesystem of ``s3://`` URLs for DuckDB (``con.register_filesystem``), with the
    endpoint and credentials of :class:`riotlog.store.Store`: the environment's
    (``AWS_ENDPOINT_URL``, ``AWS_ACCESS_KEY_ID``, ...; an ``http://`` endpoint allowed)."""
    return _fsspec_class()("s3", config=store.s3_config(), client_options=store.client_options())


def _glob_keys(s: stage.Stage, glob: str) -> list[str]:
    """The keys of the stage's listing that ``glob`` (a view's, relative to the lake, ``*``
    within one path part as in DuckDB) matches, sorted."""
    parts = glob.split("/")
    return sorted(k for k in s.remote if not stage.private(k)
                  and len(k.split("/")) == len(parts)
                  and all(fnmatch.fnmatchcase(a, b) for a, b in zip(k.split("/"), parts)))


def _where(s: stage.Stage, key: str) -> str:
    """Where DuckDB reads an object of a staged lake: the stage's copy where it is the object's
    copy, else the object's URL."""
    return str(s.path(key)) if s._in_step(key) else s.store.key_url(key)


def _window(lake: Path, con) -> int:
    s = stage.active(lake)
    if s is not None:
        keys = _glob_keys(s, f"{names.LAKE_TABLES}/{names.TABLE_WINDOWS}/*.parquet")
        if not keys:
            return names.DEFAULT_WINDOW
        row = con.execute("SELECT decode(value) FROM parquet_kv_metadata(?) WHERE key = 'window'",
                          [_where(s, keys[0])]).fetchall()
        return int(row[0][0]) if row else names.DEFAULT_WINDOW
    try:
        meta = pq.read_schema(next((tables.tables_dir(lake) / names.TABLE_WINDOWS).glob("*.parquet")))
        return int((meta.metadata or {}).get(b"window", names.DEFAULT_WINDOW))
    except StopIteration:
        return names.DEFAULT_WINDOW


def _has_files(lake: Path, glob: str | None) -> bool:
    if glob is None:
        return True
    s = stage.active(lake)
    if s is not None:
        return bool(_glob_keys(s, glob))
    return next(iter(lake.glob(glob)), None) is not None


def _list(paths: list[str]) -> str:
    return "[" + ", ".join(f"'{_quote(p)}'" for p in paths) + "]"


def _source(lake: Path, view: View, files: dict[str, list[Path]], *,
            catalog: bool = False) -> str | None:
    """What the view's :data:`FILES` stands for: the files ``files`` names for it, or its
    glob; None where it has none (it is made empty). On a staged lake, the glob's objects
    (:func:`_where` each is read), or for ``catalog`` the glob as an ``s3://`` URL."""
    if view.name in files:
        listed = files[view.name]
        return _list([str(Path(p).resolve()) for p in listed]) if listed else None
    if not _has_files(lake, view.glob):
        return None
    s = stage.active(lake)
    if s is None:
        return f"'{view.glob}'"
    if catalog:
        return f"'{_quote(s.store.key_url(str(view.glob)))}'"
    return _list([_where(s, k) for k in _glob_keys(s, str(view.glob))])


def _create(con, lake: Path, views: dict[str, View], wanted: list[str],
            files: dict[str, list[Path]], *, catalog: bool = False) -> list[str]:
    """Create the ``wanted`` views and those they need; returns the ones made empty."""
    import duckdb

    empty = []
    done: set[str] = set()

    def make(name: str) -> None:
        if name in done:
            return
        view = views[name]
        for dep in view.needs:
            make(dep)
        source = _source(lake, view, files, catalog=catalog)
        if source is not None:
            try:
                con.execute(f"CREATE VIEW {name} AS {view.sql.replace(FILES, source)}")
            except duckdb.Error as e:
                raise RiotlogError(f"{_shown(lake, view.glob)}: view {name}: "
                                   f"{_one_line(e)}") from e
        else:
            holder = f"_empty_{name}"
            con.register(f"{holder}_arrow", view.empty.empty_table())
            con.execute(f"CREATE TABLE {holder} AS SELECT * FROM {holder}_arrow")
            con.unregister(f"{holder}_arrow")
            con.execute(f"CREATE VIEW {name} AS SELECT * FROM {holder}")
            empty.append(name)
        done.add(name)

    for name in wanted:
        make(name)
    return empty


def _shown(lake: Path, glob: str | None) -> str:
    """The lake (or a glob of it) as the user named it: a staged lake's URL."""
    s = stage.active(lake)
    if s is not None:
        return s.store.key_url(glob) if glob else s.url
    return str(lake / (glob or ""))


def _session(con, lake: Path) -> None:
    """Resolve the connection's relative paths against the lake; a staged lake's ``s3://``
    URLs through :func:`s3_filesystem`, without DuckDB's external file cache: it reads a
    remote file in blocks of up to 2 MiB around each read, so a query on one column of the
    real lake's samples downloaded 62 of their 75 MB (0.5 MB without it)."""
    con.execute(f"SET file_search_path = '{_quote(str(lake))}'")
    if stage.active(lake) is not None:
        con.register_filesystem(s3_filesystem())
        con.execute("SET enable_external_file_cache = false")


def views_named(sql: str) -> list[str]:
    """The lake's views ``sql`` names. DuckDB's parser answers without the views; where it
    cannot, a word match outside comments, which may only over-count."""
    import duckdb

    try:
        found = set(duckdb.connect().get_table_names(sql, qualified=False))
    except duckdb.Error:
        code = re.sub(r"--[^\n]*", "", sql)
        found = {v for v in VIEW_NAMES if re.search(rf"\b{v}\b", code, re.IGNORECASE)}
    return [v for v in VIEW_NAMES if v in {f.lower() for f in found}]


def connect(lake: Path, wanted: list[str] | None = None, *,
            files: dict[str, list[Path]] | None = None):
    """An in-memory DuckDB connection on ``lake`` with the ``wanted`` views (default all),
    its relative paths resolved against the lake: the one builder of a lake's views, for
    ``riotlog sql`` and for the splits' queries (:mod:`riotlog.lake.splits`).

    ``files``: for the views it names, the very files to read (a split reads the sequences
    sequences.parquet lists, no stray file a glob would find); an empty list makes the view
    empty, with its columns. On a staged lake (``s3://``) the other views read the objects of
    the stage's listing, where they are (the module's docstring)."""
    import duckdb

    lake = _check_lake(lake)
    con = duckdb.connect()
    _session(con, lake)
    _create(con, lake, _views(_window(lake, con)),
            list(VIEW_NAMES if wanted is None else wanted), files or {})
    return con


def _quote(text: str) -> str:
    return text.replace("'", "''")


def _one_line(text: object) -> str:
    return " ".join(str(text).split())


def run_query(lake: Path, sql: str) -> pa.Table | None:
    """Run ``sql`` (one or more statements) on the lake's views; the last statement's result,
    or None when it returns none. DuckDB's refusal is a :class:`QueryError` in one line."""
    import duckdb

    if not sql.strip():
        raise QueryError("empty query")
    try:
        statements = duckdb.connect().extract_statements(sql)
    except duckdb.Error as e:
        raise QueryError(_one_line(e)) from e
    con = connect(lake, views_named(sql))
    try:
        for st in statements[:-1]:
            con.execute(st.query)
        rel = con.sql(statements[-1].query)
        if rel is None:
            return None
        out = rel.to_arrow_table() if hasattr(rel, "to_arrow_table") else rel.arrow()
        return out.read_all() if isinstance(out, pa.RecordBatchReader) else out
    except duckdb.Error as e:
        raise QueryError(_one_line(e)) from e
    finally:
        con.close()


# --- output -----------------------------------------------------------------------------------

def _cell(v: object) -> str:
    if v is None:
        return "NULL"
    if isinstance(v, float):
        return "nan" if math.isnan(v) else f"{v:.6g}"
    return str(v)


def format_table(result: pa.Table, max_rows: int = TABLE_MAX_ROWS) -> str:
    """Aligned text: a header, a rule, the rows (numbers right-aligned), and a line saying how
    many rows were left out past ``max_rows``."""
    cols = result.column_names
    rows = result.slice(0, max_rows).to_pylist()
    cells = [[_cell(r[c]) for c in cols] for r in rows]
    numeric = [pa.types.is_integer(f.type) or pa.types.is_floating(f.type) for f in result.schema]
    widths = [max([len(c)] + [len(row[i]) for row in cells]) for i, c in enumerate(cols)]

    def line(values: list[str]) -> str:
        return "  ".join(v.rjust(w) if num else v.ljust(w)
                         for v, w, num in zip(values, widths, numeric)).rstrip()

    out = [line(cols), "  ".join("-" * w for w in widths)] + [line(r) for r in cells]
    more = result.num_rows - len(rows)
    out.append(f"({result.num_rows} row{'s' if result.num_rows != 1 else ''}"
               + (f"; {more} not shown: --format csv or --out FILE.parquet has them all)"
                  if more else ")"))
    return "\n".join(out)


def _plain(v: object) -> object:
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, dict):
        return {k: _plain(x) for k, x in v.items()}
    if isinstance(v, list):
        return [_plain(x) for x in v]
    return v


def format_csv(result: pa.Table) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(result.column_names)
    for r in result.to_pylist():
        w.writerow(["" if v is None else (json.dumps(_plain(v)) if isinstance(v, (list, dict))
                                          else v) for v in r.values()])
    return buf.getvalue().rstrip("\n")


def format_json(result: pa.Table) -> str:
    """A JSON array of row objects; NaN and infinities become null (JSON has neither)."""
    return json.dumps([_plain(r) for r in result.to_pylist()], default=str, indent=1)


def format_result(result: pa.Table, fmt: str) -> str:
    if fmt not in FORMATS:
        raise RiotlogError(f"--format {fmt!r}: expected one of {', '.join(FORMATS)}")
    return {"table": format_table, "csv": format_csv, "json": format_json}[fmt](result)


def write_result(result: pa.Table, out: Path) -> None:
    if out.suffix != ".parquet":
        raise RiotlogError(f"--out {out}: expected a .parquet file")
    atomic.write_parquet(out, result)


def read_sql_file(path: Path) -> str:
    try:
        return Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        raise RiotlogError(f"{path}: cannot read the query ({_one_line(e)})") from e


# --- the catalog ------------------------------------------------------------------------------

@dataclass(frozen=True)
class Catalog:
    path: Path
    views: list[str]
    empty: list[str]  #: views with no files yet: empty, with their columns
    url: str | None = None  #: on a lake on object storage: the catalog's object

    def how_to_open(self) -> str:
        """One line: how a DuckDB client opens this catalog."""
        if self.url is None:
            return f"open it from the lake folder: cd {self.path.parent} && duckdb {self.path.name}"
        return (f"open it in a DuckDB client with the httpfs extension and an S3 secret for "
                f"the bucket's endpoint: ATTACH '{self.url}' AS lake (READ_ONLY); USE lake")


def write_catalog(lake: Path) -> Catalog:
    """Write ``LAKE/lake.duckdb`` (atomically) holding every view, paths relative to the lake;
    on a staged lake (object storage), the object ``lake.duckdb`` whose views name the
    ``s3://`` globs of the lake's objects."""
    import duckdb

    lake = _check_lake(lake)
    path = lake / names.CATALOG_FILE
    tmp = atomic.temp_path(path)
    for p in (tmp, Path(f"{tmp}.wal")):
        p.unlink(missing_ok=True)
    try:
        con = duckdb.connect(str(tmp))
        try:
            _session(con, lake)
            empty = _create(con, lake, _views(_window(lake, con)), list(VIEW_NAMES), {},
                            catalog=True)
            con.execute("CHECKPOINT")
        finally:
            con.close()
        atomic.commit(tmp, path)
    except duckdb.Error as e:
        raise RiotlogError(f"{_shown(lake, names.CATALOG_FILE)}: cannot write the catalog "
                           f"({_one_line(e)})") from e
    finally:
        for p in (tmp, Path(f"{tmp}.wal")):
            p.unlink(missing_ok=True)
    s = stage.active(lake)
    return Catalog(path, list(VIEW_NAMES), empty,
                   s.store.key_url(names.CATALOG_FILE) if s is not None else None)
