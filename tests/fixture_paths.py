"""Where the test suite's data lives (the library never points into tests/)."""
from pathlib import Path

TESTS_DIR = Path(__file__).resolve().parent
ROOT = TESTS_DIR.parent
FIXTURE_NETWORKS_DIR = TESTS_DIR / "fixtures" / "networks"
FIXTURE_SCENARIOS_DIR = TESTS_DIR / "fixtures" / "scenarios"
NETWORKS_DIR = ROOT / "networks"
SCENARIOS_DIR = ROOT / "scenarios"
