"""Layer 3, `sumo`: the one adapter to SUMO.

Owns: `bridge.SumoBridge`, the only code that imports libsumo or traci (lazily, in `start`):
the SUMO process, vehicle types, moveToXY placement, routes and stops, collisions, occupancy.
May import: `portsim.util`, `portsim.core`, `portsim.network`.
"""
