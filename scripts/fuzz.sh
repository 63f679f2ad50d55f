#!/usr/bin/env bash
# SPDX-License-Identifier: BSD-3-Clause
# Run every libFuzzer target in BUILD/fuzz for SECONDS each, seeded from the golden vectors.
# Corpora persist in BUILD/corpus/NAME between runs; crashes land in BUILD/crashes/.
#   scripts/fuzz.sh BUILD_DIR SECONDS
set -euo pipefail
build=$(realpath "$1")
seconds=${2:-60}
top=$(cd "$(dirname "$0")/.." && pwd)
mkdir -p "$build/crashes"
status=0
for fuzzer in "$build"/fuzz/*; do
	[ -x "$fuzzer" ] || continue
	name=$(basename "$fuzzer")
	corpus=$build/corpus/$name
	mkdir -p "$corpus"
	# Seeds: each golden frame, and all of them as one stream, with a few feeding chunk sizes
	# (the first byte of a fuzz input picks the chunk size).
	for chunk in 00 07 ff; do
		for v in "$top"/proto/vectors/*.bin; do
			{ printf "\\x$chunk"; cat "$v"; } >"$corpus/seed-$chunk-$(basename "$v")"
		done
		{ printf "\\x$chunk"; cat "$top"/proto/vectors/*.bin; } >"$corpus/seed-$chunk-stream"
	done
	# Firmware inputs: the sample configuration files and the golden ranging frames of
	# proto/PROTOCOL.md ("UWB ranging frames").
	for c in "$top"/hw/config/*.conf; do
		[ -e "$c" ] && cp "$c" "$corpus/seed-$(basename "$c")"
	done
	printf '\x41\x88\x07\xca\xde\x01\x00\x00\x01\xa1\x34\x12' >"$corpus/seed-twr-poll"
	printf '\x41\x88\x07\xca\xde\x00\x01\x01\x00\xa2\x34\x12\x05\x04\x03\x02\x01' \
		>"$corpus/seed-twr-response"
	printf '\x41\x88\x07\xca\xde\x01\x00\x00\x01\xa4\x34\x12\x05\x04\x03\x02\x01\xff\xff\xff\xff\xff\xff\x00\x00\x00\x00' \
		>"$corpus/seed-twr-report"
	echo "fuzz: $name for ${seconds}s"
	if ! "$fuzzer" -max_total_time="$seconds" -print_final_stats=1 \
		-artifact_prefix="$build/crashes/$name-" "$corpus" 2>"$build/$name.log"; then
		tail -n 40 "$build/$name.log"
		echo "fuzz: $name FAILED (artifacts in $build/crashes/)" >&2
		status=1
	else
		grep -E 'stat::number_of_executed_units|cov:' "$build/$name.log" | tail -n 2
	fi
done
exit $status
