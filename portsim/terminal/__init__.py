"""Layer 5, `terminal`: terminal operations and the two-fleet comparison.

Owns the rules, pure and fleet-agnostic: jobs, cranes and blocks (`workload`), the quay and yard
cranes' rules (`cranes`), task bookkeeping and dispatch rounds (`ops`), the rounds' estimates
(`estimates`), the dispatch policies and travel times (`dispatch`), buffer bays and carrier ids
(`spots`), energy (`energy`), KPIs (`kpis`).
The fleets on them: the director that drives either fleet's carriers through their tasks on the
one fleet loop, lone AGVs and small-AGV pairs alike (`dual_fleet`); the scenario's configuration
and a fleet's run (`config`), terminal scenario files (`scenario`), the two-fleet run (`run`), its
figures (`figures`) and `replay`.
May import: every layer below (`util`, `core`, `config`, `network`, `sumo`, `cosim`).
"""
