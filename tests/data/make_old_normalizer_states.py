"""Writes old_normalizer_states.pt: network states of piars before the network's normaliser
became `piars.nets.encoder.NormalizerBuffers` (commit 4d55f78, whose buffers per observation key
were count, mean, m2 and var), and what that code computed from them. Run it with that code:

    git worktree add /tmp/piars-4d55f78 4d55f78
    PYTHONPATH=/tmp/piars-4d55f78/src python tests/data/make_old_normalizer_states.py

`tests/test_normalizer.py` loads the states with the current code and expects the same figures.
"""

from pathlib import Path

import numpy as np
import torch

from piars.nets.encoder import Encoder, init_parameters

rng = np.random.default_rng(0)
encoder = Encoder({}, proprio_dim=3, latent_dim=4)
init_parameters(encoder, torch.Generator().manual_seed(0))
# the third feature barely varies: its std is floored at min_std (1e-2)
encoder.normalizer.update({"proprio": rng.normal(2.0, [0.5, 3.0, 1e-4], (9, 3))})
probe = torch.as_tensor(rng.normal(2.0, 4.0, (5, 3)), dtype=torch.float32)
state = {name: value.clone() for name, value in encoder.state_dict().items()}
with torch.no_grad():
    normalised = encoder.normalizer.normalize("proprio", probe)
    encoded = encoder({"proprio": probe})
more = torch.as_tensor(rng.normal(1.0, 1.0, (4, 3)))
encoder.normalizer.update({"proprio": more})  # an update after loading continues the same
after = {name: value.clone() for name, value in encoder.state_dict().items()}

absorbed = Encoder({}, proprio_dim=3, latent_dim=4)  # statistics set from outside
absorbed.normalizer.set_statistics("proprio", np.zeros(3), np.full(3, 2.0))

torch.save({"state": state, "probe": probe, "normalised": normalised, "encoded": encoded,
            "more": more, "after": after, "absorbed": absorbed.state_dict()},
           Path(__file__).with_name("old_normalizer_states.pt"))
