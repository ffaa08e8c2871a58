#!/usr/bin/env bash
# Issue 15's load test: `make test` in a fresh clone of this repository's HEAD, RUNS times in a
# row, with BUSY CPU-bound processes (`yes > /dev/null`) beside it; stops at the first red run.
#
#   tests/stress.sh [OUT_DIR] (default /tmp/hardprobe-stress); RUNS=3 BUSY=2 by default
#
# Writes OUT_DIR/run<i>.log (pytest's output, slowest 40 tests) and one line a run to
# OUT_DIR/summary.log (UTC time, revision, exit code, wall s, load average, pytest's last line).
# On a VM with autogroup scheduling (/proc/sys/kernel/sched_autogroup_enabled = 1), work in other
# terminals keeps its CPU share whatever its niceness: set it to 0 for a fair load.
set -u
out=${1:-/tmp/hardprobe-stress}
runs=${RUNS:-3}
busy=${BUSY:-2}
repo=$(git -C "$(dirname "$0")/.." rev-parse --show-toplevel)
rm -rf "$out"
mkdir -p "$out"
: > "$out/summary.log"
git clone -q "$repo" "$out/clone"
cd "$out/clone" || exit 1
rev=$(git rev-parse --short HEAD)
make setup > "$out/setup.log" 2>&1 || { echo "make setup failed: $out/setup.log"; exit 1; }
pids=()
for _ in $(seq "$busy"); do
  yes > /dev/null &
  pids+=($!)
done
trap 'kill "${pids[@]}" 2> /dev/null' EXIT
status=0
for i in $(seq "$runs"); do
  start=$(date +%s)
  PYTEST_ADDOPTS="--durations=40" make test > "$out/run$i.log" 2>&1
  rc=$?
  echo "$(date -u +%H:%M) rev=$rev run=$i rc=$rc wall=$(($(date +%s) - start))s" \
    "load=$(cut -d' ' -f1-3 /proc/loadavg) $(tail -n 1 "$out/run$i.log")" >> "$out/summary.log"
  if [ "$rc" -ne 0 ]; then
    status=1
    break
  fi
done
cat "$out/summary.log"
exit "$status"
