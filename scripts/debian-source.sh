#!/usr/bin/env bash
# SPDX-License-Identifier: BSD-3-Clause
#
# Unpack Debian source packages into a directory under the build tree, through a private apt
# configuration (its own deb-src list, package lists and cache) so the system's sources are left
# alone. Only Debian's archive is contacted. Idempotent: an unpacked package is not fetched again.
#
#   scripts/debian-source.sh TOOLS_DIR PACKAGE[/SUITE]...
# prints nothing on success but one line per package it fetches; the unpacked tree of PACKAGE is
# TOOLS_DIR/src/PACKAGE (a symlink to the versioned directory dpkg-source made). PACKAGE/SUITE
# takes the package from another suite of the same release (e.g. libgpiod/bookworm-backports,
# for libgpiod v2 on Debian 12); on a release other than the one SUITE belongs to, the package
# comes from the release itself. PACKAGE=VERSION takes exactly that source version (e.g. the one
# an installed binary package was built from: `dpkg-query -W -f='${source:Version}' qemu-user`);
# an unpacked tree of another version is replaced.
set -euo pipefail
tools=$(realpath -m "$1"); shift
apt_dir=$tools/apt
src_dir=$tools/src
mkdir -p "$apt_dir"/{lists/partial,cache/archives/partial,sources.list.d,preferences.d} "$src_dir"
# One run at a time per tools folder: `make test` builds the ARMv6 tree in the background while
# the native trees fetch their sources.
exec 9>"$apt_dir/.lock"
flock 9

suite=bookworm
if [ -r /etc/os-release ]; then
	suite=$(. /etc/os-release && echo "${VERSION_CODENAME:-bookworm}")
fi
mirror=${LODESTONE_DEBIAN_MIRROR:-http://deb.debian.org/debian}
sources="deb-src $mirror $suite main"
if [ "$suite" = bookworm ]; then
	sources="$sources
deb-src $mirror bookworm-backports main"
fi
if [ "$(cat "$apt_dir/sources.list" 2>/dev/null)" != "$sources" ]; then
	printf '%s\n' "$sources" >"$apt_dir/sources.list"
	rm -f "$apt_dir/.updated"
fi
cat >"$apt_dir/apt.conf.new" <<CONF
Dir::Etc::sourcelist "$apt_dir/sources.list";
Dir::Etc::sourceparts "$apt_dir/sources.list.d";
Dir::Etc::preferencesparts "$apt_dir/preferences.d";
Dir::State::Lists "$apt_dir/lists";
Dir::Cache "$apt_dir/cache";
APT::Sandbox::User "root";
CONF
mv "$apt_dir/apt.conf.new" "$apt_dir/apt.conf"
export APT_CONFIG=$apt_dir/apt.conf

updated=0
for arg in "$@"; do
	version=
	if [ "${arg#*=}" != "$arg" ]; then
		version=${arg#*=}
		arg=${arg%%=*}
	fi
	pkg=${arg%%/*}
	spec=$pkg
	if [ "$arg" != "$pkg" ] && [ "${arg#*/}" = "$suite-backports" ] && [ "$suite" = bookworm ]; then
		spec=$arg
	fi
	if [ -n "$version" ]; then
		spec=$pkg=$version
		[ "$(cat "$src_dir/$pkg/.unpacked" 2>/dev/null)" = "$version" ] && continue
	else
		[ -e "$src_dir/$pkg/.unpacked" ] && continue
	fi
	if [ $updated -eq 0 ] && [ ! -e "$apt_dir/.updated" ]; then
		echo "sources: apt-get update (deb-src $suite, private config $apt_dir/apt.conf)"
		apt-get -q update >/dev/null
		touch "$apt_dir/.updated"
		updated=1
	fi
	echo "sources: apt-get source $spec"
	work=$(mktemp -d "$src_dir/.fetch.XXXXXX")
	if ! (cd "$work" && apt-get -q source "$spec" >/dev/null 2>"$work/log"); then
		cat "$work/log" >&2
		rm -rf "$work"
		echo "sources: error: apt-get source $pkg failed" >&2
		exit 1
	fi
	dir=$(find "$work" -mindepth 1 -maxdepth 1 -type d -name "$pkg-*" | head -n1)
	[ -n "$dir" ] || { echo "sources: error: no unpacked tree for $pkg" >&2; exit 1; }
	rm -rf "$src_dir/$(basename "$dir")"
	mv "$dir" "$src_dir/"
	ln -sfn "$(basename "$dir")" "$src_dir/$pkg"
	printf '%s' "$version" >"$src_dir/$pkg/.unpacked"
	rm -rf "$work"
done
