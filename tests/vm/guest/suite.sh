#!/bin/sh
# The virtual-hardware suite, run inside the guest by tests/vm/run. Prints one line per check:
# "PASS name detail" / "FAIL name detail", and "MEASURE key value unit" for the figures.
cd /mnt
# The daemon and its libraries run from the guest's RAM, and only the daemon gets them: a peer tool
# loading its libraries over 9p takes seconds to start in the emulated guest, which would land in
# the reaction times (measure-reaction starts its clock when it starts the fault command).
cp ./hrc-guard /tmp/hrc-guard && cp -r ./lib /tmp/lib
D="env LD_LIBRARY_PATH=/tmp/lib /tmp/hrc-guard"
ARCH=$(uname -m)
# The gpio-sim chip by its label (init names it "hrc-sim"): its number is the machine's business
# (on arm64 -M virt the PL061 is gpiochip0). The daemon runs on copies of the configs naming it.
CHIP=$(gpiodetect | sed -n 's/^\(gpiochip[0-9]*\) \[hrc-sim\].*/\1/p')
SIM=$(ls -d /sys/devices/platform/gpio-sim.*/"$CHIP" 2>/dev/null | head -1)
sed "s#^chip = .*#chip = \"/dev/$CHIP\"#" safety.toml > /tmp/safety.toml
sed -e 's#^safety = .*#safety = "/tmp/safety.toml"#' -e 's#= "pose2sim-demo#= "/mnt/pose2sim-demo#' appliance.toml > /tmp/appliance.toml
STOP_V=$SIM/sim_gpio0/value
WARN_V=$SIM/sim_gpio1/value
FPS=15
LOG=/tmp/daemon.log
pass() { echo "PASS $*"; }
fail() { echo "FAIL $*"; }
check() { name=$1; shift; if "$@"; then pass "$name"; else fail "$name"; fi; }
# Where the guest's time goes: each part of the suite starts with its uptime.
part() { echo "INFO part $1 uptime=$(cut -d' ' -f1 /proc/uptime)"; }
json_num() { sed -n "s/.*\"$2\":\([0-9.]*\).*/\1/p" "$1"; }
metric() { wget -qO- http://127.0.0.1:9187/metrics 2>/dev/null | grep "^$1" | awk '{print $2}'; }
# Total size of files from their metadata: busybox wc -c on a pipe counts byte by byte, which for
# the ~100 MB of a recording takes minutes in an emulated guest.
bytes_of() { ls -ln "$@" 2>/dev/null | awk '{s+=$5} END{print s+0}'; }
within() { awk -v v="$1" -v lo="$2" -v hi="$3" 'BEGIN{exit !(v!="" && v>=lo && v<=hi)}'; }
start_daemon() {
  # With the environment the shipped unit gives it (systemd/hrc-guard.service): malloc on huge pages.
  env GLIBC_TUNABLES=glibc.malloc.hugetlb=1 $D run "${1:-/tmp/appliance.toml}" >>$LOG 2>&1 &
  PID=$!
  i=0; while [ $i -lt 600 ]; do [ "$(cat $STOP_V)" = 1 ] && return 0; sleep 0.1; i=$((i+1)); done
  return 1
}
stop_daemon() { kill "$PID" 2>/dev/null; wait "$PID" 2>/dev/null; }
# After a kill measurement: if measure-reaction gave up before its signal (the outputs never showed
# RUN), the daemon still runs and a plain wait would hang the suite.
reap() { kill -9 "$PID" 2>/dev/null; wait "$PID" 2>/dev/null; }

echo "INFO arch $ARCH, kernel $(uname -r), $(ls /dev/v4l/by-path | wc -l) cameras, gpio-sim chip '$CHIP' at $SIM"
check "gpio-sim-chip-found-by-label $CHIP" sh -c "[ -n '$CHIP' ] && [ -f '$STOP_V' ]"

# 1. The cameras themselves, through the real peer tool, at the rate the daemon will ask for.
part cameras
for d in /dev/v4l/by-path/*; do
  n=$(basename $d)
  v4l2-ctl -d $d --set-fmt-video=width=320,height=180,pixelformat=YUYV --set-parm=$FPS \
    --stream-mmap=4 --stream-count=45 >/tmp/v4l.out 2>&1
  f=$(tr '\r' '\n' </tmp/v4l.out | sed -n 's/.* \([0-9.]*\) fps.*/\1/p' | tail -1)
  echo "MEASURE v4l2ctl_fps_$n $f fps"
  if within "$f" 13.5 16.5; then pass "v4l2-ctl-rate-$n $f fps"; else fail "v4l2-ctl-rate-$n got '$f' fps, want $FPS"; fi
done

# measure-reaction times a command fault (--fault CMD) from the moment it starts it (sh -c CMD),
# so those reaction times (CAN down, unplug) include the command's own start-up, which emulation
# makes slow; signals (SIGKILL, SIGSTOP) it sends itself. Measured here with harmless commands of
# the same kind (mean of 5, /proc/uptime resolution 10 ms).
part fault-tools
cost_ms() {
  a=$(cut -d' ' -f1 /proc/uptime); for i in 1 2 3 4 5; do sh -c "$1" >/dev/null 2>&1; done
  awk -v a="$a" -v b="$(cut -d' ' -f1 /proc/uptime)" 'BEGIN{printf "%.0f", (b-a)*1000/5}'
}
echo "MEASURE fault_cmd_start_kill_ms $(cost_ms 'kill -0 $$') ms"
echo "MEASURE fault_cmd_start_ip_ms $(cost_ms 'ip link show vcan0') ms"
echo "MEASURE fault_cmd_start_v4l2ctl_ms $(cost_ms 'v4l2-ctl -d /dev/v4l/by-path/platform-vivid.1-video-index0 -C brightness') ms"

# 2. The daemon, level mode: RUN reached, four cameras at the set rate, CAN stream valid, GPIO levels.
part daemon-level
if start_daemon; then pass "daemon-reaches-run"; else fail "daemon-reaches-run"; fi
grep -E "decision|supervisor|ERROR" $LOG | head -12 | sed 's/^/INFO   /' 
f1=/tmp/m1; f2=/tmp/m2
wget -qO- http://127.0.0.1:9187/metrics > $f1; sleep 6; wget -qO- http://127.0.0.1:9187/metrics > $f2
for c in cam01 cam02 cam03 cam04; do
  a=$(grep "^hrc_camera_frames_total{camera=\"$c\"}" $f1 | awk '{print $2}')
  b=$(grep "^hrc_camera_frames_total{camera=\"$c\"}" $f2 | awk '{print $2}')
  fps=$(awk -v a="$a" -v b="$b" 'BEGIN{printf "%.2f", (b-a)/6}')
  echo "MEASURE daemon_fps_$c $fps fps"
  if within "$fps" 13.5 16.5; then pass "daemon-capture-rate-$c $fps fps"; else fail "daemon-capture-rate-$c $fps fps, want $FPS"; fi
done
sets=$(awk -v a="$(grep '^hrc_frame_sets_total' $f1 | awk '{print $2}')" -v b="$(grep '^hrc_frame_sets_total' $f2 | awk '{print $2}')" 'BEGIN{printf "%.2f", (b-a)/6}')
echo "MEASURE frame_sets_per_s $sets sets/s"
grep '^hrc_camera_future_stamps_total' $f2 | sed 's/^/INFO /'
skew=$(grep '^hrc_frame_set_skew_seconds' $f2 | awk '{print $2*1000}')
echo "MEASURE frame_set_skew_ms $skew ms"
for s in pose2d fusion engine; do echo "MEASURE stage_${s}_ms $(grep "^hrc_stage_seconds{stage=\"$s\"}" $f2 | awk '{print $2*1000}') ms"; done
persons=$(grep '^hrc_persons_tracked' $f2 | awk '{print $2}')
echo "MEASURE persons_tracked $persons persons"
check "daemon-tracks-participant-and-bystander $persons" [ "$persons" = 2 ]
lat=$(grep '^hrc_frame_to_output_seconds' $f2 | awk '{print $2*1000}')
echo "MEASURE frame_to_output_ms $lat ms"
check "frame-to-output-latency-reported $lat ms" within "$lat" 0.01 1000
check "gpio-stop-line-high-in-run" [ "$(cat $STOP_V)" = 1 ]
check "gpio-warn-line-high-in-run" [ "$(cat $WARN_V)" = 1 ]
candump -L -T 3000 vcan0 > /tmp/candump.log 2>/dev/null &
CD=$!; sleep 2.2; kill $CD 2>/dev/null; wait $CD 2>/dev/null
n0=$(grep -c ' vcan0 1A0#' /tmp/candump.log); n1=$(grep -c ' vcan0 1A1#' /tmp/candump.log)
echo "MEASURE candump_frames_1A0_in_2s $n0 frames"
# Sender side of the pair window: the kernel's receive stamps (candump -L) from each 0x1A0 to the
# 0x1A1 copy after it ("max_ms late_over_10ms pairs"); can-monitor stamps in user space, so it
# also sees its own scheduling delays.
pair_gaps() {
  awk '$2=="vcan0"{t=substr($1,2,length($1)-2)+0; id=substr($3,1,3)
    if (id=="1A0") {t0=t} else if (id=="1A1" && t0!="") {g=(t-t0)*1000; n++; if (g>m) m=g; if (g>10) late++; t0=""}}
    END{printf "%.3f %d %d", m, late, n}' "$1"
}
pg=$(pair_gaps /tmp/candump.log)
echo "MEASURE can_pair_gap_max_ms ${pg%% *} ms"
echo "INFO candump pairs: max copy gap ${pg%% *} ms, over the 10 ms window: $(echo $pg | cut -d' ' -f2) of $(echo $pg | cut -d' ' -f3)"
check "candump-sees-both-ids-at-cycle $n0/$n1 in 2.2 s" sh -c "[ $n0 -ge 80 ] && [ $n1 -ge 80 ] && [ $((n0 - n1)) -le 2 ] && [ $((n1 - n0)) -le 2 ]"
# candump alongside, so the kernel's stamps of the very frames can-monitor judges are at hand.
candump -L -T 4000 vcan0 > /tmp/candump-mon.log 2>/dev/null &
CD=$!
$D can-monitor vcan0 --duration-s 3 --json > /tmp/mon.json 2>/dev/null
kill $CD 2>/dev/null; wait $CD 2>/dev/null
echo "INFO can-monitor $(cat /tmp/mon.json)"
pg=$(pair_gaps /tmp/candump-mon.log)
echo "MEASURE can_pair_gap_during_monitor_max_ms ${pg%% *} ms"
echo "INFO candump during can-monitor: max copy gap ${pg%% *} ms, over the 10 ms window: $(echo $pg | cut -d' ' -f2) of $(echo $pg | cut -d' ' -f3)"
acc=$(json_num /tmp/mon.json accepted); gap=$(json_num /tmp/mon.json max_gap_ms)
echo "MEASURE can_max_gap_ms $gap ms"
check "can-monitor-stream-valid $acc pairs" sh -c "[ '$acc' -ge 120 ] && grep -q '\"errors\":{}' /tmp/mon.json && grep -q '\"timeouts\":0' /tmp/mon.json && grep -q '\"last_state\":\"run\"' /tmp/mon.json"

