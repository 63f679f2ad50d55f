#!/usr/bin/env bash
# SPDX-License-Identifier: BSD-3-Clause
# clang-tidy over every project source in BUILD's compile_commands.json (generated code and
# third-party runtime sources excluded). Zero findings or it fails.
#   scripts/tidy.sh BUILD_DIR JOBS
set -euo pipefail
build=$1
jobs=${2:-2}
top=$(cd "$(dirname "$0")/.." && pwd)
[ -f "$build/compile_commands.json" ] || { echo "tidy: no $build/compile_commands.json" >&2; exit 1; }
mapfile -t files < <(cd "$top" && git ls-files '*.c' '*.cc' '*.cpp' | grep -v '^test/fuzz/')
[ ${#files[@]} -gt 0 ] || exit 0
abs=()
for f in "${files[@]}"; do
	grep -q "\"file\": \"$top/$f\"" "$build/compile_commands.json" && abs+=("$top/$f")
done
echo "clang-tidy: ${#abs[@]} files"
log=$(mktemp)
db=$(mktemp -d)
trap 'rm -rf "$log" "$db"' EXIT
# The tree is built by GCC: its constexpr limits for the compile-time tables (daemon/CMakeLists)
# become clang's, which clang-tidy parses with.
sed -e 's/-fconstexpr-ops-limit=[0-9]*/-fconstexpr-steps=2000000000/g' \
	-e 's/-fconstexpr-loop-limit=[0-9]*//g' "$build/compile_commands.json" >"$db/compile_commands.json"
printf '%s\n' "${abs[@]}" | xargs -P "$jobs" -n 4 clang-tidy -p "$db" --quiet >"$log" 2>&1 || true
if grep -E '(warning|error):' "$log" | grep -v '^[0-9]* warnings? generated' >/dev/null; then
	grep -E -A3 '(warning|error):' "$log"
	echo "clang-tidy: findings above" >&2
	exit 1
fi
echo "clang-tidy: no findings"
