#!/usr/bin/env bash
# SPDX-License-Identifier: BSD-3-Clause
#
# Build libgpiod v2 for ARMv6 (static, musl) with zig cc and install it into a private prefix,
# for the Pi Zero builds of lodestone-beacon and lodestone-tag. Debian's armhf libgpiod is ARMv7
# code; there is no armv6 Debian architecture. Idempotent.
#
# Sources, in order:
#   1. Debian's libgpiod source package from bookworm-backports (v2.1.3), via
#      scripts/debian-source.sh (the v2 API is in backports on Debian 12, in main later);
#   2. when this machine's Debian mirror cannot serve that source package (some mirrors and
#      proxies carry the backports binaries but not their sources), the PyPI sdist of
#      libgpiod's own Python bindings, gpiod==2.1.3, which bundles the libgpiod 2.1 C library
#      (lib/*.c, include/gpiod.h, lib/uapi/gpio.h), fetched with pip into the build tree.
# Only the C library is built (no tools, no bindings); nothing is committed to the repository.
#
#   scripts/armv6-libgpiod.sh TOOLS_DIR PREFIX
set -euo pipefail
tools=$(realpath -m "$1")
prefix=$(realpath -m "$2")
here=$(cd "$(dirname "$0")" && pwd)
PYPI_VERSION=2.1.3
[ -e "$prefix/lib/libgpiod.a" ] && [ -e "$prefix/include/gpiod.h" ] && exit 0

src=""
version=""
if "$here/debian-source.sh" "$tools" libgpiod/bookworm-backports 2>"$tools/libgpiod-source.log"; then
	src=$tools/src/libgpiod
	version=$(sed -n 's/^AC_INIT(\[libgpiod\], *\[\{0,1\}\([0-9.]*\).*/\1/p' "$src/configure.ac" | head -n1)
else
	echo "armv6-libgpiod: Debian's libgpiod source package is not available from this mirror" \
		"($(grep -m1 -o '404  Not Found' "$tools/libgpiod-source.log" || echo 'fetch failed'));" \
		"using the libgpiod C library bundled in PyPI's gpiod==$PYPI_VERSION sdist"
	dl=$tools/src/.pypi-gpiod
	mkdir -p "$dl"
	if [ ! -e "$dl/gpiod-$PYPI_VERSION.tar.gz" ]; then
		"$tools/venv/bin/python" -m pip download -q --disable-pip-version-check --no-deps \
			--no-binary :all: "gpiod==$PYPI_VERSION" -d "$dl"
	fi
	tar xzf "$dl/gpiod-$PYPI_VERSION.tar.gz" -C "$dl"
	src=$dl/gpiod-$PYPI_VERSION
	version=$(cat "$src/libgpiod-version.txt")
fi
[ -n "$version" ] || version=2
[ -e "$src/include/gpiod.h" ] && [ -e "$src/lib/chip.c" ] || {
	echo "armv6-libgpiod: no libgpiod library sources in $src" >&2
	exit 1
}

echo "armv6: building libgpiod $version (C library) with zig cc"
obj=$prefix/.libgpiod-build
rm -rf "$obj"
mkdir -p "$obj" "$prefix/lib" "$prefix/include"
for c in "$src"/lib/*.c; do
	"$tools/zig/bin/zig-cc" -target arm-linux-musleabihf -mcpu=arm1176jzf_s -O2 -std=gnu11 \
		-D_GNU_SOURCE -DGPIOD_VERSION_STR="\"$version\"" -I"$src/include" -I"$src/lib" \
		-c "$c" -o "$obj/$(basename "$c" .c).o"
done
"$tools/zig/bin/zig-ar" rcs "$prefix/lib/libgpiod.a" "$obj"/*.o
cp "$src/include/gpiod.h" "$prefix/include/"
