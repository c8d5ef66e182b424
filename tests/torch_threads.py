"""An autouse fixture for the test modules that train: torch on one thread for each test, restored after it."""

import importlib.util

import pytest


@pytest.fixture(autouse=True)
def one_torch_thread():
    """The machine's cores are for the simulation; one torch thread keeps small networks fast and runs alike."""
    torch = pytest.importorskip("torch") if importlib.util.find_spec("torch") else None
    if torch is None:
        yield
        return
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)
