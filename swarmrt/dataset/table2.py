"""Table II of the paper exactly as published: per scenario the frame count, (mean, std) of the inter-UAV
distance [m], speed [m/s] and turning intensity, intention counts and target-sector counts."""

from __future__ import annotations


def _row(frames: int, dist: tuple, speed: tuple, turn: tuple, intent: tuple, sectors: tuple) -> dict:
    ms = ("mean", "std")
    return {
        "frames": frames,
        "inter_uav_distance_m": dict(zip(ms, dist, strict=True)),
        "speed_mps": dict(zip(ms, speed, strict=True)),
        "turning_intensity_inv_m": dict(zip(ms, turn, strict=True)),
        "intention_counts": dict(zip(("accelerating", "decelerating", "steady"), intent, strict=True)),
        "sector_counts": {str(i + 1): n for i, n in enumerate(sectors)},
    }


# Table II of the paper (mean, std), intention counts (up, down, steady), target sectors #1..#8.
PAPER_TABLE: dict[str, dict] = {
    "U1-Dense": _row(800, (3.45, 0.18), (3.20, 0.60), (0.18, 0.10), (180, 260, 360),
                     (90, 80, 140, 60, 120, 110, 150, 50)),
    "U2-Sparse": _row(1600, (5.80, 0.22), (4.10, 0.70), (0.12, 0.08), (320, 420, 860),
                      (160, 140, 260, 180, 300, 280, 190, 90)),
    "L1-Indoor": _row(1200, (1.30, 0.15), (2.40, 0.50), (0.22, 0.12), (210, 290, 700),
                      (110, 160, 220, 180, 90, 150, 210, 80)),
    "F1-Large": _row(1500, (1.70, 0.25), (4.80, 0.80), (0.09, 0.06), (360, 420, 720),
                     (200, 220, 260, 300, 180, 220, 80, 40)),
    "F2-Complex": _row(2000, (1.55, 0.20), (4.20, 0.75), (0.15, 0.09), (480, 520, 1000),
                       (260, 300, 320, 360, 240, 260, 180, 80)),
    "R1-Open": _row(900, (3.90, 0.30), (5.60, 0.90), (0.07, 0.05), (200, 260, 440),
                    (120, 140, 160, 180, 110, 100, 60, 30)),
}  # fmt: skip