# 3. SIGKILL: the kernel releases the lines (pull-down: STOP); the CAN receiver times out.
part sigkill
# What the kernel frees before it closes the daemon's files (and so releases the line): its memory.
# The incident ring's frames are on transparent huge pages (appliance/pixels.rs): 512 times fewer
# pages to free than on 4 KiB pages.
echo "MEASURE daemon_rss_before_sigkill_kib $(awk '/^VmRSS/{print $2}' /proc/$PID/status) KiB"
echo "MEASURE daemon_anon_huge_before_sigkill_kib $(awk '/^AnonHugePages/{print $2}' /proc/$PID/smaps_rollup) KiB"
echo "MEASURE daemon_anonymous_before_sigkill_kib $(awk '/^Anonymous/{print $2}' /proc/$PID/smaps_rollup) KiB"
grep -m1 "incident records" $LOG | sed "s/^/INFO /"
grep -m1 "kernel frees" $LOG | sed 's/^/INFO /'
# measure-reaction sends the signal itself (kill(2) right after its clock starts): no shell start-up
# in the figure.
timeout 40 $D measure-reaction --ready-timeout-s 15 --signal KILL --pid $PID --gpio-value $STOP_V --can vcan0 --json > /tmp/r.json 2>/dev/null
echo "INFO sigkill $(cat /tmp/r.json)"
g=$(json_num /tmp/r.json gpio_ms); c=$(json_num /tmp/r.json can_ms)
echo "MEASURE reaction_sigkill_gpio_ms $g ms"; echo "MEASURE reaction_sigkill_can_ms $c ms"
check "sigkill-gpio-stop-within-50ms $g" within "$g" 0 50
check "sigkill-can-timeout-within-150ms $c" within "$c" 0 150
reap

