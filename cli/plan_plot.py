"""The plan's curve as a PNG a person can read: predicted held-out error after each pose, the target, the verification.

Drawn with Pillow (calsim's test extra; matplotlib is not a dependency). Without Pillow the
command writes the CSV and JSON and says that the picture was left out.
"""

from __future__ import annotations

import io
import math

WIDTH, HEIGHT = 760, 480
LEFT, RIGHT, TOP, BOTTOM = 80, 30, 50, 60  # margins, px
CURVE, TARGET, PLANNED, RANDOM = (20, 90, 200), (200, 40, 40), (20, 150, 60), (140, 140, 140)


def available() -> bool:
    try:
        import PIL  # noqa: F401
    except ImportError:
        return False
    return True


def plan_png(curve: list[float | None], target_mm: float, title: str, verification: dict | None = None) -> bytes:
    """PNG bytes: curve[k] the predicted error (mm) after pose k + 1 (None: not yet identifying), target line, verified points."""
    from PIL import Image, ImageDraw, ImageFont

    image = Image.new("RGB", (WIDTH, HEIGHT), "white")
    draw = ImageDraw.Draw(image)
    font = ImageFont.load_default()
    points = [(k + 1, v) for k, v in enumerate(curve) if v is not None]
    values = [v for _, v in points] + [target_mm]
    if verification:
        values += [verification["planned_mm"], *verification["random_mm"]]
    top = 1.15 * max(values)
    n = max(len(curve), 1)

    def at(x: float, y: float) -> tuple[float, float]:
        return (LEFT + (x - 0.5) / n * (WIDTH - LEFT - RIGHT), HEIGHT - BOTTOM - y / top * (HEIGHT - TOP - BOTTOM))

    draw.rectangle([LEFT, TOP, WIDTH - RIGHT, HEIGHT - BOTTOM], outline="black")
    step = _nice_step(top / 5)
    for i in range(int(top / step) + 1):
        y = i * step
        _, py = at(0.5, y)
        draw.line([LEFT - 5, py, LEFT, py], fill="black")
        draw.text((8, py - 6), f"{y:.3g}", fill="black", font=font)
    for k in range(1, n + 1, max(1, n // 12)):
        px, _ = at(k, 0)
        draw.line([px, HEIGHT - BOTTOM, px, HEIGHT - BOTTOM + 5], fill="black")
        draw.text((px - 6, HEIGHT - BOTTOM + 8), str(k), fill="black", font=font)
    draw.text((WIDTH // 2 - 120, HEIGHT - 22), "poses measured (in the plan's order)", fill="black", font=font)
    draw.text((8, TOP - 20), "held-out mean error, mm", fill="black", font=font)
    draw.text((LEFT, 12), title, fill="black", font=font)
    _, ty = at(0.5, target_mm)
    draw.line([LEFT, ty, WIDTH - RIGHT, ty], fill=TARGET, width=2)
    draw.text((WIDTH - RIGHT - 150, ty - 16), f"target {target_mm:g} mm", fill=TARGET, font=font)
    if len(points) > 1:
        draw.line([at(x, y) for x, y in points], fill=CURVE, width=2)
    for x, y in points:
        px, py = at(x, y)
        draw.ellipse([px - 3, py - 3, px + 3, py + 3], fill=CURVE)
    legend = [("predicted (I-optimal prediction)", CURVE)]
    if verification:
        px, py = at(n, verification["planned_mm"])
        draw.rectangle([px - 5, py - 5, px + 5, py + 5], outline=PLANNED, width=2)
        for r in verification["random_mm"]:
            rx, ry = at(n, r)
            draw.line([rx - 5, ry - 5, rx + 5, ry + 5], fill=RANDOM, width=2)
            draw.line([rx - 5, ry + 5, rx + 5, ry - 5], fill=RANDOM, width=2)
        legend += [("measured in the world, calibrated (LM)", PLANNED), ("random sets of the same size", RANDOM)]
    for i, (text, colour) in enumerate(legend):
        draw.rectangle([LEFT + 12, TOP + 12 + 16 * i, LEFT + 22, TOP + 22 + 16 * i], fill=colour)
        draw.text((LEFT + 28, TOP + 10 + 16 * i), text, fill="black", font=font)
    out = io.BytesIO()
    image.save(out, format="PNG", optimize=False)
    return out.getvalue()


def _nice_step(raw: float) -> float:
    """1, 2 or 5 times a power of ten, at least ``raw``."""
    base = 10 ** math.floor(math.log10(raw))
    return next(m * base for m in (1, 2, 5, 10) if m * base >= raw)
