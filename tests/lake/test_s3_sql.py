"""SQL over a lake on object storage: ``riotlog sql``, ``catalog``, ``split`` and ``splits`` on
an ``s3://`` lake (moto's S3 server on 127.0.0.1, the ``s3_lake`` fixture) against a local lake
of the same corpus: the same rows, the same split file to the byte, the catalog an object of
the lake whose views name its objects, and ``sql`` pulling no table into the stage (it reads
the objects where they are)."""

from __future__ import annotations

import hashlib
import io
import json
import threading
from datetime import datetime, timezone
from pathlib import Path

import duckdb
import pyarrow.parquet as pq
import pytest

from riotlog import stage, store
from riotlog.app import remote
from riotlog.app.cli import main
from riotlog.lake import catalog, splits
from riotlog.schemas import names
from tests.helpers.raw import write_pair

SPECS = [("handheld/data1", 1, 600), ("pocket/data1", 1, 500), ("trolley/data1", 1, 450)]

#: a query a view (errors included), each in an order of its own: the rows compared as JSON
QUERIES = [
    "select * from sequences order by seq_id",
    "select * from samples order by seq_id, sample",
    "select * from windows order by seq_id, win",
    "select name, seq_id, win, start, label from splits order by all",
    "select version, model, split, epochs, best_val_loss, config from runs",
    "select * from estimates order by version, seq_id, sample",
    "select * exclude (report) from metrics order by seq_id, version",
    "select version, seq_id, sample, error_m, error_3d_m, flags from errors order by all",
]

RUN = {"version": "r1", "model": "riot", "split": "by-sequence", "epochs": 2,
       "best_val_loss": 0.25, "config": {"model": {"d_model": 8}}}


def _cli(capsys: pytest.CaptureFixture[str], *argv: str) -> str:
    capsys.readouterr()
    rc = main(list(argv))
    captured = capsys.readouterr()
    assert rc == 0, captured.err
    return captured.out


def _corpus(base: Path) -> Path:
    root = base / "oxiod"
    for i, (rel, k, n) in enumerate(SPECS):
        write_pair(root, rel, k, n=n, seed=i)
    return root


def _ingest(capsys, root: Path, local: Path, url: str) -> None:
    for lake in (str(local), url):
        _cli(capsys, "ingest", str(root), "--lake", lake)


def _stage_files(cache: Path) -> list[str]:
    """The lake files a stage's folder in ``cache`` holds (not the stage's own)."""
    out = []
    for p in sorted(cache.rglob("*")):
        rel = p.relative_to(cache).parts[1:]  # under the stage's folder
        if p.is_file() and rel and not stage.private("/".join(rel)):
            out.append("/".join(rel))
    return out


def _fresh_cache(monkeypatch, tmp_path: Path, name: str) -> Path:
    cache = tmp_path / name
    monkeypatch.setenv(stage.CACHE_ENV, str(cache))
    return cache


def test_sql_on_an_s3_lake_gives_the_local_lakes_rows_and_pulls_nothing(
        s3_lake, tmp_path, monkeypatch, capsys):
    """Every view (a split, estimates, an eval report and a run in both lakes) gives the rows the
    local lake's gives; from a fresh stage, ``sql`` downloads no object (the listing only:
    every table read by its URL), and from the stage of the commands that made the lake (its
    copies in step) the same rows again."""
    root, local = _corpus(tmp_path), tmp_path / "local"
    _ingest(capsys, root, local, s3_lake)
    for lake in (str(local), s3_lake):
        _cli(capsys, "split", "by-sequence", "--lake", lake)
        _cli(capsys, "infer", "stationary", "--lake", lake, "--split", "by-sequence")
        _cli(capsys, "eval", "--lake", lake, "--no-plots")
    (local / names.LAKE_RUNS / "r1").mkdir(parents=True)
    (local / names.LAKE_RUNS / "r1" / names.RUN_INFO).write_text(json.dumps(RUN))
    store.Store(s3_lake).put(f"{names.LAKE_RUNS}/r1/{names.RUN_INFO}", json.dumps(RUN).encode())

    want = [_cli(capsys, "sql", "--lake", str(local), q, "--format", "json") for q in QUERIES]
    assert all(json.loads(w) for w in want), "every view has rows to compare"
    warm = _cli(capsys, "sql", "--lake", s3_lake, QUERIES[1], "--format", "json")
    assert warm == want[1]

    cache = _fresh_cache(monkeypatch, tmp_path, "sql-cache")
    for q, w in zip(QUERIES, want):
        assert _cli(capsys, "sql", "--lake", s3_lake, q, "--format", "json") == w, q
    assert _stage_files(cache) == [], "sql pulled objects into its stage"
    # and of the objects, the ranges it needs: a column and the footers
    samples = store.Store(s3_lake).list(f"{names.LAKE_TABLES}/{names.TABLE_SAMPLES}/")
    store.reset_stats()
    _cli(capsys, "sql", "--lake", s3_lake, "select sum(acc_x) from samples")
    read = store.stats()["bytes_down"]
    assert 0 < read < sum(o.size for o in samples.values()) / 2, (read, samples)

    # an object changed behind the warm stage: its copy there is no longer read, the object is
    monkeypatch.setenv(stage.CACHE_ENV, str(tmp_path / "stage-cache"))
    key = f"{names.LAKE_TABLES}/{names.TABLE_SAMPLES}/pocket-data1-1.parquet"
    buf = io.BytesIO()
    pq.write_table(pq.read_table(local / key).slice(0, 100), buf)
    store.Store(s3_lake).put(key, buf.getvalue())
    count = "select count(*) as n from samples where seq_id = 'pocket-data1-1'"
    assert json.loads(_cli(capsys, "sql", "--lake", s3_lake, count, "--format", "json")) == [{"n": 100}]


