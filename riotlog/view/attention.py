"""Pictures of attention maps: the RIOT paper's figure layout as PNG files, and a compact
frame a window for a log's image channel.

Both take maps as arrays ``(L, H, T, T)`` (layer, head, query step, key step), computing
nothing about models.

- :func:`figure_png`: one map a head and layer (rows: layers, columns: heads), axes in time
  steps of the window (query down, key across), a colour bar each, darker for a higher
  weight, as the paper's Figures 6 and 7 draw them; the scale ends at :func:`colour_top`.
- :func:`frame_png`: every network's maps side by side in one image, each on its own scale
  ending at :func:`colour_top` (a colour bar does not fit a viewer's Image panel at a
  glance), upscaled so that a step is a few pixels; fast enough for every window of a
  sequence.
"""

from __future__ import annotations

import io
import textwrap

import numpy as np

CMAP = "Blues"  #: white for no weight, dark blue for the most: "the darker the colour, the higher"
FRAME_SCALE = 2  #: pixels a time step in the log's frames
FRAME_GAP = 4  #: pixels between two maps of a frame


TOP_QUANTILE = 0.995  #: the colour scale ends at this quantile of a map's nonzero weights


def colour_top(m: np.ndarray) -> float:
    """Where a map's colour scale ends: the :data:`TOP_QUANTILE` of its nonzero weights, so
    that the few rows a causal mask leaves one or two keys (weights near 1) do not wash out
    the rest; the colour bar's arrow says the scale is clipped."""
    nz = m[m > 0]
    return float(np.quantile(nz, TOP_QUANTILE)) if nz.size else 1.0


def figure_png(maps: np.ndarray, title: str) -> bytes:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    L, H, T, S = maps.shape
    fig, axes = plt.subplots(L, H, figsize=(3.6 * H, 3.2 * L), squeeze=False, dpi=100)
    for i in range(L):
        for j in range(H):
            ax = axes[i][j]
            m = maps[i, j]
            top = colour_top(m)
            im = ax.imshow(m, cmap=CMAP, vmin=0, vmax=top, interpolation="nearest",
                           origin="upper", extent=(-0.5, S - 0.5, T - 0.5, -0.5))
            ax.set_title(f"encoder layer {i + 1}, head {j + 1}", fontsize=9)
            ax.set_xlabel("key: time step of the window", fontsize=8)
            ax.set_ylabel("query: time step", fontsize=8)
            ax.tick_params(labelsize=7)
            bar = fig.colorbar(im, ax=ax, fraction=0.046, pad=0.04,
                               extend="max" if top < m.max() else "neither")
            bar.ax.tick_params(labelsize=7)
            bar.set_label("attention weight", fontsize=7)
    fig.suptitle(textwrap.fill(title, width=int(50 * H)), fontsize=9)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    plt.close(fig)
    return buf.getvalue()


def frame_rgb(networks: list[np.ndarray]) -> np.ndarray:
    """(height, width, 3) uint8: for each network (in order, left to right) its layers down
    and heads across, each map on its own scale (:func:`colour_top`)."""
    from matplotlib import colormaps

    cmap = colormaps[CMAP]

    def tile(m: np.ndarray) -> np.ndarray:
        rgb = (cmap(np.clip(m / colour_top(m), 0, 1))[:, :, :3] * 255).astype(np.uint8)  # (T, S, 3)
        return rgb.repeat(FRAME_SCALE, 0).repeat(FRAME_SCALE, 1)

    # a column a head of a network, its layers down (networks may differ in depth)
    cols = [[tile(maps[i, j]) for i in range(maps.shape[0])]
            for maps in networks for j in range(maps.shape[1])]
    th = max(t.shape[0] for c in cols for t in c)
    tw = max(t.shape[1] for c in cols for t in c)
    rows = max(len(c) for c in cols)
    g = FRAME_GAP
    out = np.full((rows * th + (rows + 1) * g, len(cols) * tw + (len(cols) + 1) * g, 3), 255,
                  dtype=np.uint8)
    for ci, col in enumerate(cols):
        for ri, t in enumerate(col):
            y, x = g + ri * (th + g), g + ci * (tw + g)
            out[y:y + t.shape[0], x:x + t.shape[1]] = t
    return out


def frame_png(networks: list[np.ndarray]) -> bytes:
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(frame_rgb(networks)).save(buf, format="PNG", optimize=False, compress_level=3)
    return buf.getvalue()
