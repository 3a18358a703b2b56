"""The plant behind the MAVLink endpoint: the 6-DOF simulation, or the linear stand-in."""

from __future__ import annotations

import sys
from typing import Any

__all__ = ["make_simulation"]


def make_simulation(sim_config: object | None = None, *, seed: int = 0,
                    standin: bool = False) -> Any:
    """The real :class:`sitl_bridge.sim.Simulation`, or the linear stand-in when asked for.

    An import error of the real simulation (a missing compiled extension, say) is raised as it
    is: the stand-in is only ever used on purpose, and then said so on stderr.

    Parameters
    ----------
    sim_config : SimConfig, optional
        Passed to the simulation (SimConfig defaults when None).
    seed : int
        Noise seed.
    standin : bool
        Use the fast linear stand-in (sitl_bridge.server._standin) instead.
    """
    if standin:
        from sitl_bridge.server._standin import StandinSim

        print("sitl_bridge: --standin: the linear stand-in plant, not the 6-DOF model",
              file=sys.stderr)
        return StandinSim(sim_config, seed=seed)
    from sitl_bridge.config import SimConfig
    from sitl_bridge.sim import Simulation

    cfg = sim_config if isinstance(sim_config, SimConfig) else SimConfig()
    return Simulation(cfg, seed=seed)
