-- leave-one-out: the sequences with COLUMN = VALUE to test; the others train, their ends val.
--
-- Test: every window of the sequences whose metadata column `column` (any column of the
-- sequences table, compared as text) equals `value`; an error if there is none.
-- Val: of every other sequence, its last round(0.15 n) windows (by win, n its window count);
-- train: the rest of it. So val leaks at one boundary per sequence: the first val windows
-- overlap the last train windows by window - stride samples (one window each at the default
-- 100/50), and the leakage report counts them. Test never leaks.
-- With column=seq_id this is one fold of "train on the other sequences, test on this one";
-- with column=user value=user2, "unseen user".
--
-- @param column column: the sequences column to hold out by (user, attachment, seq_id, ...)
-- @param value string: the value of that column whose sequences are test
WITH held AS (
    SELECT seq_id FROM sequences WHERE CAST(${column} AS VARCHAR) = ${value}
),
known AS (
    SELECT count(*) FILTER (WHERE seq_id IN (SELECT seq_id FROM held)) AS n_held,
           array_to_string(list_sort(list(DISTINCT CAST(${column} AS VARCHAR)))[1:10], ', ')
               AS some_values
    FROM sequences
),
others AS (
    SELECT seq_id, win, count(*) OVER (PARTITION BY seq_id) AS n
    FROM windows
    WHERE seq_id NOT IN (SELECT seq_id FROM held)
),
labelled AS (
    SELECT seq_id, win, 'test' AS split
    FROM windows
    WHERE seq_id IN (SELECT seq_id FROM held)
    UNION ALL
    SELECT seq_id, win, CASE WHEN win >= n - round(0.15 * n) THEN 'val' ELSE 'train' END
    FROM others
)
SELECT seq_id, win, split
FROM labelled, known
WHERE CASE WHEN n_held = 0
           THEN error('leave-one-out: no sequence has the value ' || ${value}
                      || ' (values: ' || some_values || ')')
           ELSE true END
