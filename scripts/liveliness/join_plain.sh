#!/bin/bash
# Four plain rclpy nodes (stock executor, a 200 Hz timer each; one with only the timer,
# a reliable transient-local writer and a reader, a best-effort pub/sub) at SCHED_FIFO 30,
# then three participants joining for 3 s each. Each node prints its timer gaps > 15 ms.
# usage: scripts/liveliness/join_plain.sh   (root for chrt; nothing else of the graph running)
cd "$(dirname "$0")"
export ROS_DOMAIN_ID=${ROS_DOMAIN_ID:-88}
P=${PYTHON:-../../.venv/bin/python}
OUT=../../out/liveliness/join_plain; mkdir -p $OUT; rm -f $OUT/*.log
pids=()
for k in timer tl_writer tl_reader be; do
  timeout 60 chrt -f 30 $P join_plain_node.py $k 40 > $OUT/out_$k.log 2>&1 & pids+=($!)
done
sleep 12
for i in 1 2 3; do
  echo "join $(date +%s.%N)" >> $OUT/joins.log
  timeout 20 $P joiner.py $i 3
  echo "left $(date +%s.%N)" >> $OUT/joins.log
  sleep 4
done
wait "${pids[@]}"
cat $OUT/joins.log; grep -H gap $OUT/out_*.log
