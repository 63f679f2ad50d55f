#!/usr/bin/env bash
# SPDX-License-Identifier: BSD-3-Clause
#
# HIL: end to end, tag -> phone -> lodestoned. A tag (a real one with `relay = ble:hci0`, or
# lodestone-sim with --relay ble:hci0 in the VM rig) relays ranges over BLE; the phone side
# (`lodestone phone --ble`, the app's stand-in) forwards them to lodestoned, which must answer
# with poses that fold them in (PoseEstimate.range_seq advancing).
#
#   test/hil/e2e.sh --tag AA:BB:CC:DD:EE:FF --adapter hci0 --connect gw.local:7700 --token T
#
# Until lodestoned and `lodestone phone --ble` are wired to the transports (daemon/transport/
# README.md), the last leg is not available: the script then checks tag -> phone alone with
# `lodestone-transport ble` and says SKIP for the daemon leg. Exit 0 when what ran passed.
set -euo pipefail
bin=${LODESTONE_BIN:-$(cd "$(dirname "$0")/../.." && pwd)/build/bin}
tag="" adapter=hci0 connect="" token="" seconds=20
while [ $# -gt 0 ]; do
	case "$1" in
	--tag) tag=$2; shift ;;
	--adapter) adapter=$2; shift ;;
	--connect) connect=$2; shift ;;
	--token) token=$2; shift ;;
	--seconds) seconds=$2; shift ;;
	*) echo "e2e.sh: unknown option $1" >&2; exit 2 ;;
	esac
	shift
done
[ -n "$tag" ] || { echo "e2e.sh: --tag ADDR is required" >&2; exit 2; }
out=$("$bin/lodestone-transport" ble --adapter "$adapter" --tag "$tag" --count 100 \
	--seconds "$seconds")
echo "$out"
case "$out" in *'"ranges": '[1-9]*) echo "e2e: tag -> phone PASS" ;; *) echo "e2e: tag -> phone FAIL"; exit 1 ;; esac
if [ -z "$connect" ] || ! "$bin/lodestone" phone --help 2>&1 | grep -q -- '--ble'; then
	echo "e2e: phone -> lodestoned SKIP (lodestone phone --ble not wired yet, or no --connect)"
	exit 0
fi
"$bin/lodestone" phone --ble --tag "$tag" --adapter "$adapter" --connect "$connect" \
	--token "$token" --duration "$seconds" --quiet >/tmp/lodestone-e2e.json
cat /tmp/lodestone-e2e.json
grep -q '"received": [1-9]' /tmp/lodestone-e2e.json && echo "e2e: PASS" || { echo "e2e: FAIL"; exit 1; }
