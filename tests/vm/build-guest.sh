#!/usr/bin/env bash
# Builds (once, cached) the x86_64 test guest: Debian's 6.1 kernel and modules (vivid, vcan, can-raw,
# configfs), gpio-sim compiled out of tree from Debian's linux-source (Debian does not ship it as a
# module), and a busybox initramfs that also carries the peer tools (candump, cansend, v4l2-ctl,
# gpioget) with the glibc libraries they link. Prints the cache folder's files on success.
# Usage: build-guest.sh <cache-dir>
set -euo pipefail
CACHE=$1
HERE="$(cd "$(dirname "$0")" && pwd)"
mkdir -p "$CACHE"
cd "$CACHE"
log() { echo "[build-guest $(date +%T)] $*" >&2; }

# Debian's current bookworm kernel ABI, as the meta package names it (e.g. 6.1.0-58-amd64).
if [ ! -f kver ]; then
  apt-cache depends linux-image-amd64 2>/dev/null | sed -n 's/.*Depends: linux-image-\(6\.1\.[0-9-]*-amd64\)$/\1/p' | head -1 > kver
  [ -s kver ] || { echo "build-guest: cannot find Debian's linux-image-6.1 package (apt-get update?)" >&2; rm -f kver; exit 1; }
fi
KVER=$(cat kver)
if [ ! -f debs.stamp ]; then
  log "downloading kernel $KVER, headers, kbuild and source"
  rm -rf debs && mkdir debs
  PKGV=$(apt-cache show "linux-image-$KVER" | sed -n 's/^Version: //p' | head -1)
  (cd debs && apt-get download -q "linux-image-$KVER" "linux-headers-$KVER" "linux-headers-${KVER%-amd64}-common" \
      "linux-kbuild-6.1=$PKGV" "linux-source-6.1=$PKGV" >/dev/null)
  touch debs.stamp
fi
if [ ! -f kernel.stamp ]; then
  log "extracting kernel, modules and headers"
  rm -rf k hdr && mkdir k hdr
  dpkg -x debs/linux-image-"$KVER"_*.deb k
  for d in debs/linux-headers-*.deb debs/linux-kbuild-*.deb; do dpkg -x "$d" hdr; done
  depmod -b k "$KVER"
  # An uncompressed ELF boots through PVH and skips decompressing under TCG (seconds).
  python3 "$HERE/extract-vmlinux.py" "k/boot/vmlinuz-$KVER" vmlinux
  touch kernel.stamp
fi
if [ ! -f gpiosim.stamp ]; then
  log "building gpio-sim out of tree"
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
  make -s -C "hdr/usr/src/linux-headers-$KVER" M="$CACHE/gpiosim" modules >&2
  rm -rf src
  touch gpiosim.stamp
fi
INIT_SUM=$(cat "$HERE/guest/init" "$HERE/build-guest.sh" | sha256sum | cut -c1-16)
if [ ! -f initrd.cpio.gz ] || [ "$(cat initrd.sum 2>/dev/null)" != "$INIT_SUM" ]; then
  log "building initramfs"
  W=$(mktemp -d "$CACHE/irfs.XXXX")
  mkdir -p "$W"/{bin,dev,proc,sys,tmp,run,etc,lib/modules,mnt,lib64,usr}
  cp /bin/busybox "$W/bin/busybox"
  for a in $(/bin/busybox --list); do [ -e "$W/bin/$a" ] || ln -s busybox "$W/bin/$a"; done
  ln -s bin "$W/sbin"
  : > "$W/etc/modules.list"
  for m in configfs can_raw vcan vivid virtio_pci 9pnet_virtio 9p; do
    modprobe -d k -S "$KVER" --show-depends "$m" | awk '$1=="insmod"{print $2}'
  done | awk '!seen[$0]++' | while read -r ko; do
    b=$(basename "$ko"); cp "$ko" "$W/lib/modules/$b"
    case $b in *.xz) xz -d "$W/lib/modules/$b"; b=${b%.xz};; esac
    echo "$b" >> "$W/etc/modules.list"
  done
  cp gpiosim/gpio-sim-oot.ko "$W/lib/modules/"; strip --strip-debug "$W/lib/modules/gpio-sim-oot.ko"
  echo gpio-sim-oot.ko >> "$W/etc/modules.list"
  # Peer tools and every shared library they (and the daemon, a glibc binary) need.
  for t in candump cansend cangen v4l2-ctl gpioget gpioinfo; do
    p=$(command -v "$t") || { echo "build-guest: host lacks $t (can-utils, v4l-utils, gpiod)" >&2; exit 1; }
    cp "$p" "$W/usr/"; mv "$W/usr/$t" "$W/bin/$t"
    ldd "$p" | awk '/=>/{print $3} /ld-linux/{print $1}' >> "$W/libs.txt"
  done
  for l in libgcc_s.so.1 libm.so.6 libc.so.6 libdl.so.2 libpthread.so.0 librt.so.1; do
    f=$(ldconfig -p | awk -v l="$l" '$1==l && /x86-64/{print $NF; exit}'); [ -n "$f" ] && echo "$f" >> "$W/libs.txt"
  done
  sort -u "$W/libs.txt" | while read -r l; do [ -f "$l" ] && cp -L "$l" "$W/lib/"; done
  rm "$W/libs.txt"
  cp -L /lib64/ld-linux-x86-64.so.2 "$W/lib64/"
  cp "$HERE/guest/init" "$W/init"; chmod +x "$W/init"
  (cd "$W" && find . | cpio -o -H newc --quiet | gzip -1) > initrd.cpio.gz
  rm -rf "$W"
  echo "$INIT_SUM" > initrd.sum
fi
log "guest ready: $CACHE/vmlinux $CACHE/initrd.cpio.gz"
