#!/usr/bin/env bash
# SPDX-License-Identifier: BSD-3-Clause
#
# scripts/vm-kernel.sh DIR: Debian's amd64 kernel (the one linux-image-amd64 points at) unpacked
# into DIR/kernel: vmlinuz and lib/modules/VERSION with modules.dep. Downloads the .deb with
# `apt-get download` (Debian's archive, no other network) once; later runs only check.
# Prints the kernel version.
set -euo pipefail
dir=$1
mkdir -p "$dir"
dir=$(cd "$dir" && pwd)
pkg=$(apt-cache depends linux-image-amd64 2>/dev/null | awk '/Depends: linux-image-[0-9]/ {print $2; exit}')
if [ -z "$pkg" ]; then
	apt-get -o DPkg::Lock::Timeout=600 -q update >/dev/null
	pkg=$(apt-cache depends linux-image-amd64 | awk '/Depends: linux-image-[0-9]/ {print $2; exit}')
fi
[ -n "$pkg" ] || { echo "vm-kernel: linux-image-amd64 has no kernel dependency here" >&2; exit 1; }
ver=${pkg#linux-image-}
if [ ! -f "$dir/kernel/$ver/vmlinuz" ]; then
	rm -rf "$dir/kernel/$ver" "$dir/dl"
	mkdir -p "$dir/dl" "$dir/kernel/$ver"
	(cd "$dir/dl" && apt-get download "$pkg" >/dev/null 2>&1) ||
		{ echo "vm-kernel: apt-get download $pkg failed" >&2; exit 1; }
	dpkg-deb -x "$dir"/dl/*.deb "$dir/kernel/$ver/root"
	cp "$dir/kernel/$ver/root/boot/vmlinuz-$ver" "$dir/kernel/$ver/vmlinuz"
	depmod -b "$dir/kernel/$ver/root" "$ver"
	rm -rf "$dir/dl"
fi
echo "$ver"
