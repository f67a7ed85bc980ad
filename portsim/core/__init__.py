"""Layer 1, `core`: the pure numerics, vectorised over AGVs (numpy), testable without SUMO.

Owns: Ackermann kinematics and actuator limits (`kinematics`), body geometry and pose
conversions (`geometry`), the virtual follower and tracking errors (`formation`), the formation
supervisor (`supervisor`), leader motion plans (`plans`), reference paths and speed profiles
(`paths`), following a recorded path (`path_follow`), and the tracking controllers
(`controllers`: smc, pid, rac, one registry).
May import: numpy and `portsim.util`. Never SUMO, sumolib, pandas or matplotlib.
"""
