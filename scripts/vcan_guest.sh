#!/usr/bin/env bash
# Runs inside the QEMU guest of scripts/vcan_vm_test.sh (kept out of the kernel command
# line, which holds 2048 bytes: a longer --exec was cut and the guest hung at boot).
# The host script passes: VENV, PYHOME (their images' mount points), BASE_SCALE,
# READY_REF, MAX_SCALE, CASE_TIMEOUT, TEST_ENV (VAR=value ...), SELECTION (pytest args).
set -u
up() { echo "vcan_vm_test: guest $1 at $(cut -d' ' -f1 /proc/uptime) s"; }
up booted
modprobe virtio_blk && modprobe ext4 || exit 1
for _ in $(seq 100); do [ -b /dev/vda ] && break; sleep 0.1; done
mkdir -p /tmp/wmds_python && mount -o ro /dev/vda /tmp/wmds_python \
  && mount --bind /tmp/wmds_python/venv "$VENV" && mount --bind /tmp/wmds_python/py "$PYHOME" \
  && modprobe vcan && ip link add dev vcan0 type vcan && ip link set up vcan0 \
  && ip link set lo up || exit 1
up 'image mounted, vcan0 up'
# The stretch follows the guest's speed (see the host script): BASE_SCALE at READY_REF s,
# proportionally more on a slower guest, at most MAX_SCALE; the case limit with it.
ready=$(cut -d' ' -f1 /proc/uptime)
scale=$(awk -v t="$ready" -v s="$BASE_SCALE" -v r="$READY_REF" -v m="$MAX_SCALE" \
  'BEGIN { x = s * t / r; if (x < s) x = s; if (x > m) x = m; printf "%d", x + 0.999 }')
case_timeout=$(( CASE_TIMEOUT * scale / BASE_SCALE ))
echo "vcan_vm_test: guest ready at $ready s (quiet: about $READY_REF s): waits, rates and" \
  "time-outs stretched x$scale, each case $case_timeout s at most"
# In the guest only the checkout and /tmp are writable: ROS logs and HOME go to /tmp.
eval "env $TEST_ENV WMDS_TEST_TIMEOUT_SCALE=$scale WMDS_ANNOUNCE_CASES=1 HOME=/tmp \
ROS_LOG_DIR=/tmp/wmds_ros_log $VENV/bin/python -m pytest -p no:cacheprovider -q \
--timeout=$case_timeout $SELECTION --durations=0"
rc=$?
up 'tests done'
exit $rc
