"""`trex cpg`: run a two-neuron Matsuoka oscillator and report its rhythm.

The tool for tuning oscillator ranges: T_r and T_a are the paper's rates (1/s), as in
(1/T_r) dx/dt + x = …; it oscillates when 1 + T_a/T_r < a < 1 + b.
"""

from __future__ import annotations

import argparse
import json
import math


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("cpg", help="run a two-neuron oscillator; print frequency and amplitude")
    p.add_argument("--tr", type=float, default=5.0, help="T_r, rate of x (1/s)")
    p.add_argument("--ta", type=float, default=2.5, help="T_a, rate of the fatigue z (1/s)")
    p.add_argument("--a", type=float, default=2.0, help="mutual inhibition weight")
    p.add_argument("--b", type=float, default=2.5, help="fatigue gain")
    p.add_argument("--u", type=float, default=1.0, help="tonic input")
    p.add_argument("--seconds", type=float, default=20.0, help="simulated time, [1, 3600] s")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--plot", metavar="FILE.png", help="draw the trace y1 − y2")
    p.set_defaults(run=run)


def _check(args: argparse.Namespace) -> None:
    from controller.errors import ConfigError

    for name, lo, hi in (("tr", 0.0, 1e4), ("ta", 0.0, 1e4), ("a", 0.0, 1e3), ("b", 0.0, 1e3),
                         ("u", -1e3, 1e3)):
        v = getattr(args, name)
        if not (math.isfinite(v) and lo < v <= hi):
            raise ConfigError(f"--{name} must be in ({lo:g}, {hi:g}], got {v}")
    if not (math.isfinite(args.seconds) and 1.0 <= args.seconds <= 3600.0):
        raise ConfigError(f"--seconds must be in [1, 3600] (a rhythm needs a few cycles), "
                          f"got {args.seconds}")


def run(args: argparse.Namespace) -> int:
    from controller.brain import CONTROL_DT
    from controller.oscillation import pair_trace, rhythm

    _check(args)
    if args.plot is not None:
        from controller.atomic import check_writable

        check_writable(args.plot, "--plot", (".png",))
    trace = pair_trace(args.tr, args.ta, args.a, args.b, args.u, args.seconds, CONTROL_DT)
    r = rhythm(trace, CONTROL_DT)
    oscillates = 1 + args.ta / args.tr < args.a < 1 + args.b
    if args.plot:
        _plot(trace, CONTROL_DT, args)
    if args.json:
        print(json.dumps({"frequency_hz": r.frequency_hz, "amplitude": r.amplitude,
                          "condition_met": oscillates, "seconds": args.seconds}))
    else:
        print(f"frequency {r.frequency_hz:.4f} Hz, amplitude (peak-to-peak y1-y2) "
              f"{r.amplitude:.4f}; condition 1 + Ta/Tr < a < 1 + b "
              f"{'met' if oscillates else 'NOT met'}")
    return 0


def _plot(trace, dt: float, args: argparse.Namespace) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from controller.atomic import atomic_path

    t = np.arange(trace.size) * dt
    fig, ax = plt.subplots(figsize=(8, 3))
    ax.plot(t, trace, lw=1)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("y1 − y2")
    ax.set_title(f"Tr={args.tr} Ta={args.ta} a={args.a} b={args.b} u={args.u}")
    fig.tight_layout()
    with atomic_path(args.plot, suffix=".png") as tmp:
        fig.savefig(tmp)
    plt.close(fig)
