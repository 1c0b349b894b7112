#!/usr/bin/env bash
# Builds (once, cached) the test guest for one architecture: Debian's 6.1 kernel and modules (vivid,
# vcan, can-raw, configfs, 9p over virtio-pci), gpio-sim compiled out of tree from Debian's
# linux-source (Debian does not ship it as a module), and a busybox initramfs that also carries the
# peer tools (candump, cansend, v4l2-ctl, gpioget, gpiodetect) with the glibc libraries they link.
#   x86_64: busybox and the tools come from the host (busybox-static, can-utils, v4l-utils, gpiod).
#   arm64:  everything comes from Debian's :arm64 packages (kernel, headers, busybox-static, can-utils,
#           v4l-utils, gpiod and their libraries), fetched with a private apt state under the cache,
#           so the host's dpkg architectures stay untouched; gpio-sim is cross-compiled
#           (aarch64-linux-gnu-gcc) with the amd64 kbuild host tools.
# Prints where the guest is on success.
# Usage: build-guest.sh <cache-dir> [x86_64|arm64]
set -euo pipefail
CACHE=$1
ARCH=${2:-x86_64}
HERE="$(cd "$(dirname "$0")" && pwd)"
case $ARCH in
  x86_64) DARCH=amd64 MULTI=x86_64-linux-gnu CROSS="" ;;
  arm64) DARCH=arm64 MULTI=aarch64-linux-gnu CROSS=aarch64-linux-gnu- ;;
  *) echo "build-guest: unknown arch '$ARCH' (x86_64 or arm64)" >&2; exit 2 ;;
esac
mkdir -p "$CACHE"
cd "$CACHE"
log() { echo "[build-guest $ARCH $(date +%T)] $*" >&2; }
TOOLS="candump cansend cangen v4l2-ctl gpioget gpioinfo gpiodetect"

# apt for the guest's architecture: the host's for x86_64; for arm64 a private state (lists, cache,
# an empty dpkg status) that knows arm64 and amd64 (the kbuild host tools) only.
APT=()
if [ "$ARCH" = arm64 ]; then
  A="$CACHE/apt"
  APT=(-o APT::Architecture=arm64 -o APT::Architectures::=arm64 -o APT::Architectures::=amd64
       -o Dir::State::Lists="$A/lists" -o Dir::Cache="$A/cache" -o Dir::State::status="$A/status"
       -o APT::Sandbox::User=root)
fi
apt_ready() {
  [ "$ARCH" = arm64 ] && [ ! -f "$CACHE/apt/update.stamp" ] || return 0
  log "apt-get update (private arm64 state in $CACHE/apt)"
  mkdir -p "$A/lists/partial" "$A/cache/archives/partial" && : > "$A/status"
  apt-get "${APT[@]}" update -qq && touch "$A/update.stamp"
}

# Debian's current bookworm kernel ABI, as the meta package names it (e.g. 6.1.0-58-arm64).
if [ ! -f kver ]; then
  apt_ready
  apt-cache "${APT[@]}" depends "linux-image-$DARCH" 2>/dev/null \
    | sed -n "s/.*Depends: linux-image-\(6\.1\.[0-9-]*-$DARCH\)\$/\1/p" | head -1 > kver
  [ -s kver ] || { echo "build-guest: cannot find Debian's linux-image-6.1 package (apt-get update?)" >&2; rm -f kver; exit 1; }
fi
KVER=$(cat kver)
if [ ! -f debs.stamp ]; then
  apt_ready
  log "downloading kernel $KVER, headers, kbuild and source"
  rm -rf debs && mkdir debs
  PKGV=$(apt-cache "${APT[@]}" show "linux-image-$KVER" | sed -n 's/^Version: //p' | head -1)
  KBUILD="linux-kbuild-6.1:amd64=$PKGV"
  [ "$ARCH" = arm64 ] || KBUILD="linux-kbuild-6.1=$PKGV"
  (cd debs && apt-get "${APT[@]}" download -q "linux-image-$KVER" "linux-headers-$KVER" \
      "linux-headers-${KVER%-"$DARCH"}-common" "$KBUILD" "linux-source-6.1=$PKGV" >/dev/null)
  if [ "$ARCH" = arm64 ]; then
    # The guest's userland: busybox and the peer tools with every package they depend on.
    USER_PKGS=$(apt-cache "${APT[@]}" depends --recurse --no-recommends --no-suggests --no-conflicts \
        --no-breaks --no-replaces --no-enhances busybox-static:arm64 can-utils:arm64 v4l-utils:arm64 gpiod:arm64 \
      | grep -E '^[a-z0-9]' | grep ':arm64$\|^[^:]*$' | sort -u)
    mkdir debs/user
    # shellcheck disable=SC2086
    (cd debs/user && apt-get "${APT[@]}" download -q $USER_PKGS >/dev/null)
  fi
  touch debs.stamp