# The same with the incident ring holding no frames (41 MiB less to free): how much of that
# reaction is still the kernel freeing the ring's memory. Reported, not checked.
part sigkill-small
sed 's/^frames = true/frames = false/' /tmp/appliance.toml > /tmp/appliance-small.toml
if start_daemon /tmp/appliance-small.toml; then
  echo "MEASURE daemon_rss_small_kib $(awk '/^VmRSS/{print $2}' /proc/$PID/status) KiB"
  echo "MEASURE daemon_anon_huge_small_kib $(awk '/^AnonHugePages/{print $2}' /proc/$PID/smaps_rollup) KiB"
  timeout 40 $D measure-reaction --ready-timeout-s 15 --signal KILL --pid $PID --gpio-value $STOP_V --json > /tmp/r.json 2>/dev/null
  echo "MEASURE reaction_sigkill_gpio_small_ms $(json_num /tmp/r.json gpio_ms) ms"
  reap
fi

# 4. CAN interface down: a write error is an output fault, GPIO drops.
part can-down
start_daemon || fail "daemon-restart-1"
# Timed from the link's going down (its operstate), not from ip's start-up.
timeout 40 $D measure-reaction --ready-timeout-s 15 --fault "ip link set vcan0 down" --fault-seen /sys/class/net/vcan0/operstate=down \
  --gpio-value $STOP_V --json > /tmp/r.json 2>/dev/null
