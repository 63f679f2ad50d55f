#!/usr/bin/env bash
# SPDX-License-Identifier: BSD-3-Clause
# liblodestone-client as an app sees it: `cmake --install` into a scratch prefix, then the
# example app compiled with nothing but `pkg-config lodestone-client`, run against lodestoned,
# and a refused token reported as such.
#   test_client_install.sh BUILD SRC WORK [SANITIZED]
set -euo pipefail
build=$1 src=$2 work=$3 sanitized=${4:-0}
rm -rf "$work" && mkdir -p "$work"
cmake --install "$build" --prefix "$work/prefix" >/dev/null
pc=$(find "$work/prefix" -name lodestone-client.pc)
[ -n "$pc" ] || { echo "no lodestone-client.pc installed"; exit 1; }
export PKG_CONFIG_PATH=$(dirname "$pc")
flags=$(pkg-config --cflags --libs lodestone-client)
san=()
# a sanitized build installs an instrumented library: the app needs the same runtime
[ "$sanitized" = 1 ] && san=(-fsanitize=address,undefined)
cc -std=c11 -Wall -Wextra -Werror "${san[@]}" "$src/daemon/client/example.c" $flags -o "$work/example"
nm -D --defined-only "$(find "$work/prefix" -name 'liblodestone-client.so.0*' | head -1)" |
	awk '{print $3}' | grep -v '^lsc_' | grep -v '^$' && { echo "symbols other than lsc_* exported"; exit 1; }
store=$work/s.db
token=$("$build/bin/lodestone" device add --store "$store" --id app)
port=$(/usr/bin/python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
"$build/bin/lodestoned" --listen 127.0.0.1:$port --store "$store" >"$work/d.log" 2>&1 &
pid=$!
trap 'kill $pid 2>/dev/null; wait $pid 2>/dev/null || true' EXIT
for _ in $(seq 100); do grep -q "listening on" "$work/d.log" && break; sleep 0.05; done
export LD_LIBRARY_PATH=$(dirname "$(find "$work/prefix" -name 'liblodestone-client.so' | head -1)")
out=$("$work/example" 127.0.0.1 $port "$token" 1)
echo "$out"
echo "$out" | grep -q "^session s"
if "$work/example" 127.0.0.1 $port 0000 1 2>"$work/refused.txt"; then
	echo "an unknown token was accepted"; exit 1
fi
grep -q "refused: unknown or revoked token" "$work/refused.txt"
echo "client install: ok"
