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
from tactile_rl.envs.finger.surface_names import surface_name
from tactile_rl.envs.hardware.emulator import EmulatorConfig, FingerEmulator
from tactile_rl.envs.hardware.faults import FaultSpec
from tactile_rl.envs.hardware.link import describe_chids, parse_chid_map, parse_host_port
from tactile_rl.trainers.options.emulate import add_arguments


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
