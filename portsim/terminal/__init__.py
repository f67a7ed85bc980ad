"""Layer 5, `terminal`: terminal operations and the two-fleet comparison.

Owns: jobs, cranes and blocks (`workload`), dispatch and pairing, fleet-agnostic (`ops`), the
small-AGV fleet on jobs (`dual_fleet`), the single 15 m AGV baseline (`baseline`), KPIs
(`kpis`), terminal scenario files (`scenario`), the two-fleet run (`run`) and its figures
(`figures`).
May import: every layer below (`util`, `core`, `config`, `network`, `sumo`, `cosim`).
"""
