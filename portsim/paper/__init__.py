"""Layer 3, `paper`: reproducing the seed paper without SUMO.

Owns: paper scenario files (`scenario`), the closed-loop pair simulation over M pairs and its
result type (`simulation`), metrics (`metrics`), figures (`figures`), and the `portsim paper`
run with its table (`reproduce`).
May import: `portsim.util`, `portsim.core`, `portsim.config`. Never network, SUMO or terminal code.
"""