echo "INFO can-down $(cat /tmp/r.json)"
g=$(json_num /tmp/r.json gpio_ms); echo "MEASURE reaction_can_down_gpio_ms $g ms"
check "can-down-gpio-stop-within-60ms $g" within "$g" 0 60
ip link set vcan0 up
sleep 0.3
check "can-down-stays-stopped-after-link-up (output faults latch)" [ "$(cat $STOP_V)" = 0 ]
stop_daemon
check "sigterm-leaves-stop" [ "$(cat $STOP_V)" = 0 ]

# 5. Dynamic (toggle) mode: the square wave at the set rate, and a hung process stops it.
part toggle
sed 's/^mode = "level"/mode = "toggle"\ntoggle_hz = 10.0/' /tmp/safety.toml > /tmp/safety-toggle.toml
sed 's#^safety = .*#safety = "/tmp/safety-toggle.toml"#' /tmp/appliance.toml > /tmp/appliance-toggle.toml
if start_daemon /tmp/appliance-toggle.toml; then pass "daemon-toggle-starts"; else fail "daemon-toggle-starts"; tail -5 $LOG; fi
sleep 1
# Sampled by measure-wave (every ~0.5 ms, in one process): a shell or awk loop forking a reader per
# sample is too slow in the emulated guest to see a 10 Hz wave's edges.
$D measure-wave --gpio-value $STOP_V --seconds 2 --json > /tmp/wave.json 2>/dev/null
echo "INFO toggle wave $(cat /tmp/wave.json)"
hz=$(json_num /tmp/wave.json hz)
echo "MEASURE toggle_wave_hz $hz Hz"
echo "MEASURE toggle_wave_max_gap_ms $(json_num /tmp/wave.json max_gap_ms) ms"
check "toggle-wave-at-10hz $hz Hz" within "$hz" 8.5 11.5
timeout 40 $D measure-reaction --ready-timeout-s 15 --signal STOP --pid $PID --gpio-value $STOP_V --dynamic --hold-ms 250 --can vcan0 --json > /tmp/r.json 2>/dev/null
echo "INFO hang $(cat /tmp/r.json)"
g=$(json_num /tmp/r.json gpio_ms); c=$(json_num /tmp/r.json can_ms)
echo "MEASURE reaction_hang_wave_stops_ms $g ms"; echo "MEASURE reaction_hang_can_ms $c ms"
check "hang-wave-stops-within-100ms $g" within "$g" 0 100
check "hang-can-timeout-within-150ms $c" within "$c" 0 150
kill -9 $PID; kill -CONT $PID 2>/dev/null; wait $PID 2>/dev/null
# A dead process in dynamic mode: the wave stops at once (the kernel's release of the line, when
# it comes, is the last edge), whatever the process's memory makes its teardown cost.
if start_daemon /tmp/appliance-toggle.toml; then
  timeout 40 $D measure-reaction --ready-timeout-s 15 --signal KILL --pid $PID --gpio-value $STOP_V --dynamic --hold-ms 250 --json > /tmp/r.json 2>/dev/null
  echo "INFO sigkill-toggle $(cat /tmp/r.json)"
  g=$(json_num /tmp/r.json gpio_ms); echo "MEASURE reaction_sigkill_toggle_wave_stops_ms $g ms"
  check "sigkill-toggle-wave-stops-within-100ms $g" within "$g" 0 100
  reap
