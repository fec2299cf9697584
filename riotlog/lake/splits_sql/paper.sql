-- paper: the RIOT paper's protocol; unseen sequences to test, the other windows at random 70/20/10.
--
-- "A single sequence was left out for each of the variables as a means of complete, unseen
-- comparison" (paper/riot-paper.tex, Dataset); the rest was "randomly divided into training,
-- validation and test sets" (63,614 / 18,175 / 9,089 windows: 70/20/10).
--
-- Unseen: the variables are attachment, activity, user and device, those of them with more
-- than one value in this lake. For each value of a variable that occurs in at least two
-- sequences (so the value itself is still seen in training), the sequence with the smallest
-- md5('<seed>/<seq_id>') is held out whole and labelled test. A sequence picked for several
-- values is held out once.
-- The rest: every window of the other sequences, ordered by md5('<seed>/<seq_id>/<win>'),
-- the first 70% train, the next 20% val, the last 10% test (exact proportions, rounded down
-- for train and val).
-- md5, not DuckDB's hash(): md5 gives the same split in every DuckDB version.
--
-- This leaks, as the paper's protocol does: windows overlap by window - stride samples, so
-- most val and test windows of the random part share samples with a train window. The
-- leakage report counts them; only the unseen sequences measure generalisation.
--
-- @param seed integer = 0: seed of the held-out choice and of the random 70/20/10 split
WITH vars AS (
    SELECT 'attachment' AS variable, attachment AS value, seq_id FROM sequences
    UNION ALL SELECT 'activity', activity, seq_id FROM sequences
    UNION ALL SELECT 'user', "user", seq_id FROM sequences
    UNION ALL SELECT 'device', device, seq_id FROM sequences
),
varying AS (
    SELECT variable FROM vars GROUP BY variable HAVING count(DISTINCT value) > 1
),
candidates AS (
    SELECT seq_id,
           row_number() OVER (PARTITION BY variable, value
                              ORDER BY md5(concat_ws('/', ${seed}, seq_id)), seq_id) AS pick,
           count(*) OVER (PARTITION BY variable, value) AS n
    FROM vars JOIN varying USING (variable)
),
unseen AS (
    SELECT DISTINCT seq_id FROM candidates WHERE pick = 1 AND n >= 2
),
rest AS (
    SELECT seq_id, win,
           row_number() OVER (ORDER BY md5(concat_ws('/', ${seed}, seq_id, win)), seq_id, win)
               - 1 AS r,
           count(*) OVER () AS n
    FROM windows
    WHERE seq_id NOT IN (SELECT seq_id FROM unseen)
)
SELECT seq_id, win, 'test' AS split
FROM windows
WHERE seq_id IN (SELECT seq_id FROM unseen)
UNION ALL
SELECT seq_id, win,
       CASE WHEN r < n * 7 // 10 THEN 'train'
            WHEN r < n * 9 // 10 THEN 'val'
            ELSE 'test' END AS split
FROM rest
