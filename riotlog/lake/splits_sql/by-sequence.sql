-- by-sequence: whole sequences to train, val and test (about 70/15/15); no window leaks.
--
-- Sequences are ordered by md5('<seed>/<seq_id>'); with n sequences the first
-- max(1, round(0.15 n)) are test (none if n = 1), the next max(1, round(0.15 n)) val (none
-- if n < 3), the rest train, so there is always a train sequence: 2 sequences give one train
-- and one test, 3 give one of each. Two sequences never share a sample, so nothing leaks.
-- md5, not DuckDB's hash(): md5 gives the same split in every DuckDB version.
--
-- @param seed integer = 0: seed of the sequence order
WITH ranked AS (
    SELECT seq_id,
           row_number() OVER (ORDER BY md5(concat_ws('/', ${seed}, seq_id)), seq_id) - 1 AS r,
           count(*) OVER () AS n
    FROM sequences
),
sized AS (
    SELECT seq_id, r,
           CASE WHEN n >= 2 THEN greatest(1, round(0.15 * n)) ELSE 0 END AS n_test,
           CASE WHEN n >= 3 THEN greatest(1, round(0.15 * n)) ELSE 0 END AS n_val
    FROM ranked
)
SELECT seq_id,
       CASE WHEN r < n_test THEN 'test'
            WHEN r < n_test + n_val THEN 'val'
            ELSE 'train' END AS split
FROM sized
