#!/bin/sh
# SPDX-License-Identifier: BSD-3-Clause
#
# The VM rig's checks, run by /init inside the VM (real kernel drivers): each prints
# "vm: PASS name" or "vm: FAIL name: why"; the last line is "vm: N passed, M failed".
#   can   beacon <-> gateway over vcan + ISO-TP: health, config round trip, bus-off, link down
#   hid   simulated tag -> f_hid gadget -> dummy_hcd -> usbhid/hidraw -> hidapi, with unplug
#   usb   FunctionFS phone -> dummy_hcd -> usbdevfs -> libusb bridge, VIO and poses, unplug
#   ble   simulated tag -> GATT over hci_vhci/btvirt (two controllers) -> the phone's client,
#         through a tag reboot (link loss and reconnection)
#   svc-usb  into lodestoned: a simulated tag on the f_hid gadget read by lodestoned (hidapi),
#         a FunctionFS phone's VIO over lodestoned's libusb bridge answered with poses, and
#         beacon 3's health and configuration over vcan + ISO-TP; tag and phone unplugged and
#         replugged, a bus-off and a link down, all while lodestoned keeps serving
#   svc-ble  `lodestone phone --ble`: the simulated tag's GATT ranges over btvirt, forwarded
#         with the scenario's VIO to lodestoned, poses back
PASS=0
FAIL=0
T=/tmp/vm
mkdir -p $T
pass() { echo "vm: PASS $1"; PASS=$((PASS + 1)); }
fail() { echo "vm: FAIL $1: $2"; FAIL=$((FAIL + 1)); }
# field NAME FILE: the number after "NAME": in the last JSON line of FILE that has it
field() { grep "\"$1\":" "$2" | tail -1 | sed "s/.*\"$1\": *\\([-0-9]*\\).*/\\1/"; }
show() { sed 's/^/    /' "$@"; }
# ready FILE: until the FunctionFS phone wrote its descriptors ({"ready": true} in FILE); binding
# the gadget before that fails with ENODEV
ready() { for i in $(seq 1 60); do grep -q '"ready": true' "$1" && return 0; sleep 0.25; done; return 1; }
# f0 NAME FILE: as field, 0 when absent (for sums)
f0() { v=$(field "$1" "$2"); echo "${v:-0}"; }

load() { for m in "$@"; do modprobe "$m" || echo "vm: modprobe $m failed"; done; }
# bt_diag: after a failed BLE check, what the kernel and btvirt said (a link that went wrong in
# the stack, not in our code, shows here: the one flake seen had MTU 23 from the first link on)
bt_diag() {
	echo "    -- kernel (bluetooth):"
	dmesg | grep -iE 'bluetooth|hci|l2cap' | tail -15 | sed 's/^/    /'
	echo "    -- btvirt:"
	tail -15 $T/btvirt.log | sed 's/^/    /'
}

