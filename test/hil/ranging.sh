#!/usr/bin/env bash
# SPDX-License-Identifier: BSD-3-Clause
#
# HIL: ranging at a known distance. The same measurement (range_stats.py on the tag's relay
# stream) runs against a real tag or against the firmware on simulated chips:
#
#   test/hil/ranging.sh --relay tcp:pi-tag.local:7701 --distance 3.000 [--seconds 30] [...]
#       a real Pi Zero + DWM1000 tag with `relay = tcp:0.0.0.0:7701`, beacons placed at the
#       measured distance (laser meter, antenna to antenna)
#   test/hil/ranging.sh --sim --distance 3.000 [--seconds 5] [--beacons 3]
#       lodestone-sim: all beacons at that distance, relaying live over a UNIX socket
#
# Extra options go to range_stats.py (--max-bias, --max-std, --min-rate, --beacons).
# Binaries from LODESTONE_BIN (default build/bin). Prints range_stats.py's JSON; exit status
# is its verdict.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
bin=${LODESTONE_BIN:-$here/../../build/bin}
sim=0 distance="" seconds=10 nb=3 offset=0 args=()
while [ $# -gt 0 ]; do
	case "$1" in
	--sim) sim=1 ;;
	--distance) distance=$2; shift ;;
	--seconds) seconds=$2; shift ;;
	--sim-beacons) nb=$2; shift ;;
	--sim-offset) offset=$2; shift ;; # place the simulated beacons this much farther [m]
	*) args+=("$1") ;;
	esac
	shift
done
[ -n "$distance" ] || { echo "ranging.sh: --distance M is required" >&2; exit 2; }
export LODESTONE_PROTO=$bin/lodestone-proto
if [ $sim -eq 1 ]; then
	sock=$(mktemp -u /tmp/lodestone-hil-XXXXXX.sock)
	d=$(awk "BEGIN {print $distance + $offset}")
	"$bin/lodestone-sim" ranging --beacons "$nb" --distance-min "$d" \
		--distance-max "$d" --gap-us 8000 --seconds "$(awk "BEGIN {print $seconds + 2}")" \
		--relay "unix:$sock" --json /dev/null --quiet &
	spid=$!
	trap 'kill $spid 2>/dev/null || true; rm -f "$sock"' EXIT
	exec_args=(--relay "unix:$sock")
else
	exec_args=()
fi
python3 "$here/range_stats.py" "${exec_args[@]}" --distance "$distance" --seconds "$seconds" \
	"${args[@]}"
