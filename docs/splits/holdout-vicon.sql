-- the holdout split with the large-scale (Tango) sequences out of training: their ground truth's
-- heading convention disagrees with the Vicon marker's by about 155 degrees
select seq_id, win,
  case when seq_id in ('handheld-data1-3', 'trolley-data2-2', 'multi_users-user3-4',
                       'multi_users-user5-9', 'multi_devices-iphone_6-5', 'large_scale-floor4-5')
         then 'test'
       when seq_id like 'large_scale%' then 'unused'
       when start >= 0.85 * max(start) over (partition by seq_id) then 'val'
       else 'train' end as split
from windows