# ---- CAN ---------------------------------------------------------------------------------
check_can() {
	load can-raw can-isotp vcan
	ip link add vcan0 type vcan && ip link set vcan0 up || { fail can "no vcan0"; return; }
	timeout -s KILL 20 lodestone-transport can-beacon --interface vcan0 --id 3 --period-ms 200 --seconds 11 \
		>$T/can-beacon.json 2>$T/can-beacon.log &
	bpid=$!
	# The gateway knows no beacon: it discovers beacon 3, pushes config version 7 with a TX
	# antenna delay of 16400 ticks, and keeps listening through a bus-off and a link down.
	timeout -s KILL 20 lodestone-transport can-gateway --interface vcan0 --config 3:7:16400 --seconds 10 \
		>$T/can-gw.json 2>$T/can-gw.log &
	gpid=$!
	sleep 3
	# CAN_ERR_FLAG | CAN_ERR_BUSOFF: what a controller reports when it went bus-off.
	cansend vcan0 20000040#0000000000000000
	sleep 1.5
	ip link set vcan0 down
	sleep 1
	ip link set vcan0 up
	wait $gpid
	wait $bpid
	show $T/can-gw.json | tail -4
	show $T/can-beacon.json
	acked=$(field configs_acked $T/can-gw.json)
	busoff=$(field bus_off $T/can-gw.json)
	reopens=$(field reopens $T/can-gw.json)
	ver=$(field config_version $T/can-beacon.json)
	txd=$(field tx_delay $T/can-beacon.json)
	bboff=$(field bus_off $T/can-beacon.json)
	# health after the link came back: the last health line is later than the last bus line
	last_bus=$(grep -n '"bus"' $T/can-gw.json | tail -1 | cut -d: -f1)
	last_health=$(grep -n '"beacon": 3' $T/can-gw.json | tail -1 | cut -d: -f1)
	if [ "${acked:-0}" -ge 1 ] && [ "$ver" = 7 ] && [ "$txd" = 16400 ] &&
		[ "${busoff:-0}" -ge 1 ] && [ "${bboff:-0}" -ge 1 ] && [ "${reopens:-0}" -ge 3 ] &&
		[ "${last_health:-0}" -gt "${last_bus:-0}" ]; then
		pass can
	else
		fail can "acked=$acked version=$ver tx_delay=$txd bus_off=$busoff/$bboff reopens=$reopens"
		show $T/can-gw.log $T/can-beacon.log | tail -20
	fi
}

# ---- USB HID tag -----------------------------------------------------------------------
usb_stack() { # two UDCs: dummy_udc.0 for the tag, dummy_udc.1 for the phone
	modprobe dummy_hcd num=2 || echo "vm: modprobe dummy_hcd failed"
	load libcomposite usb_f_hid usb_f_fs usbhid hid-generic
	grep -q ' /sys/kernel/config ' /proc/mounts || mount -t configfs none /sys/kernel/config
}

check_hid() {
	usb_stack
	lodestone-usb-gadget.sh hid dummy_udc.0 >$T/hid-gadget.log 2>&1 || {
		fail hid "gadget set-up"; show $T/hid-gadget.log; return; }
	sleep 1
	# The simulated tag: real firmware on simulated chips, 5 beacons 1-10 m away, ~100
	# ranges/s, relayed to the gadget's /dev/hidg0 as the tag program would.
	lodestone-sim ranging --beacons 5 --distance-min 1 --distance-max 10 --gap-us 8000 \
		--seconds 14 --relay hid:/dev/hidg0 --json $T/hid-sim.json --quiet \
		2>$T/hid-sim.log &
	spid=$!
	timeout -s KILL 20 lodestone-transport hid --seconds 12 >$T/hid.json 2>$T/hid.log &
	hpid=$!
	sleep 4
	lodestone-usb-gadget.sh unbind tag # cable out mid-stream
	sleep 1.5
	lodestone-usb-gadget.sh bind tag dummy_udc.0
	wait $hpid
	kill $spid 2>/dev/null; wait $spid 2>/dev/null
	show $T/hid.json
	ranges=$(field ranges $T/hid.json)
	opens=$(field opens $T/hid.json)
	unplugs=$(field unplugs $T/hid.json)
	lo=$(field range_min_mm $T/hid.json)
	hi=$(field range_max_mm $T/hid.json)
	bad=$(($(f0 short $T/hid.json) + $(f0 oversize $T/hid.json) + $(f0 malformed $T/hid.json) + $(f0 bad_length $T/hid.json)))
	# ~100/s for ~10 s minus the unplug; ranges within the layout (0.7 .. 10.5 m with noise)
	if [ "${ranges:-0}" -ge 400 ] && [ "${opens:-0}" -ge 2 ] && [ "${unplugs:-0}" -ge 1 ] &&
		[ "${lo:-0}" -ge 700 ] && [ "${hi:-0}" -le 10500 ] && [ "$bad" -eq 0 ]; then
		pass hid
	else
		fail hid "ranges=$ranges opens=$opens unplugs=$unplugs range=$lo..$hi bad=$bad"
		show $T/hid.log $T/hid-sim.log | tail -20
	fi
}

