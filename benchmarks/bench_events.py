"""Benchmark of the events' cost on the compiled path (issue target: a scenario with events costs <= 10 % more).

The paper scenario (N = 10, RK4, h = 5e-4, 15 s, stability check off) integrated by ``System.run`` alone, after a
warm-up call, in the same invocation:

1. ``none``        no events (the event-free kernel);
2. ``hooks``       one actuator event at t = 14.9 s: every hook is in the kernel and reads its tables all run;
3. ``edge-drop``, ``actuator``, ``noise``, ``delay``, ``loss``: one event of that kind active for the whole run
                   (link 6 -> 7 dropped; robot 3 joint 1 at 50 %; noise 1 mrad / 10 mrad/s on every robot; 5 ms
                   delay; 20 % packet loss);
4. ``paper-faults`` the packaged scenario's five events (link failure, actuator fault, noise, 5 ms delay, 20 %
                   packet loss) on the same system.

Repeated ``--repeat`` times (default 5); the table quotes the minimum and the median, and the ratios use the
minimum. The machine load (1-minute average) is printed before and after.

    python benchmarks/bench_events.py [--repeat 5] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
from pathlib import Path

import numpy as np


def _system(events: list[dict] | None):
    import cftlab as cft

    sc = cft.load_scenario("paper-faults" if events is None else "paper")
    raw = sc.to_dict()
    if events is not None:
        raw["events"] = events
    raw["simulation"].update({"dt": 5e-4, "t_end": 15.0, "stability_check": False, "integrator": "rk4"})
    sc = cft.Scenario.from_dict(raw)
    model = sc.build()
    if model.events is not None:
        model.events.set_seeds([0])
    x0 = np.ascontiguousarray(model.initial_state(*sc.sample_initial(0)[:2])[None])
    return model, x0


def _time(model, x0, steps: int, repeat: int) -> list[float]:
    stride = 20
    model.run(x0.copy(), 0, stride, 5e-4, stride, True, "serial")   # load / warm
    out = []
    for _ in range(repeat):
        X = x0.copy()
        t0 = time.perf_counter()
        model.run(X, 0, steps, 5e-4, stride, True, "serial")
        out.append(time.perf_counter() - t0)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--steps", type=int, default=30000)
    ap.add_argument("--json", type=Path)
    a = ap.parse_args()
    load0 = os.getloadavg()[0]
    cases = {"none": [], "hooks": [{"kind": "actuator", "robots": [3], "joints": [1], "effectiveness": 0.5,
                                    "t": 14.9}],
             "edge-drop": [{"kind": "edge_drop", "edge": [6, 7], "t": 0.0}],
             "actuator": [{"kind": "actuator", "robots": [3], "joints": [1], "effectiveness": 0.5, "t": 0.0}],
             "noise": [{"kind": "sensor_noise", "sigma_q": 1e-3, "sigma_qd": 1e-2, "t": 0.0}],
             "delay": [{"kind": "comm_delay", "delay": 0.005, "t": 0.0}],
             "loss": [{"kind": "packet_loss", "p": 0.2, "t": 0.0}],
             "paper-faults": None}
    rows = {}
    for name, evs in cases.items():
        model, x0 = _system(evs)
        w = _time(model, x0, a.steps, a.repeat)
        rows[name] = {"min_s": min(w), "median_s": statistics.median(w), "walls": w}
    load1 = os.getloadavg()[0]
    base = rows["none"]["min_s"]
    print(f"machine load before {load0:.2f}, after {load1:.2f}; {a.repeat} repeats; paper, N = 10, {a.steps} RK4 "
          "steps of 5e-4 s, System.run serial")
    print(f"{'case':14} {'min (s)':>9} {'median (s)':>11} {'vs none':>8}")
    for name, r in rows.items():
        r["ratio"] = r["min_s"] / base
        print(f"{name:14} {r['min_s']:9.3f} {r['median_s']:11.3f} {r['ratio']:8.3f}")
    print("target: a scenario with events costs <= 1.10x the event-free one")
    if a.json:
        a.json.write_text(json.dumps({"load": [load0, load1], "rows": rows}, indent=1))


if __name__ == "__main__":
    main()
