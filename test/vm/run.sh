#!/usr/bin/env bash
# SPDX-License-Identifier: BSD-3-Clause
#
# test/vm/run.sh BIN_DIR WORK_DIR [CHECKS]: the VM rig. Debian's kernel (scripts/vm-kernel.sh)
# and an initramfs around the binaries in BIN_DIR (test/vm/mkinitramfs.sh) boot under
# qemu-system-x86_64 -accel tcg (KVM hangs on these machines); /init runs test/vm/checks.sh
# (CHECKS: comma-separated subset of can,hid,usb,ble,svc-usb,svc-ble) and powers off. The serial log is
# WORK_DIR/vm.log; exit status 0 only when every check passed. Time-boxed (VM_TIMEOUT, 300 s).
set -euo pipefail
bin=$(cd "$1" && pwd)
work=$2
checks=${3:-}
here=$(cd "$(dirname "$0")" && pwd)
top=$(cd "$here/../.." && pwd)
mkdir -p "$work"
work=$(cd "$work" && pwd)
ver=$("$top/scripts/vm-kernel.sh" "$work")
kdir=$work/kernel/$ver
"$here/mkinitramfs.sh" "$kdir/root" "$ver" "$bin" "$work/initrd.gz"
append="console=ttyS0 quiet panic=-1 oops=panic"
# VM_DEBUG=1: kernel messages on the console and a shell trace of the checks.
[ -n "${VM_DEBUG:-}" ] && append="console=ttyS0 loglevel=8 panic=-1 lodestone.vm_trace=1"
[ -n "$checks" ] && append="$append lodestone.vm_checks=$checks"
echo "vm: booting $ver under qemu TCG (log: $work/vm.log)"
start=$(date +%s)
set +e
timeout "${VM_TIMEOUT:-300}" qemu-system-x86_64 -accel tcg -cpu max -m 1024 -smp 2 \
	-kernel "$kdir/vmlinuz" -initrd "$work/initrd.gz" -append "$append" \
	-nographic -no-reboot -monitor none -serial "file:$work/vm.log" </dev/null >/dev/null 2>&1
rc=$?
set -e
grep -a '^vm: \|^    ' "$work/vm.log" || true
echo "vm: wall time $(($(date +%s) - start)) s"
if [ $rc -eq 124 ]; then
	echo "vm: FAIL: timed out after ${VM_TIMEOUT:-300} s"
	exit 1
fi
summary=$(grep -a '^vm: [0-9]* passed, [0-9]* failed' "$work/vm.log" | tail -1 || true)
[ -n "$summary" ] || { echo "vm: FAIL: no summary (the VM died?)"; tail -20 "$work/vm.log"; exit 1; }
failed=$(echo "$summary" | sed 's/.* \([0-9]*\) failed.*/\1/')
[ "$failed" = 0 ]