fi
if [ ! -f kernel.stamp ]; then
  log "extracting kernel, modules and headers"
  rm -rf k hdr && mkdir k hdr
  dpkg -x debs/linux-image-"$KVER"_*.deb k
  for d in debs/linux-headers-*.deb debs/linux-kbuild-*.deb; do dpkg -x "$d" hdr; done
  depmod -b k "$KVER"
  if [ "$ARCH" = x86_64 ]; then
    # An uncompressed ELF boots through PVH and skips decompressing under TCG (seconds).
    python3 "$HERE/extract-vmlinux.py" "k/boot/vmlinuz-$KVER" vmlinux
  else
    # Debian's arm64 vmlinuz is already an uncompressed Image, which -M virt boots directly.
    cp "k/boot/vmlinuz-$KVER" Image
  fi
  if [ "$ARCH" = arm64 ]; then
    rm -rf user && mkdir user
    for d in debs/user/*.deb; do dpkg -x "$d" user; done
  fi
  touch kernel.stamp
fi
if [ ! -f gpiosim.stamp ]; then
  log "building gpio-sim out of tree${CROSS:+ (cross: ${CROSS}gcc)}"
  rm -rf src gpiosim && mkdir src gpiosim
  dpkg -x debs/linux-source-6.1_*.deb src
  tar -xJf src/usr/src/linux-source-6.1.tar.xz -C src linux-source-6.1/drivers/gpio/gpio-sim.c \
      linux-source-6.1/drivers/gpio/gpiolib.h linux-source-6.1/kernel/irq/irq_sim.c
  sed -i "s#include /usr/src/#include $CACHE/hdr/usr/src/#" "hdr/usr/src/linux-headers-$KVER/Makefile"
  cp src/linux-source-6.1/drivers/gpio/gpio-sim.c src/linux-source-6.1/drivers/gpio/gpiolib.h \
     src/linux-source-6.1/kernel/irq/irq_sim.c gpiosim/
  # irq_sim is built into the module; irq_to_desc is not exported to modules in 6.1.
  sed -i 's/handle_simple_irq(irq_to_desc(irqnum));/generic_handle_irq(irqnum);/' gpiosim/irq_sim.c
  printf 'obj-m := gpio-sim-oot.o\ngpio-sim-oot-y := gpio-sim.o irq_sim.o\n' > gpiosim/Makefile
  KMAKE=()
  [ -z "$CROSS" ] || KMAKE=(ARCH="$ARCH" CROSS_COMPILE="$CROSS")
  make -s -C "hdr/usr/src/linux-headers-$KVER" M="$CACHE/gpiosim" "${KMAKE[@]}" modules >&2
  rm -rf src
  touch gpiosim.stamp
fi
INIT_SUM=$(cat "$HERE/guest/init" "$HERE/build-guest.sh" "$HERE/elf-needs" | sha256sum | cut -c1-16)
if [ ! -f initrd.cpio.gz ] || [ "$(cat initrd.sum 2>/dev/null)" != "$INIT_SUM" ]; then
  log "building initramfs"
  if [ "$ARCH" = x86_64 ]; then
    SYSROOT="" BUSYBOX=/bin/busybox
  else
    SYSROOT="$CACHE/user" BUSYBOX="$CACHE/user/bin/busybox"
  fi
  LIBDIRS="$SYSROOT/lib/$MULTI:$SYSROOT/usr/lib/$MULTI"
  W=$(mktemp -d "$CACHE/irfs.XXXX")
  mkdir -p "$W"/{bin,dev,proc,sys,tmp,run,etc,lib/modules,mnt,usr}
  # The applet links are made by init (busybox --install), so no host binary of the guest's arch runs.
  cp "$BUSYBOX" "$W/bin/busybox"
  ln -s busybox "$W/bin/sh"
  ln -s bin "$W/sbin"
  : > "$W/etc/modules.list"
  for m in configfs can_raw vcan vivid virtio_pci 9pnet_virtio 9p; do
    modprobe -d k -S "$KVER" --show-depends "$m" | awk '$1=="insmod"{print $2}'
  done | awk '!seen[$0]++' | while read -r ko; do
    b=$(basename "$ko"); cp "$ko" "$W/lib/modules/$b"
    case $b in *.xz) xz -d "$W/lib/modules/$b"; b=${b%.xz};; esac
    echo "$b" >> "$W/etc/modules.list"
  done
  cp gpiosim/gpio-sim-oot.ko "$W/lib/modules/"; "${CROSS}strip" --strip-debug "$W/lib/modules/gpio-sim-oot.ko"
  echo gpio-sim-oot.ko >> "$W/etc/modules.list"
  # Peer tools and every shared library they (and the daemon, a glibc binary) need.
  bins=()
  for t in $TOOLS; do
    if [ "$ARCH" = x86_64 ]; then
      p=$(command -v "$t") || { echo "build-guest: host lacks $t (can-utils, v4l-utils, gpiod)" >&2; exit 1; }
    else
      p="$SYSROOT/usr/bin/$t"; [ -x "$p" ] || { echo "build-guest: $p missing from the arm64 packages" >&2; exit 1; }
    fi
    cp "$p" "$W/bin/$t"; bins+=("$p")
  done
  for l in libgcc_s.so.1 libm.so.6 libc.so.6 libdl.so.2 libpthread.so.0 librt.so.1; do
    for d in ${LIBDIRS//:/ }; do [ -e "$d/$l" ] && { echo "$d/$l"; break; }; done
  done > "$W/libs.txt"
  "$HERE/elf-needs" "$LIBDIRS" "${bins[@]}" >> "$W/libs.txt"
  sort -u "$W/libs.txt" | while read -r l; do cp -L "$l" "$W/lib/"; done
  rm "$W/libs.txt"
  # The dynamic loader at the path the binaries ask for (/lib64/ld-linux-x86-64.so.2, /lib/ld-linux-aarch64.so.1).
  interp=$(readelf -l "${bins[0]}" | sed -n 's/.*Requesting program interpreter: \(.*\)]$/\1/p')
  if [ ! -e "$W$interp" ]; then mkdir -p "$W$(dirname "$interp")"; cp "$W/lib/$(basename "$interp")" "$W$interp"; fi
  cp "$HERE/guest/init" "$W/init"; chmod +x "$W/init"
  (cd "$W" && find . | cpio -o -H newc --quiet | gzip -1) > initrd.cpio.gz
  rm -rf "$W"
  echo "$INIT_SUM" > initrd.sum
fi
if [ "$ARCH" = x86_64 ]; then K=vmlinux; else K=Image; fi
log "guest ready: $CACHE/$K $CACHE/initrd.cpio.gz"