# ---- USB phone bridge (libusb <-> FunctionFS) ------------------------------------------------
check_usb() {
	usb_stack
	lodestone-usb-gadget.sh phone /dev/ffs-phone >$T/usb-gadget.log 2>&1 || {
		fail usb "gadget set-up"; show $T/usb-gadget.log; return; }
	timeout -s KILL 20 lodestone-transport usb-phone --ffs /dev/ffs-phone --count 600 --rate 100 --seconds 15 \
		>$T/usb-phone.json 2>$T/usb-phone.log &
	ppid=$!
	ready $T/usb-phone.json || echo "vm: usb: the FunctionFS phone is not ready"
	lodestone-usb-gadget.sh bind phone dummy_udc.1 >>$T/usb-gadget.log 2>&1
	LIBUSB_DEBUG=${VM_LIBUSB_DEBUG:-0} timeout -s KILL 20 lodestone-transport usb --vid 0x1d6b --pid 0x0105 --answer --seconds 12 \
		>$T/usb.json 2>$T/usb.log &
	upid=$!
	sleep 3
	lodestone-usb-gadget.sh unbind phone # cable out mid-transfer
	sleep 1.5
	lodestone-usb-gadget.sh bind phone dummy_udc.1 >>$T/usb-gadget.log 2>&1
	wait $ppid
	wait $upid
	ls /sys/class/udc
	show $T/usb-gadget.log
	show $T/usb-phone.json $T/usb.json
	sent=$(field sent_vio $T/usb-phone.json)
	streams=$(field streams $T/usb-phone.json)
	poses=$(field poses $T/usb-phone.json)
	vio=$(field vio $T/usb.json)
	opens=$(field opens $T/usb.json)
	unplugs=$(field unplugs $T/usb.json)
	hellos=$(field hello $T/usb.json)
	if [ "${sent:-0}" -ge 600 ] && [ "${streams:-0}" -ge 2 ] && [ "${opens:-0}" -ge 2 ] &&
		[ "${unplugs:-0}" -ge 1 ] && [ "${hellos:-0}" -ge 2 ] &&
		[ "${vio:-0}" -ge 500 ] && [ "${poses:-0}" -ge 500 ]; then
		pass usb
	else
		fail usb "sent=$sent streams=$streams vio=$vio poses=$poses opens=$opens unplugs=$unplugs hellos=$hellos"
		show $T/usb.log $T/usb-phone.log | tail -20
	fi
}

