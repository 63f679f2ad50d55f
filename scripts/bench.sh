#!/usr/bin/env bash
# SPDX-License-Identifier: BSD-3-Clause
# Run the benchmarks of BUILD and write BUILD/bench/*.json. Times are reported as ratios against
# a baseline measured in the same run; instruction counts come from callgrind (x86) and from
# qemu's instruction-count plugin (ARMv6), both repeatable. The measures are defined in
# test/bench/README.md.
#   scripts/bench.sh BUILD_DIR [ARMV6_BUILD_DIR]
# Progress goes to stderr, a line per step; a summary table to stdout at the end.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
build=$(realpath "$1")
armv6=$(realpath -m "${2:-$root/build-armv6}")
tools=$build/tools
out=$build/bench
work=$out/work
particles=10000
traces=(scott/0 cic/0)
data=$root/../shared/data/slam3d
mkdir -p "$out"
rm -rf "$work"
mkdir -p "$work"

say() { printf 'bench: %s\n' "$*" >&2; }

# instructions BINARY ARGS...: total guest instructions of one run (callgrind Ir).
instructions() {
	local f
	f=$(mktemp)
	valgrind --tool=callgrind --callgrind-out-file="$f" "$@" >/dev/null 2>&1
	awk '/^summary:/ {print $2}' "$f"
	rm -f "$f"
}

# --- protocol decoder (proto.json) ---------------------------------------------------------------
say "protocol decoder: timing, then two callgrind runs"
res=$("$build/bench-bin/bench_proto" 20000)
frames=$(echo "$res" | sed -E 's/.*"frames_per_pass":([0-9]+).*/\1/')
i_full=$(instructions "$build/bench-bin/bench_proto" 200 decode-only)
i_zero=$(instructions "$build/bench-bin/bench_proto" 0 decode-only)
ipf=$(( (i_full - i_zero) / (200 * frames) ))
echo "${res%\}},\"x86_instructions_per_frame\":$ipf}" >"$out/proto.json"
say "wrote $out/proto.json: $(cat "$out/proto.json")"

# --- particle filter (pf.json) -------------------------------------------------------------------
for t in "${traces[@]}"; do
	[ -f "$data/$t/uwb.csv" ] || { say "error: no trace $data/$t"; exit 1; }
done

# Timing first, alone on the machine: nothing else of ours runs while it measures.
say "particle filter: timing fixed, double and the baseline ($particles particles)"
"$build/bench-bin/bench_pf" "$particles" >"$work/timing.json"

# The ARMv6 instruction counter: qemu's sample plugin insn.c, from the Debian source of the
# installed qemu (the plugin API must match the binary's), built once into $tools/qemu-plugin.
# On failure, armv6_reason says why and no ARMv6 number is reported.
armv6_reason=""
plugin=$tools/qemu-plugin/libinsn.so
qemu_version=$(qemu-arm --version 2>/dev/null | head -n1) || true
build_plugin() {
	local v src f
	if ! command -v qemu-arm >/dev/null; then
		armv6_reason="qemu-arm is not installed (Debian package qemu-user)"
		return
	fi
	if ! v=$(dpkg-query -W -f='${source:Version}' qemu-user 2>/dev/null) || [ -z "$v" ]; then
		armv6_reason="qemu-arm does not come from Debian's qemu-user: no source package to build its plugin from"
		return
	fi
	if [ -f "$plugin" ] && [ "$(cat "$plugin.version" 2>/dev/null)" = "$v" ]; then
		say "ARMv6: qemu plugin $plugin (cached, qemu source $v)"
		return
	fi
	say "ARMv6: fetching the Debian source of qemu $v (once; cached in $tools/src)"
	if ! "$root/scripts/debian-source.sh" "$tools" "qemu=$v" >&2; then
		armv6_reason="apt-get source qemu=$v failed (see the messages above): cannot build qemu's insn plugin"
		return
	fi
	src=$tools/src/qemu
	f=""
	for cand in tests/plugin/insn.c tests/tcg/plugins/insn.c contrib/plugins/insn.c; do
		[ -f "$src/$cand" ] && { f=$src/$cand; break; }
	done
	if [ -z "$f" ] || [ ! -f "$src/include/qemu/qemu-plugin.h" ]; then
		armv6_reason="qemu source $v has no insn.c plugin or no include/qemu/qemu-plugin.h"
		return
	fi
	if ! pkg-config --exists glib-2.0; then
		armv6_reason="glib-2.0 development files missing (libglib2.0-dev): cannot build the plugin"
		return
	fi
	say "ARMv6: building ${f#"$src/"} as $plugin"
	mkdir -p "$tools/qemu-plugin"
	# shellcheck disable=SC2046 # pkg-config prints several words
	if ! gcc -O2 -shared -fPIC -I "$src/include/qemu" $(pkg-config --cflags glib-2.0) "$f" \
		-o "$plugin.tmp" $(pkg-config --libs glib-2.0) >"$work/plugin-build.log" 2>&1; then
		cat "$work/plugin-build.log" >&2
		armv6_reason="gcc could not build ${f#"$src/"} from qemu source $v (log: $work/plugin-build.log)"
		return
	fi
	mv "$plugin.tmp" "$plugin"
	echo "$v" >"$plugin.version"
}
# check_plugin: qemu loads it and it counts (a short run of the ARMv6 binary's --help).
check_plugin() {
	local err
	if ! err=$(qemu-arm -cpu arm1176 -plugin "$plugin,inline=on" -d plugin -D "$work/plugin-check" \
		"$armv6/bin/lodestone" --help 2>&1 >/dev/null) ||
		! grep -Eq '^(total )?insns: [1-9][0-9]*$' "$work/plugin-check"; then
		armv6_reason="qemu-arm -cpu arm1176 does not run the insn plugin: ${err:-no count in its log}"
		armv6_reason=${armv6_reason%%$'\n'*}
	fi
}
if [ ! -x "$armv6/bin/lodestone" ]; then
	armv6_reason="no ARMv6 binary $armv6/bin/lodestone (make cross builds it)"
