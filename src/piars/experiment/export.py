"""Load a trained policy from a run folder, and export it as one TorchScript file for a robot.

    piars export RUN_DIR [--out PATH] [--onnx]

`export_policy` takes a run folder's policy (`piars.experiment.run_folder.load_trained_policy`:
the network and the ARS engine's frozen observation normaliser) and writes ``policy.pt``
(default ``RUN_DIR/export/``), a TorchScript `DeployablePolicy`:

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
import copy
import json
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
from piars.nets.encoder import GOAL_KEY, PROPRIO_KEY
from piars.nets.head import rescale_action
from piars.nets.policy import VisualPolicy

METADATA_FILE = "piars.json"
CAMERA_KEYS = ("depth_front", "depth_rear")
OUTPUT_HEIGHT_PX = 24
OUTPUT_WIDTH_PX = 32


# ---------------------------------------------------------------------- the exported module
def _module_copy(module: nn.Module) -> nn.Module:
    copied = copy.deepcopy(module).float().eval()
    copied.requires_grad_(False)  # inference only: outputs convert to numpy directly
    return copied


class DeployablePolicy(nn.Module):
    """Processed depth frames and raw proprio -> the high-level command; TorchScript-able.

    Inputs (one time step, unbatched): ``depth_front``, ``depth_rear``: (24, 32) frames from
    `process_depth`, or (C, 24, 32) stacks oldest first for policies trained on C-frame stacks;
    ``proprio``: (48,) as in `piars.envs.locomotion_env`; ``goal``: (2,) for navigation
    policies, else None. Output: the command (20,) within the action bounds (for our
    environments [-1, 1]; see the metadata).
    """

    def __init__(self, network: nn.Module, snapshot: Any, frame_stack: int = 1) -> None:
        super().__init__()
        if not isinstance(network, VisualPolicy):
            raise ConfigError(f"export: the run's policy is a {type(network).__name__}; only the "
                              "paper's visual network (policy.name=visual) can be exported")
        encoder = network.encoder
        if tuple(encoder.camera_keys) != CAMERA_KEYS:
            raise ConfigError(f"export: the policy must see the two cameras {CAMERA_KEYS}, it "
                              f"sees {tuple(encoder.camera_keys)}")
        self.frame_stack = int(frame_stack)
        self.proprio_dim = int(encoder.proprio_dim)
        self.goal_dim = int(encoder.goal_dim)
        self.front_cnn = _module_copy(encoder.cnns["depth_front"])
        self.rear_cnn = _module_copy(encoder.cnns["depth_rear"])
        self.projection = _module_copy(encoder.projection)
        self.head_mlp = _module_copy(network.head.mlp)
        self.register_buffer("action_low", network.head.action_low.detach().clone().float())
        self.register_buffer("action_high", network.head.action_high.detach().clone().float())

        # Normalisation statistics, float64 as in the rollouts: the engine's frozen snapshot
        # (V2 variants), else the encoder's own buffers when it normalises internally.
        shapes = encoder.observation_shapes
        stats: dict[str, tuple[torch.Tensor, torch.Tensor]] = {}
        clip = None
        for key, shape in shapes.items():
            mean = torch.zeros(shape, dtype=torch.float64)
            std = torch.ones(shape, dtype=torch.float64)
            if snapshot is not None and key in snapshot.mean:
                mean = torch.as_tensor(np.asarray(snapshot.mean[key]), dtype=torch.float64)
                std = torch.as_tensor(np.asarray(snapshot.std[key]), dtype=torch.float64)
                clip = snapshot.clip
            elif snapshot is None and encoder.normalize:
                mean = encoder.normalizer.stats[key].mean.detach().clone()
                std = encoder.normalizer.std(key).detach().clone()
                clip = encoder.normalizer.clip
            stats[key] = (mean.reshape(shape), std.reshape(shape))
        self.clip = float(clip) if clip is not None else -1.0  # -1: no clipping
        self.register_buffer("front_mean", stats["depth_front"][0])
        self.register_buffer("front_std", stats["depth_front"][1])
        self.register_buffer("rear_mean", stats["depth_rear"][0])
        self.register_buffer("rear_std", stats["depth_rear"][1])
        self.register_buffer("proprio_mean", stats[PROPRIO_KEY][0])
        self.register_buffer("proprio_std", stats[PROPRIO_KEY][1])
        goal = stats.get(GOAL_KEY, (torch.zeros(1, dtype=torch.float64),
                                    torch.ones(1, dtype=torch.float64)))
        self.register_buffer("goal_mean", goal[0])
        self.register_buffer("goal_std", goal[1])

    def _normalize(self, x: torch.Tensor, mean: torch.Tensor, std: torch.Tensor) -> torch.Tensor:
        out = (x.to(torch.float64) - mean) / std
        if self.clip > 0:
            out = out.clamp(-self.clip, self.clip)
        return out.to(torch.float32)

    def forward(self, depth_front: torch.Tensor, depth_rear: torch.Tensor,
                proprio: torch.Tensor, goal: torch.Tensor | None = None) -> torch.Tensor:
        if proprio.shape[-1] != self.proprio_dim:
            raise ValueError(f"proprio: expected {self.proprio_dim} values")
        if depth_front.dim() == 2:  # one (24, 32) frame: the channel axis of (1, 24, 32)
            depth_front = depth_front.unsqueeze(0)
            depth_rear = depth_rear.unsqueeze(0)
        front = self._normalize(depth_front, self.front_mean, self.front_std)
        rear = self._normalize(depth_rear, self.rear_mean, self.rear_std)
        p = self._normalize(proprio.reshape(1, -1), self.proprio_mean, self.proprio_std)
        z_v = torch.cat([self.front_cnn(front.unsqueeze(0)), self.rear_cnn(rear.unsqueeze(0))],
                        dim=-1)
        parts = [z_v, p]
        if self.goal_dim > 0:
            if goal is None:
                raise ValueError("goal: this policy needs the (2,) goal vector")
            parts.append(self._normalize(goal.reshape(1, -1), self.goal_mean, self.goal_std))
        z = torch.tanh(self.projection(torch.cat(parts, dim=-1)))
        squashed = torch.tanh(self.head_mlp(torch.cat([z, p], dim=-1)))
        command = rescale_action(squashed, self.action_low, self.action_high)
        return command[0]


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
        "format": "piars-export/1",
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
    for key in CAMERA_KEYS:
        if key not in trained.camera_configs:
            raise ConfigError(f"export: the task has no camera {key!r} (its depth range goes "
                              "into the metadata)")
    stacks = {cam.frame_stack for cam in trained.camera_configs.values()} or {1}
    return DeployablePolicy(trained.network, trained.snapshot, max(stacks)).eval()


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
    scripted = torch.jit.script(module)
    meta = _metadata(trained)
    out = Path(out) if out is not None else Path(run_dir) / "export" / "policy.pt"
    out.parent.mkdir(parents=True, exist_ok=True)
    torch.jit.save(scripted, str(out), _extra_files={METADATA_FILE: json.dumps(meta, indent=1)})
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


def load_exported(path: Path | str) -> tuple[torch.jit.ScriptModule, dict[str, Any]]:
    """The TorchScript module and its metadata."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"exported policy {str(path)!r} does not exist")
    extra = {METADATA_FILE: ""}
    try:
        module = torch.jit.load(str(path), map_location="cpu", _extra_files=extra)
    except Exception:
        raise ConfigError(f"exported policy {str(path)!r} is not a TorchScript file") from None
    meta = json.loads(extra[METADATA_FILE]) if extra[METADATA_FILE] else {}
    return module, meta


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
