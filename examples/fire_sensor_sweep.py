"""The fire-sensor sweep of the paper's §5.2, in process (no blackboard): docs/sim.md.

Marvin flies the control centre's lawnmower over the Lousã area; the fire-sensor readings go
into DACLE's probability grid, which raises the sweep's alarms (three on the full sweep: the
fire and two false alarms, Figure 15 left).

    python examples/fire_sensor_sweep.py            # the whole sweep (about 900 s simulated)
    python examples/fire_sensor_sweep.py --until 120
"""

from __future__ import annotations

import argparse

from dacle import DacleCore, Inbound
from deploy.nodes import dacle_config
from uav_sim import ControlCentre, World


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--until", type=float, default=None, help="stop at this mission time (s)")
    args = parser.parse_args()

    w = World("lousa", cameras=False)  # cameras=True, or {"heliv/ir", ...}
    cc = ControlCentre.for_scenario(w.scenario, w.ground_height)
    dacle = DacleCore(dacle_config(w.scenario), w.dem)
    for task in cc.start(0.0):
        w.set_task(task)
    alarms: set[int] = set()
    seq = 0
    while not w.vehicles["marvin"].task_done and (args.until is None or w.t < args.until):
        out = w.step(2.0)  # Sensed: poses, FireSensorReading, Frame
        for p in out.poses:
            for task in cc.on_pose(p):  # revisits, resumed search, sweep end
                w.set_task(task)
        for r in out.readings:
            seq += 1
            rec = Inbound(f"uav/{r.uav}/firesensor", r.to_dict(), r.uav, seq)
            for o in dacle.process(rec, now=w.t):
                if o.key == "dacle/events" and o.value["type"] == "detected":
                    alarms.add(o.value["alarm"])
                    print(f"t={o.value['t']:6.1f} s  alarm {o.value['alarm']} detected")
    print(f"swept until t={w.t:.0f} s: {len(alarms)} alarm(s) from the fire-sensor grid")


if __name__ == "__main__":
    main()
