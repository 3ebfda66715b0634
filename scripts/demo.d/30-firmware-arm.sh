#!/usr/bin/env bash
# Firmware on the STM32F4: the cross-built image (make arm) with its size and
# stack reports against the budgets, then its QEMU twin booting on an emulated
# STM32F405 (netduinoplus2) and the MAVLink it sends, decoded with our dialect.
set -euo pipefail
D="$OUT/firmware-arm"
B=build/arm/ports/stm32f4
mkdir -p "$D"
for f in orvs_fw.elf orvs_fw.bin orvs_fw.hex orvs_fw_size_report.txt orvs_fw_stack_report.txt; do
  [ -e "$B/$f" ] || { echo "missing $B/$f: run make arm" >&2; exit 1; }
  cp "$B/$f" "$D/"
done
cat "$D/orvs_fw_size_report.txt" | grep -v '\.debug\|\.comment\|\.ARM\.attributes'
cat "$D/orvs_fw_stack_report.txt" | grep -v '^  note:'
echo "-- QEMU twin (no replay windows in this build: boots, reports, exits)"
timeout 60 qemu-system-arm -M netduinoplus2 -nographic -monitor none \
  -semihosting-config enable=on,target=native -icount shift=auto \
  -serial null -serial "file:$D/qemu_boot.mavlink" -kernel "$B/orvs_fw_qemu.elf"
.venv/bin/python - "$D/qemu_boot.mavlink" <<'PY'
import sys
from orvs import protocol
from orvs.fwtool.monitor import status_names, table_state_name

for m in protocol.parse(open(sys.argv[1], "rb").read()):
    if m.get_type() == "STATUSTEXT":
        print(f"STATUSTEXT severity {m.severity}: {m.text}")
    elif m.get_type() == protocol.STATUS:
        print(f"ORVS_STATUS fw {m.fw_version:#08x} frames {m.frames} overruns {m.overruns} "
              f"table {table_state_name(m.table_state)} status {' '.join(status_names(m.status))}")
PY
echo "outputs: $D (image .elf/.bin/.hex, size and stack reports, qemu_boot.mavlink)"
