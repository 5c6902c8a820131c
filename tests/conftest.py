from pathlib import Path

import pytest
import torch

ROOT = Path(__file__).resolve().parents[1]
BENCHMARKS = ROOT.parent / "shared" / "benchmarks"
SCENES = ROOT / "scenes"
CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
]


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


@pytest.fixture(scope="module")
def browser():
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)
        yield browser
        browser.close()
