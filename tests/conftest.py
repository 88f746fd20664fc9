"""Test-wide settings.

torch runs on one intra-op thread, as training does (``threads: 1``): on a 2-core machine two
torch threads fight the PyBullet physics for the cores, and the collection tests ran 4-6x slower.
"""

import torch

torch.set_num_threads(1)
