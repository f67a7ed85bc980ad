"""Loaded by pytest before the test modules: portsim first, so that numpy, which the test modules
import after it, computes for the CPU baseline as every portsim process does (portsim/__init__.py,
docs/reproducibility.md); without it in-process runs would keep the host's numpy kernels."""
import portsim  # noqa: F401
