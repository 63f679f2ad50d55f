#!/bin/sh
# SPDX-License-Identifier: BSD-3-Clause
# The fixed-point estimator gives bit-identical output on x86-64 and on the Pi Zero's ARM1176:
# the same map build and the same replays (with a map, so heading updates run; without one,
# with a beacon left out) by the native binary and by the ARMv6 binary under qemu, compared
# byte for byte.
#   fixed_identical.sh NATIVE_LODESTONE ARMV6_LODESTONE QEMU_ARM TRACE_DIR WORK_DIR
set -eu
native=$1 arm=$2 qemu=$3 trace=$4 work=$5
mkdir -p "$work"
n=10000

run_both() { # NAME ARGS...: run natively and under qemu, then compare the file NAME
	name=$1
	shift
	"$native" "$@" --out "$work/native-$name" --quiet
	"$qemu" -cpu arm1176 "$arm" "$@" --out "$work/armv6-$name" --quiet
	if ! cmp "$work/native-$name" "$work/armv6-$name"; then
		echo "fixed_identical: $name differs between x86-64 and ARMv6" >&2
		exit 1
	fi
	echo "fixed_identical: $name identical ($(wc -l <"$work/native-$name") lines)"
}

run_both map.txt map build --format slam3d --trace "$trace" --particles $n
run_both with-map.csv replay --format slam3d --trace "$trace" --particles $n \
	--map "$work/native-map.txt"
run_both lobo.csv replay --format slam3d --trace "$trace" --particles $n \
	--exclude-beacon 1 --seed 7
