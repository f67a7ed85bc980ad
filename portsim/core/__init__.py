"""Layer 1, `core`: the pure numerics, vectorised over AGVs (numpy), testable without SUMO.

Owns: Ackermann kinematics and actuator limits (`kinematics`), body geometry and pose
conversions (`geometry`), the virtual follower and tracking errors (`formation`), the formation
supervisor (`supervisor`), leader motion plans (`plans`), reference paths and speed profiles
(`paths`), following a recorded path (`path_follow`), the one emergency-stop definition (`safety`), the tracking controllers as pure functions
of explicit state arrays (`controllers`: smc, pid, rac, one registry), the control step of the
pair simulation and of the network fleet (`control`, numpy: the reference), and its compiled twin
(`kernel`, numba), which tests hold to the reference.
May import: numpy, numba (only `kernel`) and `portsim.util`. Never SUMO, sumolib, pandas or matplotlib.
"""
