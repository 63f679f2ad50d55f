#!/bin/sh
# SPDX-License-Identifier: BSD-3-Clause
#
# HIL: end to end, tag -> phone -> lodestoned. A tag (a real one with `relay = ble:hci0`, or
# lodestone-sim --relay ble:hci0 in the VM rig) relays its ranges over BLE; the app's stand-in,
# `lodestone phone --ble`, subscribes to its GATT service and forwards every RangeReport
# unchanged, with VIO and magnetometer from the scenario walker, to lodestoned, which answers
# with poses.
#
#   test/hil/e2e.sh --tag AA:BB:CC:DD:EE:FF --adapter hci0 --connect gw.local:7700 --token T
#                   [--device-id NAME] [--seconds S] [--min-ranges N] [--json FILE]
#
# Pass: the tag delivered >= --min-ranges (default 5 per second of --seconds) RangeReports, none
# short, oversize or malformed; as many forwarded (those after the walk ends are not); lodestoned answered with poses; nothing
# was lost on the phone <-> lodestoned link; `lodestone phone` exited 0. POSIX sh: it runs
# unchanged in the VM rig (busybox, check svc-ble) and on a bench machine.
set -eu
bin=${LODESTONE_BIN:-$(cd "$(dirname "$0")/../.." && pwd)/build/bin}
tag="" adapter=hci0 connect="" token="" seconds=12 device=hil-phone min="" json=""
while [ $# -gt 0 ]; do
	case "$1" in
	--tag) tag=$2; shift ;;
	--adapter) adapter=$2; shift ;;
	--connect) connect=$2; shift ;;
	--token) token=$2; shift ;;
	--device-id) device=$2; shift ;;
	--seconds) seconds=$2; shift ;;
	--min-ranges) min=$2; shift ;;
	--json) json=$2; shift ;;
	*) echo "e2e.sh: unknown option $1" >&2; exit 2 ;;
	esac
	shift
done
[ -n "$tag" ] && [ -n "$connect" ] && [ -n "$token" ] ||
	{ echo "e2e.sh: --tag ADDR, --connect HOST:PORT and --token T are required" >&2; exit 2; }
min=${min:-$((seconds * 5))}
json=${json:-${TMPDIR:-/tmp}/lodestone-e2e.json}
set +e
"$bin/lodestone" phone --ble --tag "$tag" --adapter "$adapter" --connect "$connect" \
	--token "$token" --device-id "$device" --scenario room --duration "$seconds" --quiet \
	>"$json"
rc=$?
set -e
cat "$json"
# num NAME [OBJ]: the number after "NAME": (inside the "OBJ":{...} object when given)
num() {
	if [ $# -gt 1 ]; then
		sed -n "s/.*\"$2\":{\([^}]*\)}.*/\1/p" "$json" | sed -n "s/.*\"$1\":\([0-9]*\).*/\1/p"
	else
		sed 's/"tag":{[^}]*}//' "$json" | sed -n "s/.*\"$1\":\([0-9]*\).*/\1/p"
	fi
}
ranges=$(num ranges tag) short=$(num short tag) over=$(num oversize tag) mal=$(num malformed tag)
bad=$((${short:-0} + ${over:-0} + ${mal:-0}))
fwd=$(num sent_range) poses=$(num received) lost=$(num lost)
echo "e2e: tag ranges=${ranges:-0} bad=$bad forwarded=${fwd:-0} poses=${poses:-0} lost=${lost:-?} exit=$rc"
if [ "$rc" = 0 ] && [ "${ranges:-0}" -ge "$min" ] && [ "$bad" = 0 ] &&
	[ "${fwd:-0}" -ge "$min" ] && [ "${poses:-0}" -ge 1 ] && [ "${lost:-1}" = 0 ]; then
	echo "e2e: PASS"
else
	echo "e2e: FAIL"
	exit 1
fi