def test_sql_on_an_s3_prefix_without_a_lake_is_one_line_naming_the_url(s3_lake, capsys):
    """As on a folder (exit status 2, tests/lake/test_catalog.py), the URL named."""
    assert main(["sql", "--lake", s3_lake, "select 1"]) == 2
    err = capsys.readouterr().err.strip()
    assert err == (f"riotlog: error: {s3_lake}: not a lake (no {names.LAKE_TABLES}/"
                   f"{names.TABLE_SEQUENCES}.parquet; run riotlog ingest first)")


def test_catalog_on_an_s3_lake_is_an_object_whose_views_name_the_objects(
        s3_lake, tmp_path, monkeypatch, capsys):
    """``riotlog catalog`` puts ``lake.duckdb`` into the bucket; downloaded and opened by a
    DuckDB that reaches the bucket (here obstore's filesystem, where a user's DuckDB has
    httpfs), its views read the lake's objects by their ``s3://`` globs and give the local
    catalog's rows; the stage pulled nothing for it."""
    root, local = _corpus(tmp_path), tmp_path / "local"
    _ingest(capsys, root, local, s3_lake)
    _cli(capsys, "catalog", "--lake", str(local))
    cache = _fresh_cache(monkeypatch, tmp_path, "catalog-cache")
    out = _cli(capsys, "catalog", "--lake", s3_lake)
    obj = f"{s3_lake}/{names.CATALOG_FILE}"
    assert out.splitlines()[0].startswith(f"wrote {obj}: views ")
    assert f"ATTACH '{obj}'" in out.splitlines()[1]
    assert _stage_files(cache) == [names.CATALOG_FILE]  # written, published, nothing pulled

    data, _ = store.Store(s3_lake).get(names.CATALOG_FILE)
    copy = tmp_path / "downloaded.duckdb"
    copy.write_bytes(data)
    con = duckdb.connect(str(copy), read_only=True)
    con.register_filesystem(catalog.s3_filesystem())
    views = dict(con.execute("select view_name, sql from duckdb_views() where not internal")
                 .fetchall())
    assert set(catalog.VIEW_NAMES) <= set(views)
    for table, glob in ((names.TABLE_SEQUENCES, f"{names.TABLE_SEQUENCES}.parquet"),
                        (names.TABLE_SAMPLES, f"{names.TABLE_SAMPLES}/*.parquet"),
                        (names.TABLE_WINDOWS, f"{names.TABLE_WINDOWS}/*.parquet")):
        assert f"read_parquet('{s3_lake}/{names.LAKE_TABLES}/{glob}'" in views[table], views[table]
    mine = duckdb.connect(str(local / names.CATALOG_FILE), read_only=True)
    mine.execute(f"SET file_search_path = '{local}'")
    for q in QUERIES[:3]:
        assert con.execute(q).fetchall() == mine.execute(q).fetchall(), q
    con.close()
    mine.close()


