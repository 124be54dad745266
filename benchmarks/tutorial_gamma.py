"""The tutorial's adaptation-rate table: max |e_i| after 0.5 s of a 1.5 s run for each gamma.

Run: ``python benchmarks/tutorial_gamma.py [tanh|sign]`` (the compensator; default ``tanh``,
the shipped one). The configuration is the tutorial's (docs/tutorial.md) with only ``gamma``
changed.
"""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "docs" / "examples"))

from chen import ChenSlave, LuMaster

from fracsync import SimulationDiverged
from fracsync.control import make_channel_bank
from fracsync.sim import simulate
from predictive_population import tutorial_config  # the tutorial's configuration, once

master, slave = LuMaster(), ChenSlave()
comp = sys.argv[1] if len(sys.argv) > 1 else "tanh"
for g in (1e7, 3e8, 5e8, 1e9, 2e9, 3e9, 1e10):
    cfg = tutorial_config(estimator={"gamma": g}, compensator={"kind": comp})
    try:
        bank = make_channel_bank(master, slave, cfg)
        res = simulate(slave, bank, master=master, t_final=1.5, dt=1e-3)
        m = res.metrics(settle_time=0.5)
        print(comp, f"{g:.0e}", ", ".join(f"{m[f'max_e{i}']:.2g}" for i in (1, 2, 3)), flush=True)
    except SimulationDiverged as exc:
        print(comp, f"{g:.0e}", "diverged", exc, flush=True)
