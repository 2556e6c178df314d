"""``tactile-rl calibrate``: measure the encoder calibration by driving both motors to their
limits, and write it as JSON for ``FingerHardwareEnv`` (``--calibration FILE``).

Examples:
    tactile-rl calibrate --serial /dev/ttyUSB0 --output calibration.json
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from envs.hardware.calibration import CalibrationSettings, calibrate
from envs.hardware.motion import MotionError, RetryPolicy, SerialMotionController
from envs.hardware.transport import DEFAULT_BAUDRATE, SerialTransport, TransportError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--serial", required=True, metavar="PATH",
                        help="the controllers' serial port (a device, a pty, a pyserial URL)")
    parser.add_argument("--output", required=True, metavar="FILE",
                        help="where to write the calibration (JSON)")
    parser.add_argument("--baudrate", type=int, default=DEFAULT_BAUDRATE, help="line speed")
    parser.add_argument("--settle-s", type=float, default=0.5,
                        help="a limit is reached when the encoders stay still this long")
    parser.add_argument("--timeout-s", type=float, default=60.0,
                        help="give up when a limit is not reached within this long")
    parser.add_argument("--force", action="store_true", help="overwrite --output")


def run(args: argparse.Namespace) -> int:
    output = Path(args.output)
    if output.exists() and not args.force:
        raise FileExistsError(f"{output} exists; pass --force to overwrite it")
    if args.settle_s <= 0 or args.timeout_s <= 0:
        raise ValueError("--settle-s and --timeout-s must be > 0")
    try:
        port = SerialTransport(args.serial, baudrate=args.baudrate)
        controller = SerialMotionController(port, retry=RetryPolicy())
        try:
            calibration = calibrate(controller, CalibrationSettings(settle_s=args.settle_s,
                                                                    timeout_s=args.timeout_s))
        finally:
            controller.close()
    except (TransportError, MotionError, TimeoutError) as error:
        print(f"tactile-rl calibrate: {type(error).__name__}: {error}. The motors were sent DI;"
              f" fix the cause and run the command again.", file=sys.stderr)
        return 1
    calibration.save(output)
    print(f"calibration written to {output}: {calibration}")
    return 0


if __name__ == "__main__":
    parser = argparse.ArgumentParser(prog="tactile-rl calibrate")
    add_arguments(parser)
    sys.exit(run(parser.parse_args()))