else
  fail "daemon-toggle-restarts"
fi

# 6. A camera unplugged and replugged. vivid's Disconnect control is the unplug: it unregisters
# the node, so the daemon's handle gets ENODEV and new opens fail; vivid re-registers the node
# ("reconnect") when the last handle on it closes: the replug. The suite holds its own handle
# (fd 3, no streaming) so the camera stays unplugged after the daemon has let go, for as long as
# the suite chooses; closing fd 3 is the replug. (Reloading the vivid module instead cannot work
# while the daemon streams the other three cameras: the module is in use.)
part unplug
CAM0=/dev/v4l/by-path/platform-vivid.0-video-index0
start_daemon || fail "daemon-restart-2"
exec 3<"$CAM0"
# Timed from the driver's own word (vivid logs "vivid-000: disconnect" as it cuts the node off;
# the node stays in sysfs), not from v4l2-ctl's start-up.
timeout 40 $D measure-reaction --ready-timeout-s 15 --fault "v4l2-ctl -d $CAM0 -c disconnect=1" --fault-seen "kmsg:vivid-000: disconnect" \
  --gpio-value $STOP_V --can vcan0 --json > /tmp/r.json 2>/dev/null
echo "INFO unplug $(cat /tmp/r.json)"
g=$(json_num /tmp/r.json gpio_ms); c=$(json_num /tmp/r.json can_ms)
echo "MEASURE reaction_camera_unplug_gpio_ms $g ms"; echo "MEASURE reaction_camera_unplug_can_ms $c ms"
check "camera-unplug-gpio-stop-within-400ms $g" within "$g" 0 400
check "camera-unplug-can-stop-within-400ms $c" within "$c" 0 400
# The STOP timed must be the unplug's, not another that came first.
check "camera-unplug-first-stop-says-camera-fault" grep -q '"can_reason":"camera_fault"' /tmp/r.json
check "camera-unplug-can-still-says-camera-fault" sh -c "$D can-monitor vcan0 --duration-s 0.5 --json 2>/dev/null | grep -q '\"last_reason\":\"camera_fault\"'"
# The STOP left an incident record: the last 2 s of frame sets, frames included.
i=0; inc=""; while [ $i -lt 40 ]; do inc=$(ls -d /tmp/incidents/incident-*-camera_fault 2>/dev/null | head -1); [ -n "$inc" ] && break; sleep 0.25; i=$((i+1)); done
isets=$(sed -n 's/.*"sets": \([0-9]*\).*/\1/p' "$inc/manifest.json" 2>/dev/null)
ibytes=$(bytes_of "$inc"/seg-*.hrcs)
echo "MEASURE incident_sets $isets sets"; echo "MEASURE incident_bytes $ibytes bytes"
check "incident-record-after-unplug $inc $isets sets $ibytes bytes" sh -c "[ -n '$inc' ] && [ '${isets:-0}' -ge 20 ] && [ $ibytes -ge $(( ${isets:-0} * 3 * 320 * 180 * 3 )) ]"
check "incident-metric-counts-it" sh -c "[ \"\$(wget -qO- http://127.0.0.1:9187/metrics | grep '^hrc_incidents_written_total' | awk '{print \$2}')\" -ge 1 ]"
# Still unplugged 2 s later: every reopen (each 250 ms) failed, the outputs stay at STOP.
sleep 2
o=$(metric 'hrc_camera_opens_total{camera="cam01"}'); tries=$(grep -c 'platform-vivid.0-video-index0: open: No such device' $LOG)
echo "INFO camera absent 2 s: opens=$o, failed reopens logged=$tries"
check "camera-absent-stays-stopped opens=$o failed-reopens=$tries" sh -c "[ '$o' = 1 ] && [ $tries -ge 2 ] && [ \"\$(cat $STOP_V)\" = 0 ]"
exec 3<&-
check "camera-replug-vivid-reconnects" sh -c "dmesg | grep -q 'reconnect'"
i=0; o=0; while [ $i -lt 40 ]; do o=$(metric 'hrc_camera_opens_total{camera="cam01"}'); [ "$o" = 2 ] && break; sleep 0.25; i=$((i+1)); done
check "camera-replug-reopened opens=$o" [ "$o" = 2 ]
i=0; while [ $i -lt 100 ] && [ "$(cat $STOP_V)" != 1 ]; do sleep 0.1; i=$((i+1)); done
check "camera-replug-back-to-run (auto fault restart)" [ "$(cat $STOP_V)" = 1 ]
stop_daemon

