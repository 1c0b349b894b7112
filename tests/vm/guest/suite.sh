#!/bin/sh
# Smoke suite (runs inside the guest).
v4l2-ctl --list-devices && echo "PASS v4l2-ctl" || echo "FAIL v4l2-ctl"
ls /sys/devices/platform/ | grep gpio; ls /sys/devices/platform/gpio-sim.0/ 2>&1
candump -h 2>&1 | head -2
ip link show vcan0 && echo "PASS vcan" || echo "FAIL vcan"
./hrc-guard --help | head -3 && echo "PASS daemon-runs" || echo "FAIL daemon-runs"
