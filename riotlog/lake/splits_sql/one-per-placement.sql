-- one-per-placement: one sequence of each placement with at least two to test, the others train, their ends val.
--
-- Test: of every attachment (handheld, pocket, handbag, trolley, ...) with two sequences or
-- more, the first by md5('<seed>/<seq_id>'): a model is tested on placements it was trained
-- on, never on one it has not seen. An attachment with one sequence trains only.
-- Val: of every other sequence, its last round(0.15 n) windows (by win, n its window count);
-- train: the rest of it. Val leaks at one boundary per sequence (the first val windows overlap
-- the last train windows by window - stride samples), and the leakage report counts them.
-- Test never leaks. Issue 10's protocol on the real corpus, written out by name, is
-- docs/splits/holdout.sql.
--
-- @param seed integer = 0: seed of the order within each attachment
WITH ranked AS (
    SELECT seq_id,
           row_number() OVER (PARTITION BY attachment
                              ORDER BY md5(concat_ws('/', ${seed}, seq_id)), seq_id) AS r,
           count(*) OVER (PARTITION BY attachment) AS n_same
    FROM sequences
),
held AS (
    SELECT seq_id FROM ranked WHERE r = 1 AND n_same >= 2
),
others AS (
    SELECT seq_id, win, count(*) OVER (PARTITION BY seq_id) AS n
    FROM windows
    WHERE seq_id NOT IN (SELECT seq_id FROM held)
)
SELECT seq_id, win, 'test' AS split
FROM windows
WHERE seq_id IN (SELECT seq_id FROM held)
UNION ALL
SELECT seq_id, win, CASE WHEN win >= n - round(0.15 * n) THEN 'val' ELSE 'train' END
FROM others
