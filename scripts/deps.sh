#!/usr/bin/env bash
# SPDX-License-Identifier: BSD-3-Clause
#
# Install the Debian packages Lodestone's build and tests need. Idempotent: when everything is
# present it only asks dpkg and exits (well under a second). Uses sudo when not root. Prints
# exactly what it installs. Stops, naming the package, when one is missing from the archive.
#
# libgpiod: the firmware targets the v2 API. Debian 12 (bookworm) ships v1 in main and v2 in
# bookworm-backports, so on bookworm only, the backports suite is added (a separate .sources file)
# and libgpiod is taken from it. Later Debian releases carry v2 in main.
set -euo pipefail

# One package per line, grouped by who needs it. Keep this list the single source of truth.
PACKAGES=(
	# build
	build-essential cmake ninja-build pkg-config
	# wire protocol: nanopb generator and runtime sources, protoc + Python protobuf for interop
	nanopb protobuf-compiler python3-protobuf
	# C unit tests
	libcmocka-dev
	# ARMv6: qemu user mode, a venv for ziglang from PyPI, dpkg-source for `apt-get source`
	qemu-user python3-venv dpkg-dev
	# lint, fuzz (clang + compiler-rt for libFuzzer and the sanitizers)
	clang clang-format clang-tidy libclang-rt-14-dev
	# daemon
	libeigen3-dev libsqlite3-dev sqlite3 libmosquitto-dev mosquitto libusb-1.0-0-dev libhidapi-dev
	libssl-dev
	# service tests: self-signed test certificates
	openssl
	# tests of hardware code paths without hardware; instruction counts (callgrind on x86, qemu's
	# insn plugin on ARMv6, built against glib by make bench)
	umockdev libumockdev-dev valgrind libglib2.0-dev
	# the VM rig (test/vm/): Debian's kernel under qemu TCG, an initramfs of busybox, iproute2,
	# can-utils, bluez's btvirt (bluez-test-tools), kmod's depmod/modprobe, cpio
	qemu-system-x86 busybox-static iproute2 can-utils bluez-test-tools kmod cpio
	# evaluation scripts (the shared LOBO scorer) and `lodestone eval`'s plots (PNG and SVG)
	python3-numpy python3-matplotlib
	# the web console page's script, tested under node (test/unit/daemon/console/), and the page
	# itself in headless Chromium over WebDriver (test/service/test_console_browser.py)
	nodejs chromium chromium-driver
)
BACKPORT_PACKAGES=(libgpiod-dev gpiod)

log() { printf 'deps: %s\n' "$*"; }
die() { printf 'deps: error: %s\n' "$*" >&2; exit 1; }

SUDO=()
if [ "$(id -u)" -ne 0 ]; then
	command -v sudo >/dev/null || die "not root and sudo is not installed"
	SUDO=(sudo)
fi
APT_OPTS=(-o DPkg::Lock::Timeout=600 -y -q --no-install-recommends)
export DEBIAN_FRONTEND=noninteractive

codename=""
if [ -r /etc/os-release ]; then
	codename=$(. /etc/os-release && echo "${VERSION_CODENAME:-}")
fi
command -v dpkg-query >/dev/null || die "this installer needs a Debian system (no dpkg-query)"

installed() { # pkg -> 0 if installed
	[ "$(dpkg-query -W -f='${db:Status-Abbrev}' "$1" 2>/dev/null)" = "ii " ]
}
gpiod_v2() {
	local v
	v=$(dpkg-query -W -f='${Version}' libgpiod-dev 2>/dev/null) || return 1
	installed libgpiod-dev && dpkg --compare-versions "$v" ge 2
}

missing=()
for p in "${PACKAGES[@]}"; do
	installed "$p" || missing+=("$p")
done
need_gpiod=0
if ! gpiod_v2 || ! installed gpiod; then
	need_gpiod=1
fi

if [ ${#missing[@]} -eq 0 ] && [ $need_gpiod -eq 0 ]; then
	log "all $((${#PACKAGES[@]} + ${#BACKPORT_PACKAGES[@]})) packages present"
	exit 0
fi

updated=0
apt_update() {
	[ $updated -eq 1 ] && return 0
	log "apt-get update"
	"${SUDO[@]}" apt-get -o DPkg::Lock::Timeout=600 -q update >/dev/null
	updated=1
}
has_candidate() { # pkg [release] -> 0 if the archive has it
	local c
	c=$(apt-cache policy "$1" 2>/dev/null | awk '/Candidate:/ {print $2}')
	[ -n "$c" ] && [ "$c" != "(none)" ]
}

if [ ${#missing[@]} -gt 0 ]; then
	for p in "${missing[@]}"; do
		if ! has_candidate "$p"; then
			apt_update
			has_candidate "$p" || die "package '$p' is not in this machine's apt archive " \
				"(apt-cache policy $p: no candidate); add a source that has it and re-run"
		fi
	done
	log "installing: ${missing[*]}"
	"${SUDO[@]}" apt-get "${APT_OPTS[@]}" install "${missing[@]}" >/dev/null ||
		die "apt-get install failed for: ${missing[*]}"
fi

if [ $need_gpiod -eq 1 ]; then
	if [ "$codename" = "bookworm" ]; then
		if ! grep -rqs 'bookworm-backports' /etc/apt/sources.list /etc/apt/sources.list.d/; then
			log "adding bookworm-backports (libgpiod v2) as /etc/apt/sources.list.d/lodestone-backports.sources"
			printf '%s\n' 'Types: deb' 'URIs: http://deb.debian.org/debian' \
				'Suites: bookworm-backports' 'Components: main' \
				'Signed-By: /usr/share/keyrings/debian-archive-keyring.gpg' |
				"${SUDO[@]}" tee /etc/apt/sources.list.d/lodestone-backports.sources >/dev/null
			updated=0
		fi
		apt_update
		# (captured first: under pipefail, grep -q closing the pipe early fails the pipeline)
		policy=$(apt-cache policy libgpiod-dev 2>/dev/null || true)
		case $policy in
		*bookworm-backports*) ;;
		*) die "package 'libgpiod-dev' (v2) is not in bookworm-backports here" ;;
		esac
		log "installing from bookworm-backports: ${BACKPORT_PACKAGES[*]}"
		"${SUDO[@]}" apt-get "${APT_OPTS[@]}" install -t bookworm-backports \
			"${BACKPORT_PACKAGES[@]}" >/dev/null || die "apt-get install -t bookworm-backports failed"
	else
		for p in "${BACKPORT_PACKAGES[@]}"; do
			has_candidate "$p" || { apt_update; has_candidate "$p"; } ||
				die "package '$p' is not in this machine's apt archive"
		done
		log "installing: ${BACKPORT_PACKAGES[*]}"
		"${SUDO[@]}" apt-get "${APT_OPTS[@]}" install "${BACKPORT_PACKAGES[@]}" >/dev/null
	fi
	gpiod_v2 || die "libgpiod-dev >= 2 is required (installed: $(dpkg-query -W -f='${Version}' libgpiod-dev 2>/dev/null || echo none))"
fi
log "done"
