"""Layer 0, `util`: the few helpers every layer uses.

Owns: the input error type (`errors`), all-or-nothing output folders and CSV writing (`output`),
the progress bar (`progress`), Ctrl-C and SIGTERM as exceptions (`signals`), and where data
folders are found (`resources`).
May import: the standard library and pandas only; nothing else of portsim.
"""
