"""Layer 4, `cosim`: the co-simulation of controller-driven small AGVs in SUMO.

Owns: fleet formation control on paths (`fleet`), yielding (`traffic`: gap ahead, junction
reservations), and the loop (`loop`: fleet -> moveToXY -> SUMO step -> collisions, traffic,
director), with the fixed-unit missions director.
May import: `portsim.util`, `portsim.core`, `portsim.config`, `portsim.network`, `portsim.sumo`.
"""
