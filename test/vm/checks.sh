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
PASS=0
FAIL=0
T=/tmp/vm
mkdir -p $T
pass() { echo "vm: PASS $1"; PASS=$((PASS + 1)); }
fail() { echo "vm: FAIL $1: $2"; FAIL=$((FAIL + 1)); }
# field NAME FILE: the number after "NAME": in the last JSON line of FILE that has it
field() { grep "\"$1\":" "$2" | tail -1 | sed "s/.*\"$1\": *\\([-0-9]*\\).*/\\1/"; }
show() { sed 's/^/    /' "$@"; }

load() { for m in "$@"; do modprobe "$m" || echo "vm: modprobe $m failed"; done; }

# ---- CAN ---------------------------------------------------------------------------------
check_can() {
	load can-raw can-isotp vcan
	ip link add vcan0 type vcan && ip link set vcan0 up || { fail can "no vcan0"; return; }
	timeout -s KILL 20 lodestone-transport can-beacon --interface vcan0 --id 3 --period-ms 200 --seconds 9 \
		>$T/can-beacon.json 2>$T/can-beacon.log &
	bpid=$!
	# The gateway knows no beacon: it discovers beacon 3, pushes config version 7 with a TX
	# antenna delay of 16400 ticks, and keeps listening through a bus-off and a link down.
	timeout -s KILL 20 lodestone-transport can-gateway --interface vcan0 --config 3:7:16400 --seconds 8 \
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
	bad=$(($(field short $T/hid.json) + $(field oversize $T/hid.json) + \
		$(field malformed $T/hid.json) + $(field bad_length $T/hid.json)))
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
	sleep 0.5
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
	bad=$(($(field short $T/ble.json) + $(field oversize $T/ble.json) + \
		$(field malformed $T/ble.json)))
	if [ "${ranges:-0}" -ge 1000 ] && [ "${mtu:-0}" -ge 67 ] && [ "$cw" = 0 ] && [ "$bad" -eq 0 ] &&
		[ "${connects:-0}" -ge 2 ] && [ "${disconnects:-0}" -ge 1 ] && [ "${hellos:-0}" -ge 2 ]; then
		pass ble
	else
		fail ble "ranges=$ranges mtu=$mtu config_write=$cw bad=$bad connects=$connects disconnects=$disconnects hellos=$hellos"
		show $T/ble.log $T/ble-sim.log | tail -20
	fi
}

only=$(sed -n 's/.*lodestone.vm_checks=\([a-z,]*\).*/\1/p' /proc/cmdline | tr , ' ')
for c in ${only:-can hid usb ble}; do
	t0=$(cut -d' ' -f1 /proc/uptime)
	check_$c
	echo "vm: $c took $(awk "BEGIN {print $(cut -d' ' -f1 /proc/uptime) - $t0}") s"
done
echo "vm: $PASS passed, $FAIL failed"
