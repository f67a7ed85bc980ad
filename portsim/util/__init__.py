"""Layer 0, `util`: the few helpers every layer uses.

Owns: the input error type (`errors`), all-or-nothing output folders and CSV writing (`output`),
the progress bar (`progress`), Ctrl-C and SIGTERM as exceptions (`signals`), and where data
folders are found (`resources`), the CPU targets pinned at import and the machine's record
(`environment`: standard library only, imported by `portsim/__init__.py` before numpy).
May import: the standard library and pandas only; nothing else of portsim.
"""
