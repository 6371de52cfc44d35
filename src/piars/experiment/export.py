"""Load a trained policy from a run folder, and export it as one TorchScript file for a robot.

    piars export RUN_DIR [--out PATH] [--onnx]

`export_policy` takes a run folder's policy (`piars.experiment.run_folder.load_trained_policy`:
the network and the ARS engine's frozen observation normaliser) and writes ``policy.pt``
(default ``RUN_DIR/export/``): the network exports itself (`VisualPolicy.deployable`, a
TorchScript-able `piars.nets.policy.DeployablePolicy` that runs the network's own forward pass),
in the file format of `piars.nets.exported`:

    command = module(depth_front, depth_rear, proprio[, goal])

It takes the frames the policy saw in training: the output of the one depth pipeline,
`piars.envs.depth.process_depth` (clip to the camera's range, OpenCV's Navier-Stokes
in-painting of missing pixels, INTER_AREA down-sampling to 24x32, in metres), or C of them
stacked oldest first for policies trained on frame stacks, and the raw 48-d proprioceptive
vector; it runs the normalisation, the encoder phi, the head, the tanh squash and the rescale
to the action bounds. The robot runs `process_depth` on each raw frame
(`piars.deploy.policy.ExportedPolicy` does), so robot and training share one pipeline and the
exported policy matches the training-time policy to 1e-5 (tests/test_export.py).

The file also carries ``piars.json`` (TorchScript extra file): the cameras' ranges and frame
stacks, the action names and bounds, the proprio layout and the policy rate.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from piars.errors import ConfigError
from piars.experiment.pretrained import resolve_run_dir
from piars.experiment.run_folder import TrainedPolicy, load_trained_policy
from piars.extras import MissingExtraError, installed, missing_message

# the file format lives with the networks (the robot side reads it without this module);
# load_exported and METADATA_FILE are named here too for the export command's users
from piars.nets.exported import (  # noqa: F401
    EXPORT_FORMAT,
    METADATA_FILE,
    load_exported,
    save_exported,
)
from piars.nets.policy import DEPLOY_CAMERA_KEYS, DeployablePolicy, VisualPolicy

CAMERA_KEYS = DEPLOY_CAMERA_KEYS
OUTPUT_HEIGHT_PX = 24
OUTPUT_WIDTH_PX = 32


def _metadata(trained: TrainedPolicy) -> dict[str, Any]:
    # the controller module loads the robot model and pybullet: only when a policy is exported
    from piars.envs.control.controller import ACTION_HIGH, ACTION_LOW, ACTION_NAMES

    low = np.asarray(trained.action_space.low, dtype=float)
    cameras = {}
    for key, cam in trained.camera_configs.items():
        cameras[key] = {
            "near_m": cam.near_m, "far_m": cam.far_m, "frame_stack": cam.frame_stack,
            "horizontal_fov_deg": cam.horizontal_fov_deg,
            "vertical_fov_deg": cam.vertical_fov_deg,
            "mount_position_base_m": list(cam.mount_position_base_m),
            "pitch_down_rad": cam.pitch_down_rad, "roll_rad": cam.roll_rad,
        }
    meta = {
        "format": EXPORT_FORMAT,
        "env_id": trained.env_id, "algo": trained.config.algo,
        "iteration": trained.iteration, "checkpoint": str(trained.checkpoint),
        "policy_dt_s": trained.policy_dt_s, "cameras": cameras,
        "action_low": low.tolist(), "action_high": np.asarray(trained.action_space.high,
                                                              dtype=float).tolist(),
    }
    if low.shape == (len(ACTION_NAMES),):
        meta.update({"action_names": list(ACTION_NAMES),
                     "command_low_physical": ACTION_LOW.tolist(),
                     "command_high_physical": ACTION_HIGH.tolist()})
    return meta


def build_deployable(trained: TrainedPolicy) -> DeployablePolicy:
    """The run's network as its own deployable module (`VisualPolicy.deployable`), with the
    engine's frozen normaliser of the rollouts."""
    network = trained.network
    if not isinstance(network, VisualPolicy):
        raise ConfigError(f"export: the run's policy is a {type(network).__name__}; only the "
                          "paper's visual network (policy.name=visual) can be exported")
    for key in CAMERA_KEYS:
        if key not in trained.camera_configs:
            raise ConfigError(f"export: the task has no camera {key!r} (its depth range goes "
                              "into the metadata)")
    stacks = {cam.frame_stack for cam in trained.camera_configs.values()} or {1}
    snapshot = trained.snapshot
    if snapshot is None:
        return network.deployable(frame_stack=max(stacks))
    return network.deployable(snapshot, max(stacks))


