"""`trex emulate`: serve virtual Dynamixel servos on a pseudo-terminal until interrupted.

The first line printed is the pty path (pass it to `trex deploy --port` or any
dynamixel-sdk program).
"""

from __future__ import annotations

import argparse
import contextlib
import gc
import signal
import sys
import threading


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("emulate", help="virtual Dynamixel servos on a pseudo-terminal")
    p.add_argument("--servos", type=int, help="how many servos (IDs 1..N unless --ids)")
    p.add_argument("--ids", help="servo IDs, e.g. 1,2,3")
    p.add_argument("--servo-model", choices=("xl430", "xm430"), default="xl430")
    p.add_argument("--model", help="one servo per actuated joint of this model (tail, biped, rig)")
    p.add_argument("--write-calibration", metavar="FILE",
                   help="with --model: write a calibration file that matches the servos")
    p.add_argument("--plant", choices=("servo", "twin"), default="servo",
                   help="what moves the shafts: the servo model, or the MuJoCo rig twin")
    p.add_argument("--faults", default="", help="fault spec, e.g. drop:0.05@2,overload=100@3")
    p.add_argument("--fault-seed", type=int, default=0)
    p.add_argument("--baud", type=int, default=1_000_000, help="the servos' configured baud")
    p.add_argument("--wire-accurate", action="store_true",
                   help="delay replies by the byte time at --baud plus Return Delay Time")
    p.add_argument("--seconds", type=float, help="stop after this long (default: until Ctrl-C)")
    p.set_defaults(run=run)


def build_chain(args: argparse.Namespace):
    """(chain, calibration or None) for the arguments; shared with deploy and parity."""
    from controller.errors import ConfigError
    from hw.control_table import BAUD_RATES, MODELS
    from hw.virtual.chain import VirtualChain
    from hw.virtual.faults import FaultInjector, parse_faults
    from hw.virtual.servo import parse_ids

    faults = FaultInjector(parse_faults(args.faults), seed=args.fault_seed)
    baud_value = {v: k for k, v in BAUD_RATES.items()}.get(args.baud)
    if baud_value is None:
        raise ConfigError(f"--baud {args.baud} is not an X-series rate; choose from "
                          f"{', '.join(str(b) for b in BAUD_RATES.values())}")
    servo_model = MODELS[args.servo_model]
    calib = None
    if args.model:
        from calibration.record import calibration_for_model

        calib = calibration_for_model(args.model, servo_model.name)
        models = {j.servo_id: MODELS[j.servo_model] for j in calib.joints}
        start = {j.servo_id: j.zero_ticks + 0.0 for j in calib.joints}
    else:
        if args.write_calibration:
            raise ConfigError("--write-calibration needs --model (the joints to calibrate)")
        if args.ids:
            ids = parse_ids(args.ids)
        elif args.servos is not None:
            if not 1 <= args.servos <= 252:
                raise ConfigError(f"--servos must be between 1 and 252, got {args.servos}")
            ids = list(range(1, args.servos + 1))
        else:
            raise ConfigError("say which servos: --servos N, --ids 1,2,… or --model NAME")
        models = {i: servo_model for i in ids}
        start = None
    chain = VirtualChain(models, faults=faults, start_ticks=start)
    for s in chain.servos:
        s.set("baud_rate", baud_value)
    return chain, calib


def run(args: argparse.Namespace) -> int:
    from hw.virtual.bus import VirtualBus

    chain, calib = build_chain(args)
    if args.plant == "twin":
        from calibration.twin_plant import attach_twin
        from controller.errors import ConfigError
        from sim.variants import build_variant

        if calib is None:
            raise ConfigError("--plant twin needs --model rig (the twin to run)")
        twin = attach_twin(chain, calib, build_variant(args.model))
    else:
        twin = None
    if calib is not None and args.write_calibration:
        calib.save(args.write_calibration)
    bus = VirtualBus(chain, wire_accurate=args.wire_accurate)
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    link = _BodyStream(chain, twin) if twin is not None else None
    # The servos answer within microseconds; a full garbage collection would stall a
    # reply past the host's timeout. Replies free themselves by reference counting.
    gc.collect()
    gc.disable()
    with bus:
        print(bus.path, flush=True)
        if link is not None:
            print(f"body: {link.path}", flush=True)  # for trex deploy --body twin:PATH
        ids = ", ".join(str(s.dxl_id) for s in chain.servos)
        print(f"trex emulate: {len(chain.servos)} virtual {chain.servos[0].model.name} servos "
              f"(IDs {ids}) on {bus.path}; Ctrl-C stops", file=sys.stderr, flush=True)
        with contextlib.suppress(KeyboardInterrupt):
            stop.wait(args.seconds)
    if link is not None:
        link.stop()
    print(f"trex emulate: served {bus.packets} packets", file=sys.stderr)
    return 0


class _BodyStream:
    """Streams the twin's body state at 60 Hz on a second pty (hw/body_link.py)."""

    def __init__(self, chain, twin):
        import os
        import tty

        self.chain, self.twin = chain, twin
        self.master, slave = os.openpty()
        tty.setraw(slave)
        os.set_blocking(self.master, False)
        self._slave = slave
        self.path = os.ttyname(slave)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        import os

        from hw.body_link import encode_body

        while not self._stop.wait(1 / 60):
            with self.chain.lock:
                self.chain.plant.advance(self.chain.clock())
                line = encode_body(self.twin.body_state())
            with contextlib.suppress(OSError):  # nobody reading (buffer full): drop it
                os.write(self.master, line)

    def stop(self) -> None:
        import os

        self._stop.set()
        self._thread.join(timeout=1.0)
        for fd in (self.master, self._slave):
            with contextlib.suppress(OSError):
                os.close(fd)
