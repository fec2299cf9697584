"""Atomic writes: temporary names, concurrent writers of one path, stale files."""

from __future__ import annotations

import os
import subprocess
import sys
import threading

import pytest

from riotlog import atomic


def test_temporary_names_differ_between_threads_and_calls(tmp_path):
    path = tmp_path / "x.bin"
    names = []
    t = threading.Thread(target=lambda: names.append(atomic.temp_path(path)))
    t.start()
    t.join()
    names += [atomic.temp_path(path), atomic.temp_path(path)]
    assert len(set(names)) == 3
    assert all(p.parent == tmp_path and p.name.startswith(".x.bin") for p in names)


def test_threads_writing_one_path_never_collide(tmp_path):
    """Eight threads each replace one file 30 times: no write fails, the file always
    holds one writer's whole content and no temporary file is left."""
    path = tmp_path / "shared.bin"
    start = threading.Barrier(8)
    errors: list[BaseException] = []

    def writer(k: int) -> None:
        start.wait()
        try:
            for i in range(30):
                atomic.write_bytes(path, bytes([k]) * (1000 + 97 * i))
        except BaseException as e:  # noqa: BLE001 - collected and asserted below
            errors.append(e)

    threads = [threading.Thread(target=writer, args=(k,)) for k in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors == []
    data = path.read_bytes()
    assert len(set(data)) == 1 and (len(data) - 1000) % 97 == 0
    assert [p.name for p in tmp_path.iterdir()] == ["shared.bin"]


def test_remove_stale_spares_live_writers_and_clears_dead_ones(tmp_path):
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True)
    dead_pid = int(dead.stdout)
    live = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        stale = tmp_path / f".a.bin{atomic.TMP_MARK}{dead_pid}-1-0"
        busy = tmp_path / f".b.bin{atomic.TMP_MARK}{live.pid}-1-0"
        for p in (stale, busy):
            p.write_bytes(b"x")
        assert atomic.remove_stale(tmp_path) == 1
        assert not stale.exists() and busy.exists()
    finally:
        live.kill()
        live.wait()


def test_the_kill_hook_stops_the_process_before_the_rename(tmp_path):
    """With KILL_AT_ENV=2 the second write's temporary file is complete but never renamed."""
    code = ("import sys; from riotlog import atomic; "
            "[atomic.write_bytes(sys.argv[1] + f'/{i}.bin', b'x' * 10) for i in range(3)]")
    r = subprocess.run([sys.executable, "-c", code, str(tmp_path)], capture_output=True,
                       env={**os.environ, atomic.KILL_AT_ENV: "2"}, timeout=60)
    assert r.returncode == -9
    assert sorted(p.name for p in tmp_path.iterdir() if not p.name.startswith(".")) == ["0.bin"]
    assert atomic.remove_stale(tmp_path) == 1


def test_atomic_path_appears_only_when_the_block_succeeds(tmp_path):
    path = tmp_path / "sub" / "t.bin"
    with pytest.raises(RuntimeError, match="writer failed"):
        with atomic.atomic_path(path) as tmp:
            tmp.write_bytes(b"half")
            raise RuntimeError("writer failed")
    assert not path.exists() and list(path.parent.iterdir()) == []
    with atomic.atomic_path(path) as tmp:
        tmp.write_bytes(b"whole")
    assert path.read_bytes() == b"whole" and [p.name for p in path.parent.iterdir()] == ["t.bin"]


def test_write_parquet_keeps_the_callers_options_and_leaves_nothing_when_it_fails(tmp_path):
    import pyarrow as pa
    import pyarrow.parquet as pq
    import pytest

    table = pa.table({"s": ["a", "b", "a"], "x": [1.0, 2.0, 3.0]})
    path = tmp_path / "sub" / "t.parquet"
    size = atomic.write_parquet(path, table, compression="lz4", use_dictionary=["s"])
    assert size == path.stat().st_size
    assert pq.read_table(path).equals(table)
    col = pq.ParquetFile(path).metadata.row_group(0).column(0)
    assert col.compression == "LZ4" and "RLE_DICTIONARY" in col.encodings
    before = path.read_bytes()
    with pytest.raises(Exception):
        atomic.write_parquet(path, table, compression="no-such-codec")
    assert path.read_bytes() == before  # the old content, whole
    assert [p.name for p in path.parent.iterdir()] == ["t.parquet"]  # no temporary file left
