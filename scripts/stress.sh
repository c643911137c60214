#!/usr/bin/env bash
# scripts/stress.sh N COMMAND...: COMMAND beside N busy processes (one per core to load),
# stopped however COMMAND ends. The load runs at the tests' own priority, as another job on a
# shared CI machine would.
set -u
load=$1
shift
pids=()
for _ in $(seq 1 "$load"); do
    python3 -c 'while True: pass' &
    pids+=($!)
done
trap 'kill "${pids[@]}" 2>/dev/null' EXIT
echo "stress: ${load} busy processes beside: $*" >&2
"$@"