else
	build_plugin
	[ -n "$armv6_reason" ] || check_plugin
fi
[ -z "$armv6_reason" ] || say "ARMv6: no instruction counts: $armv6_reason"

# One counted replay per job; each leaves NAME.count, NAME.stderr (the replay's summary) and
# NAME.out (its poses) in $work.
x86_job() { # NAME TRACE SCALAR
	local f=$work/$1
	valgrind --tool=callgrind --callgrind-out-file="$f.callgrind" --log-file="$f.valgrind" \
		"$build/bin/lodestone" replay --format slam3d --trace "$data/$2" \
		--particles "$particles" --scalar "$3" --out "$f.out" >/dev/null 2>"$f.stderr" ||
		return $?
	awk '/^summary:/ {print $2}' "$f.callgrind" >"$f.count"
	rm -f "$f.callgrind"
}
armv6_job() { # NAME TRACE SCALAR
	local f=$work/$1
	qemu-arm -cpu arm1176 -plugin "$plugin,inline=on" -d plugin -D "$f.plugin" \
		"$armv6/bin/lodestone" replay --format slam3d --trace "$data/$2" \
		--particles "$particles" --scalar "$3" --out "$f.out" >/dev/null 2>"$f.stderr" ||
		return $?
	# insn.c prints "insns: N" (inline) or "total insns: N"
	awk '/^(total )?insns: [0-9]+$/ {n = $NF} END {if (n != "") print n}' "$f.plugin" >"$f.count"
}

# Counting jobs, as many at a time as there are processors (counts do not depend on it), with a
# heartbeat while they run.
par=$(nproc)
pids=()
start() { # NAME FUNCTION ARGS...
	local name=$1
	shift
	while [ "$(running)" -ge "$par" ]; do
		wait -n "${pids[@]}" 2>/dev/null || true
	done
	say "start $name"
	(
		t0=$SECONDS
		rc=0
		"$@" || rc=$?
		echo "$rc" >"$work/$name.rc"
		say "done  $name: $(cat "$work/$name.count" 2>/dev/null || echo '?') instructions, $((SECONDS - t0)) s, exit $rc"
	) &
	pids+=($!)
	touch "$work/$name.started"
}
running() {
	local n=0 p
	for p in "${pids[@]}"; do
		kill -0 "$p" 2>/dev/null && n=$((n + 1))
	done
	echo $n
}
heartbeat() { # a line every 30 s; its sleep holds no output open and dies with it
	local t0=$SECONDS sp=""
	trap 'kill "$sp" 2>/dev/null; exit 0' TERM
	while :; do
		sleep 30 </dev/null >/dev/null 2>&1 &
		sp=$!
		wait "$sp"
		local busy=() s
		for s in "$work"/*.started; do
			[ -e "$s" ] || continue
			s=$(basename "$s" .started)
			[ -e "$work/$s.rc" ] || busy+=("$s")
		done
		say "... $((SECONDS - t0)) s, running: ${busy[*]:-none}"
	done
}
heartbeat &
hb=$!
trap 'kill "$hb" 2>/dev/null || true' EXIT

say "instruction counts: ${#traces[@]} traces x fixed, double (callgrind) and fixed (qemu arm1176), $particles particles, $par at a time"
names=()
for t in "${traces[@]}"; do
	tag=${t//\//-}
	if [ -z "$armv6_reason" ]; then
		start "armv6-$tag-fixed" armv6_job "armv6-$tag-fixed" "$t" fixed
		names+=("armv6-$tag-fixed")
	fi
	for s in fixed double; do
		start "x86-$tag-$s" x86_job "x86-$tag-$s" "$t" "$s"
		names+=("x86-$tag-$s")
	done
done
wait "${pids[@]}" || true
kill "$hb" 2>/dev/null || true
for n in "${names[@]}"; do
	if [ "$(cat "$work/$n.rc")" != 0 ] || [ ! -s "$work/$n.count" ]; then
		say "error: $n failed (exit $(cat "$work/$n.rc")); its stderr:"
		cat "$work/$n.stderr" >&2
		[ ! -f "$work/$n.valgrind" ] || tail -n 20 "$work/$n.valgrind" >&2
		exit 1
	fi
done

commit=$(git -C "$root" rev-parse HEAD)
dirty=false
[ -z "$(git -C "$root" status --porcelain --untracked-files=no)" ] || dirty=true
cxx=$(sed -n 's/^CMAKE_CXX_COMPILER:[A-Z]*=//p' "$build/CMakeCache.txt")
args=(--work "$work" --out "$out/pf.json" --commit "$commit" --dirty "$dirty"
	--particles "$particles" --data "$data" --data-label "../shared/data/slam3d"
	--build-type "$(sed -n 's/^CMAKE_BUILD_TYPE:[A-Z]*=//p' "$build/CMakeCache.txt")"
	--cxx "$("$cxx" --version | head -n1)" --valgrind "$(valgrind --version)"
	--qemu "$qemu_version" --cpu "$(sed -n 's/^model name[^:]*: //p' /proc/cpuinfo | head -n1)"
	--x86-binary "${build#"$root/"}/bin/lodestone" --armv6-binary "${armv6#"$root/"}/bin/lodestone"
	--armv6-reason "$armv6_reason")
for t in "${traces[@]}"; do
	args+=(--trace "$t")
done
python3 "$root/test/bench/pf_report.py" "${args[@]}"
python3 -m json.tool "$out/pf.json" >/dev/null
say "wrote $out/pf.json"
