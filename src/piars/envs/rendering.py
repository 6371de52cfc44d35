"""Drawing on rendered frames: depth images as inset tiles, commanded footholds, a caption.

Shared by the environments' ``render()`` and by ``piars render``.
"""

from __future__ import annotations

import numpy as np

LEG_COLORS_RGB = ((230, 40, 40), (40, 200, 40), (40, 90, 240), (240, 210, 30))  # FR FL RR RL
INSET_SCALE = 4  # pixels per depth pixel in a tile


def depth_inset(image_m: np.ndarray) -> np.ndarray:
    """A (24, 32) depth image (the newest frame of a stack) as an enlarged grey RGB tile."""
    frame = np.asarray(image_m, dtype=np.float32)
    if frame.ndim == 3:
        frame = frame[-1]
    # Stretched to the tile's own range: the belly camera sees only 0.3-0.6 m of its 3 m.
    near = float(np.min(frame))
    span = max(float(np.max(frame)) - near, 1e-3)
    grey = (255.0 * (1.0 - np.clip((frame - near) / span, 0.0, 1.0))).astype(np.uint8)
    tile = np.repeat(np.repeat(grey, INSET_SCALE, axis=0), INSET_SCALE, axis=1)
    return np.stack([tile] * 3, axis=-1)


def compose_frame(view_rgb: np.ndarray, insets: list[tuple[str, np.ndarray]],
                  footholds_px: np.ndarray | None, swinging: np.ndarray | None,
                  caption: str = "") -> np.ndarray:
    """The tracking view with the footholds drawn, depth tiles in the top corners, a caption."""
    import cv2

    frame = view_rgb.copy()
    if footholds_px is not None:
        for leg, (x, y) in enumerate(footholds_px):
            if not (np.isfinite(x) and np.isfinite(y)):
                continue
            centre = (int(round(x)), int(round(y)))
            filled = bool(swinging[leg]) if swinging is not None else True
            cv2.circle(frame, centre, 6, LEG_COLORS_RGB[leg], -1 if filled else 2,
                       lineType=cv2.LINE_AA)
    h, w = frame.shape[:2]
    for i, (label, tile) in enumerate(insets):
        th, tw = tile.shape[:2]
        if th + 14 > h or tw > w // 2:
            continue
        x0 = 4 if i == 0 else w - tw - 4
        frame[4:4 + th, x0:x0 + tw] = tile
        cv2.rectangle(frame, (x0 - 1, 3), (x0 + tw, 4 + th), (255, 255, 255), 1)
        cv2.putText(frame, label, (x0, 4 + th + 11), cv2.FONT_HERSHEY_SIMPLEX, 0.35,
                    (255, 255, 255), 1, cv2.LINE_AA)
    if caption:
        cv2.putText(frame, caption, (6, h - 8), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (255, 255, 255),
                    1, cv2.LINE_AA)
    return frame
