"""Real-time loop benchmark: `trex deploy` driving the virtual chain for 10 000 ticks.

    python bench/realtime.py [--ticks 10000] [--genome results/paper/tail/best.npz]

Starts `trex emulate --model tail` (its own process, as a USB adapter would be), runs
`trex deploy` against its pty for ticks/60 seconds, and prints the deploy report.
Target on an idle 2-core machine: lateness p99 ≤ 0.5 ms and no missed period.

Meanwhile a witness in this process (bench/host_stalls.py) sleeps 1 ms at a time and
records when it wakes up more than 4 ms late, i.e. when the whole machine paused. Each
overrun of the loop is matched against those pauses: an overrun inside one is the
machine's, one outside any is the loop's own (the figure that has to be 0).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

from host_stalls import StallWitness, describe


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--ticks", type=int, default=10_000)
    ap.add_argument("--genome", default="results/paper/tail/best.npz")
    args = ap.parse_args()
    trex = [sys.executable, "-m", "trex.cli"]
    with tempfile.TemporaryDirectory() as tmp:
        cal = Path(tmp) / "rig.json"
        emu = subprocess.Popen([*trex, "emulate", "--model", "tail", "--write-calibration",
                                str(cal)], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                               text=True)
        try:
            port = emu.stdout.readline().strip()
            with StallWitness() as witness:
                out = subprocess.run([*trex, "deploy", "--port", port, "--genome", args.genome,
                                      "--calibration", str(cal), "--duration",
                                      str(args.ticks / 60), "--json"], capture_output=True,
                                     text=True, check=True).stdout
        finally:
            emu.terminate()
            emu.wait(timeout=30)
    report = json.loads(out.strip().splitlines()[-1])
    overruns = report.pop("overrun_log")
    paused = [o for o in overruns if witness.overlapping(o["deadline_s"], o["done_s"])]
    own = [o for o in overruns if o not in paused]
    report["machine_pauses"] = describe(witness.gaps)
    report["overruns_in_machine_pauses"] = len(paused)
    report["missed_periods_in_machine_pauses"] = sum(o["missed"] for o in paused)
    report["overruns_own"] = len(own)
    report["missed_periods_own"] = sum(o["missed"] for o in own)
    print(f"{report['ticks']} ticks: lateness p50 {report['lateness_p50_ms']:.3f} ms, p99 "
          f"{report['lateness_p99_ms']:.3f} ms (target ≤ 0.5), max "
          f"{report['lateness_max_ms']:.3f} ms; overruns {report['overruns']}, missed periods "
          f"{report['missed_periods']} (target 0); tick compute p50 "
          f"{report['compute_p50_ms']:.2f} ms; bus errors {report['bus_errors']}")
    print(f"witness: {report['machine_pauses']}; overruns inside a machine pause "
          f"{len(paused)} ({report['missed_periods_in_machine_pauses']} missed periods), "
          f"outside any {len(own)} ({report['missed_periods_own']} missed periods; target 0)")
    for o in own:
        print(f"  own overrun: tick {o['tick']}, {1e3 * (o['done_s'] - o['deadline_s']):.1f} ms "
              f"from deadline to done")
    print(json.dumps(report))


if __name__ == "__main__":
    main()
