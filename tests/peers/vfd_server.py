#!/usr/bin/python3
"""vfd_server.py — a variable-frequency drive on the other end of a Modbus link.

A pymodbus 3.0 server (Debian's python3-pymodbus) that behaves like one of
the drives pitmill knows — AutomationDirect GS2, Hitachi WJ200, Toshiba
VF-S11 or Huanyang GT — with each drive's own registers, written here from
the drives' Modbus tables (docs/spindle.md, /work/shared/PEERS.md), not from
pitmill's code. It accepts run / direction / frequency / fault-reset
writes, ramps the output frequency towards the command at --ramp Hz/s,
reports a motor current, and trips when told to.

The test drives the physics through a control file (--control), re-read
on every request, of `key=value` lines:
    fault=N        trip with fault code N (each new N trips once)
    cutting=1|0    a plunge is in progress
    tool=ok|broken|jam   what the bit does while cutting: load the motor,
                   leave it at idle (broken bit), or stall it (jam)
Every command the drive receives is logged with a timestamp (--log).
Serves TCP on --tcp HOST:PORT or RTU on --rtu TTY (e.g. one end of a socat
pty pair; a pty ignores baud and parity, so none is set).
"""
import argparse
import asyncio
import logging
import math
import sys
import time

from pymodbus.datastore import ModbusServerContext, ModbusSlaveContext
from pymodbus.framer.rtu_framer import ModbusRtuFramer
from pymodbus.server import StartAsyncSerialServer, StartAsyncTcpServer

IDLE_A = 0.8            # motor current turning in air, plus a little per Hz
IDLE_A_PER_HZ = 0.004
CUT_RISE_A = 2.5        # a sharp bit plunging into the plate
JAM_RISE_A = 14.0       # a bit stalling in the material
RATED_A = 10.0          # the VF-S11 reports current in 0.01 % of this


class Drive:
    """The motor and the drive's state, independent of any register map."""

    def __init__(self, args):
        self.name = args.map
        self.max_hz = args.max_hz
        self.ramp = args.ramp
        self.run = False
        self.reverse = False
        self.cmd_hz = 0.0
        self.out_hz = 0.0
        self.fault = 0
        self.cutting = False
        self.tool = "ok"
        self.last_injected = None
        self.t = time.monotonic()
        self.samples = 0
        self.log = open(args.log, "a", buffering=1) if args.log else None
        self.control = args.control
        self.control_text = None

    def note(self, text):
        if self.log:
            now = time.time()
            stamp = time.strftime("%Y-%m-%dT%H:%M:%S", time.gmtime(now)) + (".%03dZ" % (now % 1 * 1000))
            self.log.write("%s %s %s\n" % (stamp, self.name, text))

    def read_control(self):
        if not self.control:
            return
        try:
            with open(self.control) as f:
                text = f.read()
        except FileNotFoundError:
            return
        if text == self.control_text:
            return
        self.control_text = text
        for line in text.splitlines():
            key, _, value = line.strip().partition("=")
            if key == "fault" and value != self.last_injected:
                self.last_injected = value
                if int(value):
                    self.fault = int(value)
                    self.note("TRIP fault code %d" % self.fault)
            elif key == "cutting":
                self.cutting = value == "1"
            elif key == "tool":
                self.tool = value

    def update(self):
        """Advances the ramp to now: the output frequency moves towards the
        command (or towards zero when stopped) at the ramp rate; a trip lets
        the motor coast, which this drive models as an instant stop."""
        self.read_control()
        now = time.monotonic()
        dt, self.t = now - self.t, now
        if self.fault:
            self.out_hz = 0.0
            return
        target = self.cmd_hz if self.run else 0.0
        step = self.ramp * dt
        if abs(target - self.out_hz) <= step:
            self.out_hz = target
        else:
            self.out_hz += step if target > self.out_hz else -step

    def current(self):
        if self.out_hz <= 0.0:
            return 0.0
        amps = IDLE_A + IDLE_A_PER_HZ * self.out_hz
        if self.cutting and self.tool == "ok":
            amps += CUT_RISE_A
        elif self.cutting and self.tool == "jam":
            amps += JAM_RISE_A
        # a VFD's reading wobbles by a few hundredths of an amp
        self.samples += 1
        return amps + 0.03 * math.sin(self.samples * 1.7)

    def set_run(self, run, why):
        if run and self.fault:
            self.note("RUN refused: tripped (fault %d) %s" % (self.fault, why))
            return
        if run != self.run:
            self.note(("RUN %s at %.2f Hz" % ("reverse" if self.reverse else "forward", self.cmd_hz))
                      if run else "STOP")
        self.run = run

    def set_frequency(self, hz):
        hz = max(0.0, min(hz, self.max_hz))
        if abs(hz - self.cmd_hz) > 1e-9:
            self.note("FREQUENCY %.2f Hz" % hz)
        self.cmd_hz = hz

    def reset(self):
        self.note("RESET (fault %d cleared)" % self.fault)
        self.fault = 0