# ---- BLE --------------------------------------------------------------------------------------
check_ble() {
	load hci_vhci algif_hash algif_skcipher cmac ecb
	btvirt -L -l2 >$T/btvirt.log 2>&1 &
	sleep 2
	[ -e /sys/class/bluetooth/hci1 ] || { fail ble "btvirt made no hci0/hci1"; return; }
	# The tag (firmware on simulated chips) for 7 s, then a reboot: a second run on the same
	# controller. The phone's client must ride through the link loss.
	tag_run() {
		lodestone-sim ranging --beacons 5 --distance-min 1 --distance-max 10 --gap-us 8000 \
			--seconds "$1" --relay ble:hci0 --json $T/ble-sim.json --quiet 2>>$T/ble-sim.log
	}
	(tag_run 7; sleep 0.5; tag_run 12) &
	spid=$!
	for i in 1 2 3 4 5 6 7 8 9 10; do
		grep -q 'advertising as' $T/ble-sim.log && break
		sleep 0.5
	done
	addr=$(grep -o 'advertising as .* (\([0-9A-F:]*\))' $T/ble-sim.log | head -1 | sed 's/.*(\(.*\))/\1/')
	[ -n "$addr" ] || { fail ble "tag not advertising"; show $T/ble-sim.log $T/btvirt.log; kill $spid; return; }
	timeout -s KILL 30 lodestone-transport ble --adapter hci1 --tag "$addr" --count 1000 \
		--seconds 18 --write-config 5:0:1 >$T/ble.json 2>$T/ble.log
	kill $spid 2>/dev/null; wait $spid 2>/dev/null
	show $T/ble.json
	ranges=$(field ranges $T/ble.json)
	mtu=$(field mtu $T/ble.json)
	cw=$(field config_write $T/ble.json)
	connects=$(field connects $T/ble.json)
	disconnects=$(field disconnects $T/ble.json)
	hellos=$(field hellos $T/ble.json)
	bad=$(($(f0 short $T/ble.json) + $(f0 oversize $T/ble.json) + $(f0 malformed $T/ble.json)))
	if [ "${ranges:-0}" -ge 1000 ] && [ "${mtu:-0}" -ge 67 ] && [ "$cw" = 0 ] && [ "$bad" -eq 0 ] &&
		[ "${connects:-0}" -ge 2 ] && [ "${disconnects:-0}" -ge 1 ] && [ "${hellos:-0}" -ge 2 ]; then
		pass ble
	else
		fail ble "ranges=$ranges mtu=$mtu config_write=$cw bad=$bad connects=$connects disconnects=$disconnects hellos=$hellos"
		show $T/ble.log $T/ble-sim.log | tail -20
		bt_diag
	fi
}

# ---- into lodestoned ---------------------------------------------------------------------
PORT=7700
# sub NAME FILE: the {...} object after "NAME": in the last line of FILE that has one (flat)
sub() { grep "\"$1\": *{" "$2" | tail -1 | sed "s/.*\"$1\": *{\([^}]*\)}.*/{\1}/"; }
svc_store() { # a store with the room scenario's beacons (ids 0-4) and devices
	rm -f $T/site.db*
	lodestone beacon import --store $T/site.db --scenario room 2>/dev/null
}
svc_start() { # CONFIG LOG: lodestoned in the background; waits until it listens
	ip link set lo up # the USB bridge and the phone reach lodestoned over loopback
	lodestoned --listen 127.0.0.1:$PORT --store $T/site.db --config "$1" 2>"$2" &
	dpid=$!
	for i in $(seq 1 40); do
		grep -q 'listening on' "$2" && return 0
		sleep 0.25
	done
	return 1
}
svc_wait() { # TEXT N SECONDS LOG: until LOG has TEXT N times
	for i in $(seq 1 $(($3 * 4))); do
		[ "$(grep -c "$1" "$4")" -ge "$2" ] && return 0
		sleep 0.25
	done
	return 1
}
svc_stop() { # LOG: SIGINT; lodestoned must exit 0 (it never crashed)
	kill -INT $dpid 2>/dev/null
	wait $dpid
	drc=$?
	grep 'transports: ' "$1" | tail -1 >$T/svc-transports.json
}

