-- oxiod: the dataset's own Train.txt / Test.txt lists, whole sequences; no window leaks.
--
-- A sequence listed in its scene's Test.txt (sequences.official_part = 'test') is test.
-- Validation comes from the train part without leakage: of the n sequences listed in a
-- Train.txt, the first max(1, round(0.15 n)) by md5('<seed>/<seq_id>') are val (none if
-- n < 2), the rest train. Sequences in neither list (multi devices, multi users, large
-- scale have no lists) are assigned like by-sequence, among themselves: the first
-- max(1, round(0.15 m)) of the m by the same md5 order are test (none if m < 2), the next
-- as many val (none if m < 3), the rest train. Whole sequences never share a sample.
--
-- @param seed integer = 0: seed of the md5 order of the val and unlisted assignments
WITH ranked AS (
    SELECT seq_id, coalesce(official_part, '') AS listed,
           row_number() OVER (PARTITION BY coalesce(official_part, '')
                              ORDER BY md5(concat_ws('/', ${seed}, seq_id)), seq_id) - 1 AS r,
           count(*) OVER (PARTITION BY coalesce(official_part, '')) AS n
    FROM sequences
)
SELECT seq_id,
       CASE WHEN listed = 'test' THEN 'test'
            WHEN listed = 'train' THEN
                CASE WHEN n >= 2 AND r < greatest(1, round(0.15 * n)) THEN 'val' ELSE 'train' END
            WHEN n >= 2 AND r < greatest(1, round(0.15 * n)) THEN 'test'
            WHEN n >= 3 AND r < 2 * greatest(1, round(0.15 * n)) THEN 'val'
            ELSE 'train' END AS split
FROM ranked
