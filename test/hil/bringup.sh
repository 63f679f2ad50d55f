#!/usr/bin/env bash
# SPDX-License-Identifier: BSD-3-Clause
#
# HIL: bring-up of a DWM1000 on a Pi Zero. Runs `lodestone-tag --config FILE --probe` (or the
# beacon's) there: hard reset, device id at the slow SPI clock, OTP calibration (LDOTUNE,
# crystal trim, part and lot id), PLL lock, device id again at the fast clock. Then the same at
# a second pair of clocks (default 1 MHz / 8 MHz) with a copy of the file, so both SPI speed
# settings are proven on this wiring.
#
#   test/hil/bringup.sh --target pi@tag-1.local --config /etc/lodestone/tag.conf [--program lodestone-beacon]
#   test/hil/bringup.sh --target local --config hw/config/tag.conf
#
# The probe's own code path runs in `make test` against umockdev's spidev and GPIO with the
# simulated DW1000 (test/unit/firmware/hal/linux/test_hal_linux.c); the VM rig has no SPI bus,
# so this script is for boards. Exit 0 when both bring-ups pass.
set -euo pipefail
target=local config="" program=lodestone-tag slow2=1000000 fast2=8000000
while [ $# -gt 0 ]; do
	case "$1" in
	--target) target=$2; shift ;;
	--config) config=$2; shift ;;
	--program) program=$2; shift ;;
	--second-clocks) slow2=${2%/*}; fast2=${2#*/}; shift ;;
	*) echo "bringup.sh: unknown option $1" >&2; exit 2 ;;
	esac
	shift
done
[ -n "$config" ] || { echo "bringup.sh: --config FILE is required" >&2; exit 2; }
run() {
	if [ "$target" = local ]; then sh -c "$1"; else ssh -o BatchMode=yes "$target" "$1"; fi
}
check() { # JSON line
	echo "$1"
	case "$1" in
	*'"ok": true'*'"device_id": "0xDECA0130"'*'"pll_locked": true'*) return 0 ;;
	*) return 1 ;;
	esac
}
status=0
out=$(run "$program --config $config --probe" || true)
check "$out" || status=1
# The second clocks: the same file without its SPI clock lines, the new ones on top (before any
# [section], so they are the full key names).
tmp=/tmp/lodestone-bringup-$$.conf
out=$(run "{ printf 'board.spi_slow_hz = $slow2\nboard.spi_fast_hz = $fast2\n'; grep -v -E '^[[:space:]]*(board\.)?spi_(slow|fast)_hz[[:space:]]*=' $config; } >$tmp && $program --config $tmp --probe; rm -f $tmp" || true)
check "$out" || status=1
[ $status -eq 0 ] && echo "bringup: PASS" || echo "bringup: FAIL"
exit $status
