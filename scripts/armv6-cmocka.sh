#!/usr/bin/env bash
# SPDX-License-Identifier: BSD-3-Clause
#
# Build CMocka for ARMv6 (static, musl) from Debian's cmocka source package with zig cc, and
# install it into a private prefix. Debian's armhf libcmocka is ARMv7 code and cannot run on a
# Pi Zero or under `qemu-arm -cpu arm1176`. Idempotent.
#
#   scripts/armv6-cmocka.sh TOOLS_DIR PREFIX
set -euo pipefail
tools=$(realpath -m "$1")
prefix=$(realpath -m "$2")
src=$tools/src/cmocka
build=$prefix/.cmocka-build
[ -e "$prefix/lib/libcmocka-static.a" ] && [ -e "$prefix/include/cmocka.h" ] && exit 0
[ -d "$src" ] || { echo "armv6-cmocka: no cmocka sources in $src" >&2; exit 1; }

mkdir -p "$prefix"
echo "armv6: building CMocka $(basename "$(readlink -f "$src")") with zig cc"
cmake -S "$src" -B "$build" -G Ninja -Wno-dev \
	-DCMAKE_TOOLCHAIN_FILE="$(realpath "$(dirname "$0")/../cmake/armv6-zig.cmake")" \
	-DLODESTONE_ZIG_BIN="$tools/zig/bin" -DCMAKE_BUILD_TYPE=Release \
	-DWITH_STATIC_LIB=ON -DBUILD_STATIC_LIB=ON -DWITH_EXAMPLES=OFF -DUNIT_TESTING=OFF \
	>"$build.log" 2>&1 || { cat "$build.log" >&2; exit 1; }
cmake --build "$build" --target cmocka-static >>"$build.log" 2>&1 || { cat "$build.log" >&2; exit 1; }
mkdir -p "$prefix/lib" "$prefix/include"
cp "$build/src/libcmocka-static.a" "$prefix/lib/"
cp "$src/include/cmocka.h" "$prefix/include/"