class Map:
    """One drive's registers: `values(space)` answers reads, `write` takes
    writes. Spaces are pymodbus's: 'h' holding, 'c' coils, 'i', 'd'."""

    def __init__(self, drive):
        self.d = drive


class GS2(Map):
    """AutomationDirect GS2: P9.26 0x091A frequency ×10, P9.27 0x091B run,
    P9.28 0x091C direction, P9.30 0x091E fault reset; status block
    0x2100..0x210C."""

    def __init__(self, drive):
        super().__init__(drive)
        self.params = {0x091A: 0, 0x091B: 0, 0x091C: 0, 0x091D: 0, 0x091E: 0}
        self.values_at = {"h": self.holding}

    def holding(self):
        d = self.d
        status = (1 if d.out_hz > 0 else 0) | (2 if d.reverse else 0) | (4 if d.fault else 0)
        block = {0x2100: d.fault, 0x2101: status, 0x2102: int(round(d.cmd_hz * 10)),
                 0x2103: int(round(d.out_hz * 10)), 0x2104: int(round(d.current() * 10)),
                 0x2105: 3250, 0x2106: int(round(d.out_hz / d.max_hz * 2300)),
                 0x2107: int(round(d.out_hz * 60)), 0x2108: 0, 0x2109: 0, 0x210A: 0,
                 0x210B: 0, 0x210C: 0}
        block.update(self.params)
        return block

    def writable(self, space, addr):
        return space == "h" and addr in self.params

    def write(self, space, addr, value):
        self.params[addr] = value
        if addr == 0x091A:
            self.d.set_frequency(value / 10.0)
        elif addr == 0x091C:
            self.d.reverse = value == 1
        elif addr == 0x091B:
            self.d.set_run(value == 1, "(0x091B)")
        elif addr == 0x091E and value == 1:
            self.d.reset()


class WJ200(Map):
    """Hitachi WJ200: coil 0 run, coil 1 direction, coil 3 trip reset;
    holding 0x0001 frequency ×100; coils 0x0E.. status (0x17 alarm);
    0x1001 output frequency ×100, 0x1002 current ×100."""

    def __init__(self, drive):
        super().__init__(drive)
        self.command_coils = {0: 0, 1: 0, 2: 0, 3: 0}
        self.frequency = 0
        self.values_at = {"h": self.holding, "c": self.coils}

    def holding(self):
        d = self.d
        return {0x0001: self.frequency, 0x1001: int(round(d.out_hz * 100)),
                0x1002: int(round(d.current() * 100)), 0x1003: 0}

    def coils(self):
        d = self.d
        at_speed = d.run and abs(d.out_hz - d.cmd_hz) < 0.5
        status = {0x0E: d.out_hz > 0, 0x0F: d.reverse, 0x10: not d.fault, 0x11: False,
                  0x12: False, 0x13: at_speed, 0x14: False, 0x15: False, 0x16: False,
                  0x17: bool(d.fault)}
        status.update(self.command_coils)
        return status

    def writable(self, space, addr):
        return (space == "c" and addr in self.command_coils) or (space == "h" and addr == 0x0001)

    def write(self, space, addr, value):
        if space == "h":
            self.frequency = value
            self.d.set_frequency(value / 100.0)
            return
        self.command_coils[addr] = int(bool(value))
        if addr == 0:
            self.d.set_run(bool(value), "(coil 0)")
        elif addr == 1:
            self.d.reverse = bool(value)
        elif addr == 3 and value:
            self.d.reset()
            self.command_coils[3] = 0


class VFS11(Map):
    """Toshiba VF-S11: 0xFA00 command word (0x8000 | 0x4000 link priority,
    0x0400 run, 0x0200 reverse, 0x2000 fault reset), 0xFA01 frequency ×100;
    0xFD00 output ×100, 0xFD01 status (0x0002 tripped), 0xFC90 trip code,
    0xFE03 current in 0.01 % of rated."""

    def __init__(self, drive):
        super().__init__(drive)
        self.command = 0
        self.frequency = 0
        self.values_at = {"h": self.holding}

    def holding(self):
        d = self.d
        status = (0x0002 if d.fault else 0) | (0x0400 if d.out_hz > 0 else 0)
        return {0xFA00: self.command, 0xFA01: self.frequency,
                0xFD00: int(round(d.out_hz * 100)), 0xFD01: status, 0xFC90: d.fault,
                0xFE03: int(round(d.current() / RATED_A * 10000))}

    def writable(self, space, addr):
        return space == "h" and addr in (0xFA00, 0xFA01)

    def write(self, space, addr, value):
        if addr == 0xFA01:
            self.frequency = value
            self.d.set_frequency(value / 100.0)
            return
        self.command = value
        if value & 0xC000 != 0xC000:
            self.d.note("COMMAND 0x%04X ignored: no link priority (0xC000)" % value)
            return
        if value & 0x2000:
            self.d.reset()
        self.d.reverse = bool(value & 0x0200)
        self.d.set_run(bool(value & 0x0400), "(0xFA00 = 0x%04X)" % value)


