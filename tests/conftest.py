from pathlib import Path

import pytest
import torch

ROOT = Path(__file__).resolve().parents[1]
BENCHMARKS = ROOT.parent / "shared" / "benchmarks"
SCENES = ROOT / "scenes"


def benchmarks_or_skip() -> Path:
    """The shared benchmark problems live beside the checkout (CI copies them there)."""
    if not BENCHMARKS.exists():
        pytest.skip(f"{BENCHMARKS} not found")
    return BENCHMARKS


@pytest.fixture
def one_thread():
    """One intra-op thread: on a busy 2-core machine, two OpenMP threads make small ops ~100x slower."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)
