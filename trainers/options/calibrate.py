"""``tactile-rl calibrate``'s options, built from light modules only; the command is
:mod:`tactile_rl.trainers.calibrate`.
"""

from __future__ import annotations

import argparse

from tactile_rl.envs.hardware.link import (
    DEFAULT_BAUDRATE,
    DEFAULT_UDP_HOST,
    DEFAULT_UDP_PORT,
    parse_chid_map,
    parse_host_port,
)
from tactile_rl.trainers.options.values import (
    integer_at_least,
    non_negative_number,
    positive_number,
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--serial", required=True, metavar="PATH",
                        help="the controllers' serial port (a device, a pty, a pyserial URL)")
    parser.add_argument("--output", required=True, metavar="FILE",
                        help="where to write the calibration (JSON)")
    parser.add_argument("--baudrate", type=integer_at_least(1), default=DEFAULT_BAUDRATE,
                        help="line speed")
    parser.add_argument("--settle-s", type=positive_number, default=0.5,
                        help="a limit is reached when the encoders stay still this long")
    parser.add_argument("--timeout-s", type=positive_number, default=60.0,
                        help="give up when a limit is not reached within this long")
    parser.add_argument("--force", action="store_true", help="overwrite --output")
    parser.add_argument("--udp", default=f"{DEFAULT_UDP_HOST}:{DEFAULT_UDP_PORT}",
                        metavar="HOST:PORT", help="where the MEMS datagrams arrive (checked "
                                                  "after the calibration)")
    parser.add_argument("--chid-map", default="single-ended", metavar="MAP",
                        help="the ADS1258 CHID of each MEMS channel: single-ended (AIN0..AIN15 "
                             "= 0x08..0x17, the finger's wiring), differential, FIRST..LAST or "
                             "a comma list")
    parser.add_argument("--mems-check-s", type=non_negative_number, default=1.0,
                        help="listen to the MEMS stream this long after calibrating (0: skip)")


def check_arguments(args: argparse.Namespace) -> None:
    """``--udp`` and ``--chid-map`` read as the command reads them (before any port opens)."""
    parse_host_port(args.udp)
    parse_chid_map(args.chid_map)
