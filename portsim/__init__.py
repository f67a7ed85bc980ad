"""portsim: dual small-AGV formations in automated container terminals, co-simulated with SUMO."""

__version__ = "0.1.0"

# Before anything imports numpy or numba: pin their CPU targets to the baseline so that a run's
# bytes do not depend on the machine (portsim/util/environment.py, docs/reproducibility.md). The
# variables stay in os.environ, so subprocesses (Dask workers, SUMO) inherit them.
from portsim.util import environment as _environment

_environment.pin_cpu_targets()
_environment.warn_if_late()
