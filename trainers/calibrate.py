"""``tactile-rl calibrate``: measure the encoder calibration by driving both motors to their
limits, and write it as JSON for ``FingerHardwareEnv`` (``--calibration FILE``); then listen to
the MEMS stream for ``--mems-check-s`` seconds, so the first run of it checks both links
(the bring-up checklist in docs/hardware.md says what it prints when something is wrong).

Examples:
    tactile-rl calibrate --serial /dev/ttyUSB0 --output calibration.json
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from tactile_rl.envs.hardware.calibration import (
    CalibrationError,
    CalibrationSettings,
    calibrate_encoders,
)
from tactile_rl.envs.hardware.link import RetryPolicy, parse_chid_map, parse_host_port
from tactile_rl.envs.hardware.mems_udp import MemsUdpReceiver, MemsWindowError
from tactile_rl.envs.hardware.motion import SerialMotionController
from tactile_rl.envs.hardware.transport import SerialTransport, TransportError, UdpTransport
from tactile_rl.trainers.options.calibrate import add_arguments
from tactile_rl.trainers.options.output_folder import check_output_file


def run(args: argparse.Namespace) -> int:
    output = check_output_file(Path(args.output), "--output")
    if output.exists() and not args.force:
        raise FileExistsError(f"{output} exists; pass --force to overwrite it")
    host, udp_port = parse_host_port(args.udp)
    chids = parse_chid_map(args.chid_map)
    try:
        port = SerialTransport(args.serial, baudrate=args.baudrate)
    except TransportError as error:
        print(f"tactile-rl calibrate: {error}. Nothing was sent to the motors; check --serial "
              f"(is the adapter plugged in, or the emulator running?)", file=sys.stderr)
        return 1
    controller = SerialMotionController(port, retry=RetryPolicy())
    try:
        encoder_calibration = calibrate_encoders(
            controller, CalibrationSettings(settle_s=args.settle_s, timeout_s=args.timeout_s))
    except CalibrationError as error:
        print(f"tactile-rl calibrate: {error} Fix the cause and run the command again.",
              file=sys.stderr)
        return 1
    finally:
        controller.close()
    encoder_calibration.save(output)
    print(f"calibration written to {output}: {encoder_calibration}")
    if args.mems_check_s == 0:
        return 0
    try:
        receiver = MemsUdpReceiver(UdpTransport(host, udp_port), chids=chids)
    except TransportError as error:
        print(f"tactile-rl calibrate: MEMS stream check: {error}", file=sys.stderr)
        return 1
    try:
        print(f"MEMS stream: {receiver.check(args.mems_check_s)}")
    except MemsWindowError as error:
        print(f"tactile-rl calibrate: MEMS stream check failed: {error}", file=sys.stderr)
        return 1
    finally:
        receiver.close()
    return 0


if __name__ == "__main__":
    parser = argparse.ArgumentParser(prog="tactile-rl calibrate")
    add_arguments(parser)
    sys.exit(run(parser.parse_args()))
