"""Layer 2, `config`: reading scenario files (TOML) strictly.

Owns: the strict table reader (`tables`: every key read once, unknown keys rejected, one line
naming the file and the key) and the checks shared by paper and terminal scenarios.
May import: `portsim.util`, `portsim.core` (the config objects it builds).
"""