check_svc_usb() {
	usb_stack
	load can-raw can-isotp vcan
	ip link show vcan0 >/dev/null 2>&1 || ip link add vcan0 type vcan
	ip link set vcan0 up || { fail svc-usb "no vcan0"; return; }
	svc_store
	tok=$(lodestone device add --store $T/site.db --id phone-usb)
	# The tag's ranges join the session of the phone on the cable (hid.device); the phone's
	# VIO comes over the bridge; beacon 3 on CAN gets antenna delay 16400 from the gateway.
	printf 'usb.bridge = 1\nhid.device = phone-usb\ncan.interface = vcan0\ncan.antenna_delay = 16400\nlog.level = 2\n' \
		>$T/svc-usb.conf
	svc_start $T/svc-usb.conf $T/svc-usb.log || { fail svc-usb "lodestoned did not start"; show $T/svc-usb.log; return; }
	lodestone-transport can-beacon --interface vcan0 --id 3 --period-ms 200 --seconds 50 \
		>$T/svc-beacon.json 2>$T/svc-beacon.log &
	bpid=$!
	if [ -d /sys/kernel/config/usb_gadget/lodestone-tag ]; then
		lodestone-usb-gadget.sh unbind tag 2>/dev/null
		lodestone-usb-gadget.sh bind tag dummy_udc.0 >$T/svc-gadget.log 2>&1
	else
		lodestone-usb-gadget.sh hid dummy_udc.0 >$T/svc-gadget.log 2>&1
	fi || { fail svc-usb "tag gadget"; show $T/svc-gadget.log; kill -INT $dpid; return; }
	lodestone-usb-gadget.sh phone /dev/ffs-phone >>$T/svc-gadget.log 2>&1
	lodestone-sim ranging --beacons 5 --distance-min 1 --distance-max 10 --gap-us 8000 \
		--seconds 50 --relay hid:/dev/hidg0 --json $T/svc-sim.json --quiet 2>$T/svc-sim.log &
	spid=$!
	lodestone-transport usb-phone --ffs /dev/ffs-phone --count 100000 --rate 100 \
		--seconds 50 --device-id phone-usb --token "$tok" >$T/svc-phone.json 2>$T/svc-phone.log &
	ppid=$!
	ready $T/svc-phone.json || echo "vm: svc-usb: the FunctionFS phone is not ready"
	lodestone-usb-gadget.sh bind phone dummy_udc.1 >>$T/svc-gadget.log 2>&1
	# Event-driven, so a slow emulated enumeration shortens no phase: each cable is pulled
	# only after lodestoned has the device, and the stream runs 4 s after each (re)connection.
	svc_wait "usb: phone at" 1 15 $T/svc-usb.log && svc_wait "hid: tag at" 1 15 $T/svc-usb.log ||
		echo "vm: svc-usb: tag or phone not seen by lodestoned in 15 s"
	sleep 4
	lodestone-usb-gadget.sh unbind tag # the tag's cable out mid-stream
	sleep 1.5
	lodestone-usb-gadget.sh bind tag dummy_udc.0 >>$T/svc-gadget.log 2>&1
	svc_wait "hid: tag at" 2 15 $T/svc-usb.log || echo "vm: svc-usb: tag not back in 15 s"
	sleep 1
	lodestone-usb-gadget.sh unbind phone # the phone's cable out mid-transfer
	cansend vcan0 20000040#0000000000000000 # the controller reports bus-off
	sleep 1.5
	lodestone-usb-gadget.sh bind phone dummy_udc.1 >>$T/svc-gadget.log 2>&1
	ip link set vcan0 down
	sleep 1
	ip link set vcan0 up
	svc_wait "usb: phone at" 2 15 $T/svc-usb.log || { echo "vm: svc-usb: phone not back in 15 s"; show $T/svc-gadget.log; }
	sleep 4
	kill -INT $ppid; wait $ppid
	kill $spid 2>/dev/null; wait $spid 2>/dev/null
	svc_stop $T/svc-usb.log
	kill -INT $bpid; wait $bpid
	tr=$T/svc-transports.json
	sub hid $tr >$T/svc-hid.json
	sub usb $tr >$T/svc-usbl.json
	grep -o '{"id": 3,[^}]*}' $tr | tail -1 >$T/svc-b3.json
	grep -o '"can": {[^[]*' $tr >$T/svc-can.json
	show $T/svc-phone.json $T/svc-beacon.json $T/svc-hid.json $T/svc-usbl.json $T/svc-b3.json $T/svc-can.json
	poses=$(field poses $T/svc-phone.json)
	streams=$(field streams $T/svc-phone.json)
	hranges=$(field ranges $T/svc-hid.json)
	into=$(field hid_ranges $tr)
	hopens=$(field opens $T/svc-hid.json)
	hunplugs=$(field unplugs $T/svc-hid.json)
	hbad=$(($(f0 short $T/svc-hid.json) + $(f0 oversize $T/svc-hid.json) + $(f0 malformed $T/svc-hid.json) + $(f0 bad_length $T/svc-hid.json)))
	uopens=$(field opens $T/svc-usbl.json)
	uunplugs=$(field unplugs $T/svc-usbl.json)
	uconns=$(field connections $T/svc-usbl.json)
	bstatus=$(grep -o '"status": "[a-z-]*"' $T/svc-b3.json | sed 's/.*: "\(.*\)"/\1/')
	bver=$(field config_version $T/svc-b3.json)
	bpushed=$(field config_pushed $T/svc-b3.json)
	bbver=$(field config_version $T/svc-beacon.json)
	btxd=$(field tx_delay $T/svc-beacon.json)
	busoff=$(field bus_off $T/svc-can.json)
	reopens=$(field reopens $T/svc-can.json)
	healths=$(field can_healths $tr)
	# the store kept beacon 3's latest health: `lodestone beacon list --health` shows it heard,
	# exchanging, on the pushed configuration version
	lodestone beacon list --store $T/site.db --health --stale 3600 >$T/svc-health.csv 2>&1
	show $T/svc-health.csv
	hrow=$(grep '^3,' $T/svc-health.csv)
	hstatus=$(echo "$hrow" | cut -d, -f3)
	hsucc=$(echo "$hrow" | cut -d, -f7)
	hver=$(echo "$hrow" | cut -d, -f14)
	# ~100 ranges/s and up to 100 VIO/s, at least 4 s after each (re)connection
	if [ "$drc" = 0 ] && [ "${poses:-0}" -ge 500 ] && [ "${streams:-0}" -ge 2 ] &&
		[ "${hranges:-0}" -ge 500 ] && [ "${into:-0}" -ge 500 ] && [ "${hopens:-0}" -ge 2 ] &&
		[ "${hunplugs:-0}" -ge 1 ] && [ "$hbad" -eq 0 ] && [ "${uopens:-0}" -ge 2 ] &&
		[ "${uunplugs:-0}" -ge 1 ] && [ "${uconns:-0}" -ge 2 ] && [ "$bstatus" = ok ] &&
		[ "${bver:-0}" != 0 ] && [ "$bver" = "$bpushed" ] && [ "$bbver" = "$bver" ] &&
		[ "$btxd" = 16400 ] && [ "${busoff:-0}" -ge 1 ] && [ "${reopens:-0}" -ge 2 ] &&
		[ "${healths:-0}" -ge 20 ] && [ "$hstatus" = ok ] && [ "${hsucc:-0}" -gt 0 ] &&
		[ "$hver" = "$bver" ]; then
		pass svc-usb
		grep -E 'connection|session|usb:|hid:' $T/svc-usb.log | show
	else
		fail svc-usb "exit=$drc poses=$poses streams=$streams hid=$hranges into_session=$into opens=$hopens unplugs=$hunplugs bad=$hbad usb opens=$uopens unplugs=$uunplugs connections=$uconns beacon3=$bstatus version=$bver/$bpushed/$bbver tx_delay=$btxd bus_off=$busoff reopens=$reopens healths=$healths stored health=$hstatus/$hsucc/$hver"
		show $T/svc-usb.log | tail -30
		show $T/svc-phone.log $T/svc-sim.log $T/svc-beacon.log | tail -10
	fi
}