class _Clock(datetime):
    """A split records when it was made: both lakes' splits made at one instant."""

    @classmethod
    def now(cls, tz=None):  # type: ignore[no-untyped-def, override]
        return datetime(2026, 12, 1, 12, 0, 0, tzinfo=timezone.utc)


def test_split_on_an_s3_lake_is_the_local_lakes_split_to_the_byte(
        s3_lake, tmp_path, monkeypatch, capsys):
    """The splits' SQL runs unchanged on the stage's copies of the three tables it hashes
    (and no log is pulled for it); the split object has the sha256 of the split made on the
    local lake, and ``riotlog splits`` lists it as the local lake's."""
    monkeypatch.setattr(splits, "datetime", _Clock)
    root, local = _corpus(tmp_path), tmp_path / "local"
    _ingest(capsys, root, local, s3_lake)
    cache = _fresh_cache(monkeypatch, tmp_path, "split-cache")
    argv = ["kfold", "--builtin", "kfold", "--param", "fold=1", "--param", "folds=3"]
    for lake in (str(local), s3_lake):
        _cli(capsys, "split", *argv, "--lake", lake)
        _cli(capsys, "split", "by-sequence", "--lake", lake)
    pulled = _stage_files(cache)
    assert not [k for k in pulled if k.startswith(names.LAKE_LOGS + "/")], pulled
    assert f"{names.LAKE_TABLES}/{names.TABLE_SAMPLES}/handheld-data1-1.parquet" in pulled

    bucket = store.Store(s3_lake)
    for name in ("kfold", "by-sequence"):
        key = f"{names.LAKE_SPLITS}/{name}{names.SPLIT_SUFFIX}"
        data, _ = bucket.get(key)
        assert (hashlib.sha256(data).hexdigest()
                == hashlib.sha256((local / key).read_bytes()).hexdigest()), name

    _fresh_cache(monkeypatch, tmp_path, "splits-cache")
    rows = [_cli(capsys, "splits", "--lake", lake).splitlines()[1:] for lake in (str(local), s3_lake)]
    assert rows[0] == rows[1] and any("kfold" in r for r in rows[1])


def test_pulls_of_the_sql_commands():
    """What each command pulls first: sql and catalog nothing, split the tables it hashes,
    splits the splits (and each the sequences table it checks the lake by)."""
    seqs = f"{names.LAKE_TABLES}/{names.TABLE_SEQUENCES}.parquet"
    keys = [seqs, f"{names.LAKE_TABLES}/{names.TABLE_SAMPLES}/a.parquet",
            f"{names.LAKE_TABLES}/{names.TABLE_WINDOWS}/a.parquet",
            f"{names.LAKE_TABLES}/{names.TABLE_ESTIMATES}/v/a.parquet",
            f"{names.LAKE_SPLITS}/s.parquet", f"{names.LAKE_LOGS}/a.mcap",
            f"{names.LAKE_RUNS}/r/{names.RUN_INFO}", names.CATALOG_FILE]
    pulled = {c: [k for k in keys if remote.PULLS[c](k)] for c in ("sql", "catalog", "split", "splits")}
    assert pulled == {"sql": [], "catalog": [], "split": keys[:3],
                      "splits": [seqs, f"{names.LAKE_SPLITS}/s.parquet"]}


def test_an_object_read_from_two_threads_at_once_gives_each_its_own_bytes(s3_lake):
    """DuckDB reads one handle from several threads, each a seek then a read: a thread's read
    must give the bytes where it sought, whatever another thread sought meanwhile (obstore's
    buffered file has one position: the real lake's errors view read bytes of the wrong
    offset)."""
    data = bytes(range(256)) * 8192  # 2 MiB: more than obstore's read buffer
    store.Store(s3_lake).put("blob", data)
    handle = catalog.s3_filesystem().open(f"{s3_lake}/blob", "rb")
    sought = [threading.Event(), threading.Event()]
    got: dict[int, bytes] = {}

    def reader(i: int, at: int) -> None:
        if i == 1:
            sought[0].wait(10)
        handle.seek(at)
        sought[i].set()
        sought[1 - i].wait(10)  # the other thread seeks between this seek and this read
        got[i] = handle.read(1000)

    threads = [threading.Thread(target=reader, args=(i, at))
               for i, at in enumerate((5, 1_500_001))]
    for t in threads:
        t.start()
    for t in threads:
        t.join(20)
    assert got == {0: data[5:1005], 1: data[1_500_001:1_501_001]}
