"""Layer 2, `network`: terminal road networks, read and built with sumolib and netconvert.

Owns: building nets from plain XML with netconvert and finding SUMO's programs (`net`),
handover points (`net`), lane routes and their reference paths (`routes`), network maps
(`netmap`, matplotlib).
May import: `portsim.util`, `portsim.core`, sumolib. Never libsumo or traci.
"""
