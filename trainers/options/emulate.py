"""``tactile-rl emulate``'s options, built from light modules only; the command is
:mod:`tactile_rl.trainers.emulate`.
"""

from __future__ import annotations

import argparse

from tactile_rl.envs.finger.surface_names import SURFACE_NAMES
from tactile_rl.envs.hardware.link import DEFAULT_UDP_HOST, DEFAULT_UDP_PORT


def add_arguments(parser: argparse.ArgumentParser) -> None:
    names = sorted(SURFACE_NAMES)
    parser.add_argument("--surface", required=True,
                        help=f"surface under the finger: {', '.join(map(str, names))} "
                             f"(hyphens or underscores)")
    parser.add_argument("--serial-link", default=None, metavar="PATH",
                        help="make PATH a symlink to the emulator's pseudo-terminal")
    parser.add_argument("--udp", default=f"{DEFAULT_UDP_HOST}:{DEFAULT_UDP_PORT}",
                        metavar="HOST:PORT", help="where the MEMS datagrams are sent")
    parser.add_argument("--faults", default="", metavar="SPEC",
                        help="fault rates, e.g. drop=0.01,duplicate=0.01,reorder=0.01,"
                             "corrupt=0.01,truncate=0.01,timeout=0.01,garbage=0.01,"
                             "overtemp=0.001,lose_port=500; or one fault at the N-th "
                             "command: overtemp@900, timeout@300, drop@250, sensor_stop@400")
    parser.add_argument("--speed", type=float, default=1.0,
                        help="simulated seconds per wall second (1: real time)")
    parser.add_argument("--scans-per-datagram", type=int, default=5,
                        help="scans in one MEMS datagram (5: 76 datagrams/s)")
    parser.add_argument("--chid-map", default="single-ended", metavar="MAP",
                        help="the ADS1258 CHIDs the datagrams carry per channel: single-ended "
                             "(AIN0..AIN15 = 0x08..0x17, the finger's wiring), FIRST..LAST or a "
                             "comma list (e.g. 0..15 to emulate a receiver-side mismatch)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the finger and faults")
    parser.add_argument("--duration-s", type=float, default=None,
                        help="stop after this many wall seconds (default: until Ctrl-C)")
