"""Draw the co-simulation's node loop (docs/images/node_loop.png, shown in the README).

    python scripts/draw_node_loop.py [--out docs/images/node_loop.png]

The topic names and message types come from ``ride_sim.wire.topics``, so the picture names what the
nodes use. Which node reads which topic is written here (the topic table lists publishers only):
the plant reads the road samples and the commands, the controller only the sensors, the road node
the plant's /clock, and the recorder every topic.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.patches import FancyArrowPatch, FancyBboxPatch  # noqa: E402

from ride_sim.wire import topics  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]

# node: (centre x, centre y, second line)
NODES = {
    "road": (1.6, 3.0, "ISO 8608, bumps, measured CSV"),
    "plant": (6.0, 3.0, "vehicle + seated human"),
    "controller": (10.4, 3.0, "passive, PID, skyhook, LQR, yours"),
    "recorder": (6.0, 0.9, "rosbag2 bag (mcap)"),
}
BOX_W, BOX_H = 2.9, 1.0


def short_type(msgtype: str) -> str:
    return msgtype.replace("/msg/", "/")


def draw(out: Path) -> None:
    fig, ax = plt.subplots(figsize=(11, 4.6), dpi=110)
    ax.set_xlim(-0.1, 12.1)
    ax.set_ylim(-0.3, 5.0)
    ax.axis("off")
    for name, (x, y, what) in NODES.items():
        colour = "#dfe9f5" if name != "recorder" else "#eeeeee"
        ax.add_patch(FancyBboxPatch((x - BOX_W / 2, y - BOX_H / 2), BOX_W, BOX_H, boxstyle="round,pad=0.05",
                                    facecolor=colour, edgecolor="#34495e", linewidth=1.4))
        ax.text(x, y + 0.15, name, ha="center", va="center", fontsize=13, weight="bold")
        ax.text(x, y - 0.22, what, ha="center", va="center", fontsize=8.5)

    def arrow(x0, y0, x1, y1, topic: topics.Topic, tx, ty, rad=0.0):
        ax.add_patch(FancyArrowPatch((x0, y0), (x1, y1), arrowstyle="-|>", mutation_scale=16, linewidth=1.5,
                                     color="#2c3e50", connectionstyle=f"arc3,rad={rad}"))
        ax.text(tx, ty, f"{topic.name}\n{short_type(topic.msgtype)}", ha="center", va="center", fontsize=8.5,
                family="monospace")

    half = BOX_W / 2
    rx, ry, _ = NODES["road"]
    px, py, _ = NODES["plant"]
    cx, cy, _ = NODES["controller"]
    arrow(rx + half, ry + 0.2, px - half, py + 0.2, topics.ROAD, (rx + px) / 2, ry + 0.75)
    arrow(px - half, py - 0.25, rx + half, ry - 0.25, topics.CLOCK, (rx + px) / 2, ry - 0.75)
    arrow(px + half, py + 0.2, cx - half, cy + 0.2, topics.SENSORS, (px + cx) / 2, py + 0.75)
    arrow(cx - half, cy - 0.25, px + half, py - 0.25, topics.COMMANDS, (px + cx) / 2, py - 0.75)
    recorded = ", ".join(t.name.replace("/ride_sim/", "") for t in topics.TOPICS)
    rx_, ry_, _ = NODES["recorder"]
    for x, y, _ in (NODES["road"], NODES["plant"], NODES["controller"]):
        ax.add_patch(FancyArrowPatch((x, y - BOX_H / 2 - 0.05), (rx_ + (x - rx_) * 0.3, ry_ + BOX_H / 2 + 0.05),
                                     arrowstyle="-|>", mutation_scale=14, linewidth=1.2, color="#7f8c8d",
                                     linestyle="--"))
    ax.text(rx_, ry_ - BOX_H / 2 - 0.3, f"records all {len(topics.TOPICS)} topics: {recorded}", ha="center",
            va="center", fontsize=8.5, color="#555555")
    ax.text(6.0, 4.65, "ride-sim run: one process per node, one ROS 2 domain, every step stamped t_k = k / rate",
            ha="center", va="center", fontsize=10.5)
    fig.tight_layout()
    fig.savefig(out)
    plt.close(fig)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "images" / "node_loop.png")
    args = parser.parse_args()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    draw(args.out)
    print(args.out)


if __name__ == "__main__":
    main()
