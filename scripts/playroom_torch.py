"""The Playroom networks in PyTorch, for the scripts here: the one copy is the Python package's
(shared/gym/python/playroom/networks.py), loaded by path so these scripts need neither the built
extension nor an installed package."""

import importlib.util
import os

_PATH = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "shared", "gym", "python", "playroom", "networks.py")
_spec = importlib.util.spec_from_file_location("playroom_networks", _PATH)
_module = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_module)

Encoder, Models, mlp, run_mlp = _module.Encoder, _module.Models, _module.mlp, _module.run_mlp
