#!/bin/sh
# SPDX-License-Identifier: BSD-3-Clause
# Every tracked file that starts with "#!" is committed executable: the READMEs run the scripts
# directly (test/eval/scalar_diff.py ...), and a clone gets the mode git has, not the author's.
set -eu
bad=$(git ls-files -s | while read -r mode _ _ path; do
	[ "$mode" = 100644 ] && [ "$(head -c 2 "$path" 2>/dev/null)" = '#!' ] && echo "$path"
done || true)
if [ -n "$bad" ]; then
	echo "scripts/check-exec.sh: these start with #! but are not executable in git" \
		"(git update-index --chmod=+x FILE):" >&2
	echo "$bad" >&2
	exit 1
fi
echo "check-exec: every #! script is executable"
