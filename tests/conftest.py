from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
BENCHMARKS = ROOT.parent / "shared" / "benchmarks"
SCENES = ROOT / "scenes"


def benchmarks_or_skip() -> Path:
    """The shared benchmark problems live beside the checkout (CI copies them there)."""
    if not BENCHMARKS.exists():
        pytest.skip(f"{BENCHMARKS} not found")
    return BENCHMARKS
