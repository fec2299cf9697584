-- kfold: fold ${fold} of ${folds} of a cross-validation, whole sequences stratified by placement group.
--
-- Groups: the attachment (handheld, pocket, handbag, trolley, ...), and the sequences whose
-- ground truth is not the Vicon room's (large scale's Tango walks) a group of their own.
-- The sequences are ordered by group, then by md5('<seed>/<seq_id>') within it, and dealt
-- round-robin to the folds 1..folds: every fold gets its share of every group (within
-- one sequence) and the folds' sizes differ by one sequence at most.
-- Test: the sequences dealt to fold ${fold}, whole. Val: of every other sequence, its last
-- round(0.15 n) windows (by win, n its window count); train: the rest of it. Val is taken
-- from the training folds only, and test never leaks.
--
-- @param folds integer = 4: the number of folds
-- @param fold integer = 1: the fold tested, 1..folds
-- @param seed integer = 0: seed of the order within each group
WITH grouped AS (
    SELECT seq_id,
           CASE WHEN gt_source = 'vicon' THEN attachment ELSE 'large scale' END AS grp
    FROM sequences
),
dealt AS (
    SELECT seq_id,
           (row_number() OVER (ORDER BY grp, md5(concat_ws('/', ${seed}, seq_id)), seq_id) - 1)
               % ${folds} + 1 AS f
    FROM grouped
),
counted AS (
    SELECT seq_id, win, count(*) OVER (PARTITION BY seq_id) AS n
    FROM windows
)
SELECT c.seq_id, c.win,
       CASE WHEN d.f = ${fold} THEN 'test'
            WHEN c.win >= c.n - round(0.15 * c.n) THEN 'val'
            ELSE 'train' END AS split
FROM counted c JOIN dealt d USING (seq_id)