# 7. hrc-guard record on the four vivid cameras (the daemon stopped: a camera streams to one process).
part record
rm -rf /tmp/rec
timeout 30 $D record /tmp/appliance.toml --out /tmp/rec --duration-s 3 --json > /tmp/rec.json 2>>$LOG
echo "INFO record $(cat /tmp/rec.json)"
rsets=$(json_num /tmp/rec.json sets); rbytes=$(bytes_of /tmp/rec/seg-*.hrcs)
echo "MEASURE record_sets_in_3s $rsets sets"
check "record-vivid-3s $rsets sets $rbytes bytes" sh -c "[ '${rsets:-0}' -ge 30 ] && [ $rbytes -ge $(( ${rsets:-0} * 3 * 320 * 180 * 3 )) ] && ! ls /tmp/rec/*.tmp 2>/dev/null"

# 8. The real 2D stage on this kernel and libc: BlazePose on ONNX Runtime (the models and this
# arch's libonnxruntime where the package puts them), two demo frames; tests/vm/run compares the
# joints with the host's. Last, since the emulated CPU takes its time over the models.
part pose2d
rm -rf /tmp/rec /tmp/incidents  # the guest's RAM is its disk
mkdir -p /usr/lib && cp -r /mnt/hrc-lib /usr/lib/hrc-guard && cp -r /mnt/img /tmp/img
a=$(cut -d' ' -f1 /proc/uptime)
HRC_GUARD_CACHE_DIR=/usr/lib/hrc-guard timeout 600 $D detect --images /tmp/img --json > /tmp/detect.json 2>/tmp/detect.err
rc=$?
cp /tmp/detect.json /mnt/detect-guest.json
echo "MEASURE pose2d_detect_2_frames_s $(awk -v a="$a" -v b="$(cut -d' ' -f1 /proc/uptime)" 'BEGIN{printf "%.1f", b-a}') s"
echo "MEASURE pose2d_guest_ms_median $(json_num /tmp/detect.json pose2d_ms_median) ms"
tail -3 /tmp/detect.err | sed 's/^/INFO   detect: /'
check "pose2d-blazepose-runs-in-guest rc=$rc" sh -c "[ $rc = 0 ] && grep -q '\"joints\":\[\[' /tmp/detect.json"

echo "INFO daemon log tail:"; tail -5 $LOG | sed 's/^/INFO   /'
part end
