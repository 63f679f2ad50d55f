#!/usr/bin/env bash
# SPDX-License-Identifier: BSD-3-Clause
# Run the benchmarks of BUILD and write BUILD/bench/*.json. Times are reported as ratios against
# a baseline measured in the same run; instruction counts come from callgrind (repeatable).
#   scripts/bench.sh BUILD_DIR
set -euo pipefail
build=$(realpath "$1")
out=$build/bench
mkdir -p "$out"

# instructions BINARY ARGS...: total guest instructions of one run (callgrind Ir).
instructions() {
	local f
	f=$(mktemp)
	valgrind --tool=callgrind --callgrind-out-file="$f" "$@" >/dev/null 2>&1
	awk '/^summary:/ {print $2}' "$f"
	rm -f "$f"
}

echo "bench: protocol decoder"
res=$("$build/bench-bin/bench_proto" 20000)
frames=$(echo "$res" | sed -E 's/.*"frames_per_pass":([0-9]+).*/\1/')
i_full=$(instructions "$build/bench-bin/bench_proto" 200 decode-only)
i_zero=$(instructions "$build/bench-bin/bench_proto" 0 decode-only)
ipf=$(( (i_full - i_zero) / (200 * frames) ))
echo "${res%\}},\"x86_instructions_per_frame\":$ipf}" >"$out/proto.json"
cat "$out/proto.json"
