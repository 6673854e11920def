#!/usr/bin/env bash
# Where a lavapipe run spends its time inside the JIT-compiled kernels (llvmpipe's code has no
# symbols, so perf alone reports bare addresses): samples a running command with perf, dumps
# its executable anonymous mappings (the JIT code) with gdb, and prints the share of samples
# per mapping, per function (JIT helpers such as texel fetches end in `ret`) and the hottest
# instructions of the hottest mapping, annotated in OUT/annotated.txt.
#
#   benches/jit_profile.sh [-d DELAY_S] [-l LENGTH_S] [-m MAPPING_RANK] -- COMMAND ARGS...
#   e.g. benches/jit_profile.sh -d 4 -l 3 -- target/release/persona bench train-step
#
# Needs perf, gdb, objdump and python3 (not installed by ci/setup.sh: a developer's tool).
# OUT: $JIT_PROFILE_OUT, default /tmp/jit_profile. A kernel is told apart by its instruction
# mix (or by a change that removes its code); run the command long enough to cover DELAY + LENGTH.
set -euo pipefail
delay=3 length=2 rank=0
while [ $# -gt 0 ]; do
  case $1 in
    -d) delay=$2; shift 2 ;;
    -l) length=$2; shift 2 ;;
    -m) rank=$2; shift 2 ;;
    --) shift; break ;;
    *) break ;;
  esac
done
[ $# -gt 0 ] || { echo "usage: $0 [-d S] [-l S] [-m RANK] -- COMMAND ARGS..." >&2; exit 2; }
for t in perf gdb objdump python3; do command -v $t > /dev/null || { echo "$0: needs $t" >&2; exit 2; }; done
out=${JIT_PROFILE_OUT:-/tmp/jit_profile}
rm -rf "$out"; mkdir -p "$out"
"$@" > "$out/run.log" 2>&1 &
pid=$!
sleep "$delay"
perf record -p $pid -o "$out/perf.data" -- sleep "$length" > /dev/null 2>&1
kill -STOP $pid
grep -E " r-xp 00000000 00:00 0" /proc/$pid/maps > "$out/maps.txt" || true
while read -r range _; do
  lo=0x${range%-*}; hi=0x${range#*-}
  gdb -p $pid -batch -ex "dump binary memory $out/$lo.bin $lo $hi" > /dev/null 2>&1 || true
done < "$out/maps.txt"
kill -CONT $pid
wait $pid || true
perf script -i "$out/perf.data" -F ip 2> /dev/null | sort | uniq -c > "$out/ips.txt"
python3 "$(dirname "$0")/jit_profile.py" "$out" "$rank"
