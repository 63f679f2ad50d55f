#!/usr/bin/env bash
# SPDX-License-Identifier: BSD-3-Clause
#
# test/vm/mkinitramfs.sh KERNEL_ROOT VERSION BIN_DIR OUT: an initramfs for the VM rig: busybox,
# the kernel modules the checks need (with their dependencies), iproute2's ip, can-utils'
# cansend, bluez's btvirt, the project's binaries from BIN_DIR, every shared library they use,
# and test/vm/{init,checks.sh}, the hw/usb gadget script.
set -euo pipefail
kroot=$1 ver=$2 bin=$3 out=$4
here=$(cd "$(dirname "$0")" && pwd)
top=$(cd "$here/../.." && pwd)
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
r=$work/root
mkdir -p "$r"/{bin,sbin,etc,proc,sys,dev,tmp,run,mnt,lib/modules/"$ver"}
cp /bin/busybox "$r/bin/busybox"
for a in sh ash cat echo ls mkdir mount umount sleep grep sed awk head tail wc kill ps \
	poweroff modprobe insmod ln rm cp mknod timeout seq tr cut date dmesg true false \
	test "[" printf basename dirname find xargs sort uniq env chmod stat; do
	ln -sf busybox "$r/bin/$a"
done
# Modules: each one with what it depends on (modprobe --show-depends on the unpacked tree).
mods="vcan can-isotp can-raw dummy_hcd libcomposite usb_f_hid usb_f_fs usbhid hid-generic
	hci_vhci algif_hash algif_skcipher cmac ecb configfs"
for m in $mods; do
	modprobe -d "$kroot" -S "$ver" --show-depends "$m" | awk '$1 == "insmod" {print $2}'
done | sort -u | while read -r f; do
	rel=${f#"$kroot"/}
	mkdir -p "$r/$(dirname "$rel")"
	cp "$f" "$r/$rel"
done
cp "$kroot/lib/modules/$ver"/modules.{order,builtin,builtin.modinfo} "$r/lib/modules/$ver/"
depmod -b "$r" "$ver"
# Programs and their libraries.
copy() {
	local b=$1
	cp -L "$b" "$r/bin/"
	ldd "$b" 2>/dev/null | grep -o '/[^ )]*' | while read -r l; do
		[ -e "$r$l" ] && continue
		mkdir -p "$r$(dirname "$l")"
		cp -L "$l" "$r$l"
	done
}
for b in /sbin/ip /usr/bin/cansend /usr/bin/candump /usr/bin/btvirt; do
	copy "$b"
done
for b in lodestone-sim lodestone-transport lodestone-proto; do
	copy "$bin/$b"
done
[ -x "$bin/lodestoned" ] && copy "$bin/lodestoned"
[ -x "$bin/lodestone" ] && copy "$bin/lodestone"
cp "$here/init" "$r/init"
cp "$here/checks.sh" "$r/bin/checks.sh"
cp "$top/hw/usb/lodestone-usb-gadget.sh" "$r/bin/lodestone-usb-gadget.sh"
cp "$top/test/hil/e2e.sh" "$r/bin/lodestone-hil-e2e.sh"
chmod +x "$r/init" "$r/bin/checks.sh" "$r/bin/lodestone-usb-gadget.sh" "$r/bin/lodestone-hil-e2e.sh"
(cd "$r" && find . | cpio -o -H newc --quiet | gzip -1) >"$out"
