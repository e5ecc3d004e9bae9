"""`trex cpg`: run a two-neuron Matsuoka oscillator and report its rhythm (trex.cpg)."""

from __future__ import annotations

import argparse
import json

FLAGS = {"tr": "--tr", "ta": "--ta", "a": "--a", "b": "--b", "u": "--u",
         "seconds": "--seconds", "plot": "--plot"}


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("cpg", help="run a two-neuron oscillator; print frequency and amplitude")
    p.add_argument("--tr", type=float, default=5.0, help="T_r, rate of x (1/s), (0, 1e4]")
    p.add_argument("--ta", type=float, default=2.5,
                   help="T_a, rate of the fatigue z (1/s), (0, 1e4]")
    p.add_argument("--a", type=float, default=2.0, help="mutual inhibition weight, (0, 1000]")
    p.add_argument("--b", type=float, default=2.5, help="fatigue gain, (0, 1000]")
    p.add_argument("--u", type=float, default=1.0, help="tonic input, (-1000, 1000]")
    p.add_argument("--seconds", type=float, default=20.0, help="simulated time, [1, 3600] s")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--plot", metavar="FILE.png", help="draw the trace y1 − y2")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from trex.oscillator import cpg

    r = cpg(args.tr, args.ta, args.a, args.b, args.u, args.seconds, args.plot)
    if args.json:
        print(json.dumps(r.to_dict()))
    else:
        print(f"frequency {r.frequency_hz:.4f} Hz, amplitude (peak-to-peak y1-y2) "
              f"{r.amplitude:.4f}; condition 1 + Ta/Tr < a < 1 + b "
              f"{'met' if r.condition_met else 'NOT met'}")
    return 0