def export_policy(run_dir: Path | str, out: Path | str | None = None, onnx: bool = False,
                  checkpoint: Path | str | None = None) -> dict[str, Any]:
    """Write the TorchScript file (and, with ``onnx``, the same network as ONNX).

    Returns {"torchscript": path, "onnx": path or None, "onnx_error": message or None,
    "metadata": dict}.
    """
    if onnx and not installed("onnx"):
        # refused before anything is written: a TorchScript file alone is not what was asked
        raise MissingExtraError(missing_message("--onnx", "onnx", "onnx"))
    trained = load_trained_policy(run_dir, checkpoint)
    module = build_deployable(trained)
    meta = _metadata(trained)
    out = Path(out) if out is not None else Path(run_dir) / "export" / "policy.pt"
    save_exported(module, out, meta)
    result: dict[str, Any] = {"torchscript": out, "onnx": None, "onnx_error": None,
                              "metadata": meta}
    if onnx:
        result.update(_export_onnx(module, out.with_suffix(".onnx"), meta))
    return result


class _WithoutGoal(nn.Module):
    """The module with its three tensor inputs (ONNX has no optional input)."""

    def __init__(self, module: DeployablePolicy) -> None:
        super().__init__()
        self.module = module

    def forward(self, depth_front: torch.Tensor, depth_rear: torch.Tensor,
                proprio: torch.Tensor) -> torch.Tensor:
        return self.module(depth_front, depth_rear, proprio, None)


def _export_onnx(module: DeployablePolicy, path: Path, meta: dict) -> dict[str, Any]:
    stack = int(meta["cameras"].get("depth_front", {}).get("frame_stack", 1))
    shape = (stack, OUTPUT_HEIGHT_PX, OUTPUT_WIDTH_PX)  # as the environment observes them
    if module.goal_dim > 0:
        return {"onnx_error": "navigation policies (goal input) are not exported to ONNX"}
    if not installed("onnx"):
        return {"onnx_error": missing_message("--onnx", "onnx", "onnx")}
    args = (torch.ones(shape), torch.ones(shape), torch.zeros(module.proprio_dim))
    try:
        torch.onnx.export(_WithoutGoal(module), args, str(path),
                          input_names=["depth_front", "depth_rear", "proprio"],
                          output_names=["command"], dynamo=False)
    except Exception as exc:  # exporter missing or operator unsupported: TorchScript suffices
        return {"onnx_error": f"{type(exc).__name__}: {str(exc).splitlines()[0][:200]}"}
    return {"onnx": path}


# ---------------------------------------------------------------------------------- CLI
def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "export", help="export a run's policy as one TorchScript file for a robot",
        description="Write RUN_DIR/export/policy.pt (or --out): depth frames after "
                    "piars.envs.depth.process_depth + raw proprio -> command, with the "
                    "normalisation and networks inside.")
    p.add_argument("run_dir", metavar="RUN_DIR", nargs="?")
    p.add_argument("--pretrained", metavar="NAME", help="a policy shipped with piars instead "
                   "of RUN_DIR (default --out: NAME.pt in the current folder)")
    p.add_argument("--out", metavar="PATH", help="output file (default RUN_DIR/export/policy.pt)")
    p.add_argument("--checkpoint", metavar="FILE", help="a checkpoint instead of the latest")
    p.add_argument("--onnx", action="store_true",
                   help="also write the same network as ONNX")
    p.set_defaults(func=cmd_export)


def cmd_export(args: argparse.Namespace) -> int:
    run_dir, shipped = resolve_run_dir(args.run_dir, args.pretrained)
    # a shipped policy's folder is inside the installed package: never write there
    out = args.out if args.out is not None or not shipped else f"{args.pretrained}.pt"
    result = export_policy(run_dir, out, onnx=args.onnx, checkpoint=args.checkpoint)
    meta = result["metadata"]
    print(f"exported {meta['env_id']} policy (iteration {meta['iteration']}) to "
          f"{result['torchscript']}")
    if args.onnx:
        if result["onnx"] is None:
            print(f"piars: error: ONNX not written: {result['onnx_error']}", file=sys.stderr)
            return 1
        print(f"ONNX: {result['onnx']}")
    return 0