class HYGT(Map):
    """Huanyang GT: 0x1000 control (1 forward, 2 reverse, 5 stop, 6 decel
    stop, 7 fault reset), 0x2000 frequency in 0.01 % of maximum; monitor
    0x3000 running frequency ×100 .. 0x3004 current ×10; 0x5000 fault."""

    def __init__(self, drive):
        super().__init__(drive)
        self.control = 0
        self.frequency = 0
        self.values_at = {"h": self.holding}

    def holding(self):
        d = self.d
        values = {0x1000: self.control, 0x2000: self.frequency, 0x5000: d.fault,
                  0x3000: int(round(d.out_hz * 100)), 0x3001: int(round(d.cmd_hz * 100)),
                  0x3002: 3100, 0x3003: int(round(d.out_hz / d.max_hz * 2200)),
                  0x3004: int(round(d.current() * 10)), 0x3005: int(round(d.out_hz * 60))}
        return values

    def writable(self, space, addr):
        return space == "h" and addr in (0x1000, 0x2000)

    def write(self, space, addr, value):
        if addr == 0x2000:
            self.frequency = value
            self.d.set_frequency(value / 10000.0 * self.d.max_hz)
            return
        self.control = value
        if value in (1, 2):
            self.d.reverse = value == 2
            self.d.set_run(True, "(0x1000 = %d)" % value)
        elif value in (5, 6):
            self.d.set_run(False, "(0x1000 = %d)" % value)
        elif value == 7:
            self.d.reset()
        else:
            self.d.note("CONTROL %d ignored" % value)


MAPS = {"gs2": GS2, "wj200": WJ200, "vfs11": VFS11, "hy-gt": HYGT}


class Space:
    """A pymodbus data block that answers from the drive map, so every read
    sees the ramp advanced to that moment and every write acts at once.
    Unknown addresses are refused (pymodbus answers IllegalAddress)."""

    def __init__(self, drive_map, space):
        self.m = drive_map
        self.space = space

    def validate(self, address, count=1):
        if count < 1:
            return False
        readable = self.m.values_at.get(self.space)
        return readable is not None and all(a in readable() for a in range(address, address + count))

    def getValues(self, address, count=1):  # pylint: disable=invalid-name
        self.m.d.update()
        values = self.m.values_at[self.space]()
        return [values[a] for a in range(address, address + count)]

    def setValues(self, address, values):  # pylint: disable=invalid-name
        if not isinstance(values, list):
            values = [values]
        for i, value in enumerate(values):
            a = address + i
            if not self.m.writable(self.space, a):
                self.m.d.note("WRITE to read-only %s 0x%04X refused" % (self.space, a))
                continue
            self.m.d.note("WRITE %s 0x%04X = %d" % ({"h": "hr", "c": "coil"}[self.space], a, int(value)))
            self.m.d.update()
            self.m.write(self.space, a, int(value))

    def reset(self):
        pass


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--map", required=True, choices=sorted(MAPS))
    where = parser.add_mutually_exclusive_group(required=True)
    where.add_argument("--tcp", metavar="HOST:PORT")
    where.add_argument("--rtu", metavar="TTY")
    parser.add_argument("--ramp", type=float, default=200.0, help="Hz per second")
    parser.add_argument("--max-hz", type=float, default=400.0)
    parser.add_argument("--log", help="append every command here")
    parser.add_argument("--control", help="the control file (see above)")
    args = parser.parse_args()

    # pymodbus logs every client that hangs up as an error; only real trouble matters
    logging.basicConfig(level=logging.CRITICAL)
    drive = Drive(args)
    drive_map = MAPS[args.map](drive)
    slave = ModbusSlaveContext(di=Space(drive_map, "d"), co=Space(drive_map, "c"),
                               hr=Space(drive_map, "h"), ir=Space(drive_map, "i"), zero_mode=True)
    context = ModbusServerContext(slaves=slave, single=True)
    drive.note("SERVING %s" % (args.tcp or args.rtu))
    if args.tcp:
        host, _, port = args.tcp.rpartition(":")
        coro = StartAsyncTcpServer(context=context, address=(host, int(port)), allow_reuse_address=True)
    else:
        coro = StartAsyncSerialServer(context=context, framer=ModbusRtuFramer, port=args.rtu,
                                      baudrate=38400, parity="N", bytesize=8, stopbits=1, timeout=0.01)
    try:
        asyncio.run(coro)
    except KeyboardInterrupt:
        pass
    return 0


if __name__ == "__main__":
    sys.exit(main())
