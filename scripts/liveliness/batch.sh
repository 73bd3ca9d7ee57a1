#!/bin/bash
# usage: scripts/liveliness/batch.sh q1|q1x|q2|q3|q3r|q3x|q4|q4n   (each batch < ~3 min;
# nothing else of the graph running meanwhile)
cd "$(dirname "$0")"
export ROS_DOMAIN_ID=${ROS_DOMAIN_ID:-91}
P=${PYTHON:-../../.venv/bin/python}
case "$1" in
  q1) timeout 100 $P run.py q1 --rel be --duration 60
      timeout 100 $P run.py q1 --rel rel --duration 60 ;;
  q2) for s in STOP KILL; do timeout 80 $P run.py q2 --rel ${2:-rel} --signal $s --trials 12; done ;;
  q3) timeout 85 $P run.py q3 --mode msg --duration 60
      timeout 85 $P run.py q3 --mode live --rel ${2:-rel} --duration 60 ;;
esac
case "$1" in
  q3r) timeout 85 $P run.py q3 --mode live --rel rel --duration 60
       timeout 85 $P run.py q3 --mode msg --duration 60 ;;
  q4) for m in live msg; do timeout 70 $P run.py q4 --mode $m --rel rel --duration 32 --joiners 3; done ;;
esac
case "$1" in
  q1x) timeout 60 $P run.py q1 --rel rel --sub-rel be --duration 20 --npubs 2
       timeout 60 $P run.py q1 --rel rel --lease-ms 50 --period 0.005 --duration 20 --npubs 2 ;;
esac
case "$1" in
  q3x) timeout 85 $P run.py q3 --mode none --duration 60
       timeout 85 $P run.py q3 --mode live --rel rel --period 0.005 --duration 60 ;;
esac
case "$1" in
  q4n) for m in live msg; do timeout 70 $P run.py q4 --mode $m --rel rel --duration 32 --joiners 3 --joiner-nice; done ;;
esac
