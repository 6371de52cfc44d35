"""piars: PI-ARS (Lee, Nachum et al., IROS 2022) and its visual-locomotion tasks.

Importing the package registers the Gymnasium environment ids (``piars/...``); the
simulators themselves load only when an environment is made.
"""

from piars import envs as _envs  # noqa: F401  (registers the Gymnasium ids)

__version__ = "0.1.0"
