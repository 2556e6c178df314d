"""``tactile-rl emulate``: serve the simulated finger over the real finger's wire protocols.

It prints the pseudo-terminal's path (and makes ``--serial-link`` point to it), streams the
MEMS datagrams to ``--udp HOST:PORT`` and runs until Ctrl-C, SIGTERM (or ``--duration-s``); at
the end it prints the faults it injected.

Examples:
    tactile-rl emulate --surface grating320 --serial-link /tmp/finger --udp 127.0.0.1:5005 \\
        --faults drop=0.01,timeout=0.005
"""

from __future__ import annotations

import argparse
import json
import signal
import sys

from tactile_rl.envs.finger.simulation import FingerConfig
from tactile_rl.envs.finger.surfaces import SURFACES
from tactile_rl.envs.finger_world import surface_name
from tactile_rl.envs.hardware.emulator import EmulatorConfig, FingerEmulator
from tactile_rl.envs.hardware.faults import FaultSpec
from tactile_rl.envs.hardware.mems_udp import describe_chids, parse_chid_map
from tactile_rl.envs.hardware.transport import DEFAULT_UDP_HOST, DEFAULT_UDP_PORT, parse_host_port


def add_arguments(parser: argparse.ArgumentParser) -> None:
    names = sorted(SURFACES) if isinstance(SURFACES, dict) else list(SURFACES)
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


def _stop_on_sigterm(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def run(args: argparse.Namespace) -> int:
    target = parse_host_port(args.udp)
    faults = FaultSpec.parse(args.faults)
    chids = parse_chid_map(args.chid_map)
    config = EmulatorConfig(finger=FingerConfig(surface=surface_name(args.surface)),
                            seed=args.seed,
                            speed=args.speed, udp_target=target, faults=faults,
                            scans_per_datagram=args.scans_per_datagram, chids=chids)
    emulator = FingerEmulator(config, serial_link=args.serial_link)
    link = f" (link {args.serial_link})" if args.serial_link else ""
    print(f"emulated finger on {emulator.serial_path}{link}, MEMS to {target[0]}:{target[1]} "
          f"(CHIDs {describe_chids(chids)}), {args.speed}x real time", flush=True)
    signal.signal(signal.SIGTERM, _stop_on_sigterm)  # `kill` ends it as Ctrl-C does
    try:
        emulator.serve(args.duration_s)
    except KeyboardInterrupt:
        pass
    finally:
        emulator.stop()
    print("injected faults: " + json.dumps(emulator.injected.counts), flush=True)
    return 0


if __name__ == "__main__":
    parser = argparse.ArgumentParser(prog="tactile-rl emulate")
    add_arguments(parser)
    sys.exit(run(parser.parse_args()))
