import os

import pytest

# Tests share two cores with other work: keep torch to one thread (tests set this, the package never does).
os.environ.setdefault("OMP_NUM_THREADS", "1")


@pytest.fixture(autouse=True, scope="session")
def _torch_threads():
    import torch

    torch.set_num_threads(1)
    yield
