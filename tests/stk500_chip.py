"""An STK500v1 ISP programmer with an AVR chip behind it, on a pty: real avrdude can flash it.

Only for tests of `make flash`: the programmer's protocol (avrdude's `-c stk500v1`, the
same as an Arduino as ISP) and the chip's ISP instructions are answered as the real ones
do, and the chip's flash, fuses and signature are kept in memory for the test to read.
"""

from __future__ import annotations

import os
import threading
import tty

INSYNC, OK, EOP, NOSYNC = 0x14, 0x10, 0x20, 0x15
GET_SYNC, SET_PARAM, GET_PARAM, SET_DEVICE, SET_DEVICE_EXT = 0x30, 0x40, 0x41, 0x42, 0x45
ENTER, LEAVE, LOAD_ADDRESS, UNIVERSAL = 0x50, 0x51, 0x55, 0x56
PROG_PAGE, READ_PAGE, READ_SIGN = 0x64, 0x74, 0x75
SET_DEVICE_LEN = 20
PARAM_VALUE = 0x02  # any parameter avrdude asks for (versions, vtarget, ...)
CHIPS = {  # part -> (signature, flash bytes, fuse bits that do not exist: read as 1)
    "m128": (bytes((0x1E, 0x97, 0x02)), 128 * 1024, {"efuse": 0xFC}),
    "m8": (bytes((0x1E, 0x93, 0x07)), 8 * 1024, {}),
}
# ISP instruction (first two bytes) -> fuse name, for reads and writes
FUSE_READ = {(0x50, 0x00): "lfuse", (0x58, 0x08): "hfuse", (0x50, 0x08): "efuse"}
FUSE_WRITE = {(0xAC, 0xA0): "lfuse", (0xAC, 0xA8): "hfuse", (0xAC, 0xA4): "efuse"}


class Stk500Chip:
    """`with Stk500Chip("m128") as port:` avrdude -c stk500v1 -P port talks to it."""

    def __init__(self, part: str):
        self.signature, size, self.unused = CHIPS[part]
        self.flash = bytearray(b"\xff" * size)
        self.fuses = {"lfuse": 0xE1, "hfuse": 0x99, "efuse": 0xFD}  # factory values
        self.erased = 0
        self.address = 0  # word address for flash
        self._stop = threading.Event()

    def __enter__(self) -> str:
        self.master, slave = os.openpty()
        tty.setraw(self.master)
        self.path = os.ttyname(slave)
        self._slave = slave  # held open: avrdude's close must not hang the pty up
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()
        return self.path

    def __exit__(self, *exc) -> None:
        self._stop.set()
        os.close(self._slave)
        os.close(self.master)

    def _read(self, n: int) -> bytes:
        out = b""
        while len(out) < n:
            chunk = os.read(self.master, n - len(out))
            if not chunk:
                raise OSError("pty closed")
            out += chunk
        return out

    def _reply(self, payload: bytes = b"") -> None:
        if self._read(1)[0] != EOP:
            os.write(self.master, bytes((NOSYNC,)))
            return
        os.write(self.master, bytes((INSYNC,)) + payload + bytes((OK,)))

    def _serve(self) -> None:
        try:
            while not self._stop.is_set():
                self._command(self._read(1)[0])
        except OSError:
            return

    def _command(self, cmd: int) -> None:
        if cmd in (GET_SYNC, ENTER, LEAVE):
            self._reply()
        elif cmd == GET_PARAM:
            self._read(1)
            self._reply(bytes((PARAM_VALUE,)))
        elif cmd == SET_PARAM:
            self._read(2)
            self._reply()
        elif cmd == SET_DEVICE:
            self._read(SET_DEVICE_LEN)
            self._reply()
        elif cmd == SET_DEVICE_EXT:
            count = self._read(1)[0]
            self._read(count - 1)  # the parameters; the EOP is read by _reply
            self._reply()
        elif cmd == LOAD_ADDRESS:
            lo, hi = self._read(2)
            self.address = lo | hi << 8
            self._reply()
        elif cmd == UNIVERSAL:
            self._reply(bytes((self._isp(self._read(4)),)))
        elif cmd == PROG_PAGE:
            self._prog_page()
        elif cmd == READ_PAGE:
            hi, lo, mem = self._read(3)
            n = hi << 8 | lo
            start = 2 * self.address if mem == ord("F") else 0
            data = bytes(self.flash[start : start + n]) if mem == ord("F") else b"\xff" * n
            self._reply(data)
        elif cmd == READ_SIGN:
            self._reply(self.signature)
        # anything else: not answered, avrdude times out and says so

    def _prog_page(self) -> None:
        hi, lo, mem = self._read(3)
        data = self._read(hi << 8 | lo)
        if mem == ord("F"):
            start = 2 * self.address
            self.flash[start : start + len(data)] = data
        self._reply()

    def _isp(self, ins: bytes) -> int:
        """One 4-byte ISP instruction; the byte the chip shifts out last."""
        a, b, c, d = ins
        if a == 0xAC and b == 0x80:  # chip erase (EEPROM kept: EESAVE)
            self.flash[:] = b"\xff" * len(self.flash)
            self.erased += 1
            return 0
        if a == 0x30:
            return self.signature[c & 0x03] if (c & 0x03) < 3 else 0
        if (a, b) in FUSE_READ:
            return self.fuses[FUSE_READ[(a, b)]]
        if (a, b) in FUSE_WRITE:
            name = FUSE_WRITE[(a, b)]
            self.fuses[name] = d | self.unused.get(name, 0)
            return d
        if a in (0x20, 0x28):  # read flash byte (low, high) at word address b:c
            return self.flash[2 * (b << 8 | c) + (a == 0x28)]
        return 0  # poll ready (0xF0), load extended address (0x4D), lock bits: ready / none