check_svc_ble() {
	load hci_vhci algif_hash algif_skcipher cmac ecb
	[ -e /sys/class/bluetooth/hci1 ] || { btvirt -L -l2 >$T/btvirt.log 2>&1 & sleep 2; }
	[ -e /sys/class/bluetooth/hci1 ] || { fail svc-ble "btvirt made no hci0/hci1"; return; }
	svc_store
	tok=$(lodestone device add --store $T/site.db --id phone-ble)
	printf 'log.level = 1\n' >$T/svc-ble.conf
	svc_start $T/svc-ble.conf $T/svc-ble.log || { fail svc-ble "lodestoned did not start"; show $T/svc-ble.log; return; }
	: >$T/svc-ble-sim.log
	lodestone-sim ranging --beacons 5 --distance-min 1 --distance-max 10 --gap-us 8000 \
		--seconds 16 --relay ble:hci0 --json $T/svc-ble-sim.json --quiet 2>>$T/svc-ble-sim.log &
	spid=$!
	for i in $(seq 1 20); do
		grep -q 'advertising as' $T/svc-ble-sim.log && break
		sleep 0.5
	done
	addr=$(grep -o 'advertising as .* (\([0-9A-F:]*\))' $T/svc-ble-sim.log | head -1 | sed 's/.*(\(.*\))/\1/')
	[ -n "$addr" ] || { fail svc-ble "tag not advertising"; show $T/svc-ble-sim.log; kill $spid; svc_stop $T/svc-ble.log; return; }
	# The app: VIO and magnetometer from the scenario walker, ranges from the tag over BLE —
	# the HIL script, unchanged (test/hil/e2e.sh)
	LODESTONE_BIN=/bin timeout -s KILL 40 lodestone-hil-e2e.sh --tag "$addr" --adapter hci1 \
		--connect 127.0.0.1:$PORT --token "$tok" --device-id phone-ble --seconds 12 \
		--min-ranges 500 --json $T/svc-ble.json >$T/svc-ble-e2e.log 2>$T/svc-ble-phone.log
	prc=$?
	kill $spid 2>/dev/null; wait $spid 2>/dev/null
	svc_stop $T/svc-ble.log
	sub tag $T/svc-ble.json >$T/svc-ble-tag.json
	sed 's/"tag":{[^}]*}//' $T/svc-ble.json >$T/svc-ble-top.json
	show $T/svc-ble-e2e.log
	received=$(field received $T/svc-ble-top.json)
	sent_range=$(field sent_range $T/svc-ble-top.json)
	lost=$(field lost $T/svc-ble-top.json)
	tranges=$(field ranges $T/svc-ble-tag.json)
	mtu=$(field mtu $T/svc-ble-tag.json)
	tbad=$(($(f0 short $T/svc-ble-tag.json) + $(f0 oversize $T/svc-ble-tag.json) + $(f0 malformed $T/svc-ble-tag.json)))
	# 12 s at ~100 ranges/s (after the connection), 60 Hz VIO answered with poses
	if [ "$prc" = 0 ] && [ "$drc" = 0 ] && [ "${tranges:-0}" -ge 500 ] &&
		[ "${sent_range:-0}" -ge 500 ] && [ "${received:-0}" -ge 300 ] && [ "${lost:-1}" = 0 ] &&
		[ "${mtu:-0}" -ge 67 ] && [ "$tbad" -eq 0 ]; then
		pass svc-ble
	else
		fail svc-ble "phone exit=$prc lodestoned exit=$drc tag ranges=$tranges forwarded=$sent_range poses=$received lost=$lost mtu=$mtu bad=$tbad"
		show $T/svc-ble-phone.log $T/svc-ble.log $T/svc-ble-sim.log | tail -20
		bt_diag
	fi
}

only=$(sed -n 's/.*lodestone.vm_checks=\([a-z,-]*\).*/\1/p' /proc/cmdline | tr , ' ')
for c in ${only:-can hid usb ble svc-usb svc-ble}; do
	t0=$(cut -d' ' -f1 /proc/uptime)
	check_$(echo $c | tr - _)
	echo "vm: $c took $(awk "BEGIN {print $(cut -d' ' -f1 /proc/uptime) - $t0}") s"
done
echo "vm: $PASS passed, $FAIL failed"
