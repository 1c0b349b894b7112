#!/usr/bin/env python3
"""Writes the uncompressed ELF kernel hidden in a Debian bzImage (XZ payload), so QEMU can boot it
through PVH without the guest decompressing itself under TCG. Usage: extract-vmlinux.py BZIMAGE OUT"""
import lzma
import sys

blob = open(sys.argv[1], "rb").read()
start = blob.find(b"\xfd7zXZ\x00")
while start >= 0:
    try:
        elf = lzma.LZMADecompressor(format=lzma.FORMAT_XZ).decompress(blob[start:])
    except lzma.LZMAError:
        elf = b""
    if elf.startswith(b"\x7fELF"):
        open(sys.argv[2], "wb").write(elf)
        sys.exit(0)
    start = blob.find(b"\xfd7zXZ\x00", start + 1)
sys.exit("extract-vmlinux: no XZ-compressed ELF in " + sys.argv[1])
