#!/bin/sh
# SPDX-License-Identifier: BSD-3-Clause
#
# USB gadget set-up through configfs (libcomposite), for the Pi Zero's USB port (dwc2 in
# peripheral mode: dtoverlay=dwc2, modules-load=dwc2) and for the VM rig (dummy_hcd).
#
#   lodestone-usb-gadget.sh hid   [UDC]          the tag as a vendor HID device -> /dev/hidgN
#   lodestone-usb-gadget.sh phone DIR            a FunctionFS phone endpoint mounted at DIR
#                                                 (bind after the function wrote descriptors)
#   lodestone-usb-gadget.sh bind NAME [UDC]      attach gadget NAME (tag | phone) to a UDC
#   lodestone-usb-gadget.sh unbind NAME          detach it: the host sees the cable pulled
#   lodestone-usb-gadget.sh remove NAME          tear it down
#
# UDC defaults to the first in /sys/class/udc not in use. POSIX sh (busybox ash works). The HID
# report descriptor and ids are those of proto/PROTOCOL.md "USB HID tag"; the phone function's
# descriptors come from the program that opens DIR/ep0 (lodestone-transport usb-phone).
set -eu

CFS=/sys/kernel/config/usb_gadget
VID=0x1d6b # Linux Foundation; configfs gadgets' customary ids
PID_TAG=0x0104
PID_PHONE=0x0105

die() {
	echo "lodestone-usb-gadget: $*" >&2
	exit 1
}

setup_cfs() {
	[ -d /sys/kernel/config/usb_gadget ] && return 0
	modprobe libcomposite 2>/dev/null || true
	grep -q ' /sys/kernel/config ' /proc/mounts ||
		mount -t configfs none /sys/kernel/config 2>/dev/null || true
	[ -d "$CFS" ] || die "no configfs usb_gadget (load libcomposite, mount configfs)"
}

free_udc() {
	for u in /sys/class/udc/*; do
		[ -e "$u" ] || continue
		n=$(basename "$u")
		used=0
		for g in "$CFS"/*/UDC; do
			[ -f "$g" ] && [ "$(cat "$g")" = "$n" ] && used=1
		done
		[ $used -eq 0 ] && { echo "$n"; return 0; }
	done
	die "no free UDC in /sys/class/udc"
}

gadget() { # NAME PID PRODUCT
	g=$CFS/lodestone-$1
	mkdir -p "$g"
	echo $VID >"$g/idVendor"
	echo "$2" >"$g/idProduct"
	echo 0x0200 >"$g/bcdUSB"
	mkdir -p "$g/strings/0x409" "$g/configs/c.1/strings/0x409"
	echo "Lodestone" >"$g/strings/0x409/manufacturer"
	echo "$3" >"$g/strings/0x409/product"
	echo "$1-0001" >"$g/strings/0x409/serialnumber"
	echo "$3" >"$g/configs/c.1/strings/0x409/configuration"
	echo 100 >"$g/configs/c.1/MaxPower"
}

bind() { # NAME [UDC]
	g=$CFS/lodestone-$1
	[ -d "$g" ] || die "no gadget $1"
	udc=${2:-$(free_udc)}
	echo "$udc" >"$g/UDC"
	echo "lodestone-usb-gadget: $1 bound to $udc"
}

cmd=${1:-}
case "$cmd" in
hid)
	setup_cfs
	gadget tag $PID_TAG "Lodestone tag"
	f=$CFS/lodestone-tag/functions/hid.usb0
	mkdir -p "$f"
	echo 0 >"$f/protocol"
	echo 0 >"$f/subclass"
	echo 64 >"$f/report_length"
	# Usage Page 0xFF00, Usage 1, Collection (Application), 64 x 8-bit Input, End Collection
	printf '\006\000\377\011\001\241\001\025\000\046\377\000\165\010\225\100\011\001\201\002\300' \
		>"$f/report_desc"
	[ -e "$CFS/lodestone-tag/configs/c.1/hid.usb0" ] ||
		ln -s "$f" "$CFS/lodestone-tag/configs/c.1/"
	bind tag "${2:-}"
	;;
phone)
	dir=${2:-}
	[ -n "$dir" ] || die "usage: phone DIR"
	setup_cfs
	gadget phone $PID_PHONE "Lodestone phone"
	f=$CFS/lodestone-phone/functions/ffs.phone
	mkdir -p "$f"
	[ -e "$CFS/lodestone-phone/configs/c.1/ffs.phone" ] ||
		ln -s "$f" "$CFS/lodestone-phone/configs/c.1/"
	mkdir -p "$dir"
	grep -q " $dir functionfs " /proc/mounts || mount -t functionfs phone "$dir"
	;;
bind)
	bind "${2:?usage: bind NAME [UDC]}" "${3:-}"
	;;
unbind)
	g=$CFS/lodestone-${2:?usage: unbind NAME}
	echo "" >"$g/UDC"
	;;
remove)
	g=$CFS/lodestone-${2:?usage: remove NAME}
	[ -d "$g" ] || exit 0
	echo "" >"$g/UDC" 2>/dev/null || true
	for l in "$g"/configs/c.1/*.*; do [ -L "$l" ] && rm "$l"; done
	rmdir "$g"/configs/c.1/strings/0x409 "$g"/configs/c.1 2>/dev/null || true
	for f in "$g"/functions/*; do [ -d "$f" ] && rmdir "$f"; done
	rmdir "$g"/strings/0x409 "$g" 2>/dev/null || true
	;;
*)
	sed -n '4,14p' "$0" >&2
	exit 2
	;;
esac
