import os

import pytest
import torch as th

# Two cores on CI: one torch thread per test process keeps the suite from oversubscribing them.
th.set_num_threads(int(os.environ.get("SB3_MADDPG_TEST_THREADS", "1")))

SPEAKER_LISTENER = "sb3_maddpg/SimpleSpeakerListener-v0"
SPREAD = "sb3_maddpg/SimpleSpread-v0"


@pytest.fixture(params=[True, False], ids=["continuous", "discrete"])
def continuous(request) -> bool:
    return request.param
