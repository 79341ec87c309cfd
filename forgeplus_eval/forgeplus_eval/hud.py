"""The HUD drawn over a rendered frame (pure: frame in, frame out): the LEARNED/SCRIPTED
badge, the contact-force gauge against F_max and F_break [N], the decision card, the label
and the outcome; :func:`hud_state` says what it shows at a timeline index of an
:class:`~.episode_bag.Episode`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from .episode_bag import Decision, Episode, RenderError

__all__ = ["BROKEN_RGB", "CARD_BORDER_RGB", "FILL_RGB", "F_BREAK_RGB", "F_MAX_RGB", "GAUGE_BG_RGB", "LEARNED_RGB",
           "OVER_F_MAX_RGB", "SCRIPTED_RGB", "Box", "HudState", "badge_corner", "card_box", "draw_hud", "gauge_box",
           "gauge_scale_n", "gauge_x", "hud_state", "phase_kind"]

LEARNED_RGB, SCRIPTED_RGB = (40, 170, 70), (240, 140, 20)
FILL_RGB, OVER_F_MAX_RGB, BROKEN_RGB = (80, 170, 255), (240, 210, 0), (230, 40, 40)
GAUGE_BG_RGB, F_MAX_RGB, F_BREAK_RGB, CARD_BORDER_RGB = (40, 40, 46), (255, 255, 255), (255, 120, 200), (90, 200, 255)


@dataclass(frozen=True)
class Box:
    """A pixel rectangle, ``x1``/``y1`` exclusive."""

    x0: int
    y0: int
    x1: int
    y1: int


@dataclass(frozen=True)
class HudState:
    """What the HUD shows on one frame. Forces [N]; ``scale_n`` is the gauge's full scale."""

    label: str
    time_s: float
    tick: int
    phase: str
    attempt: int
    contact_n: float
    peak_n: float
    f_max_n: float
    f_break_n: float  # nan: unknown
    scale_n: float
    decision: Decision | None = None
    outcome: str | None = None
    outcome_ok: bool = False


def phase_kind(phase: str) -> str:
    """LEARNED for the learned skill's ticks; SCRIPTED for everything else (paper section 4)."""
    return "LEARNED" if phase == "learned" else "SCRIPTED"


def _font_px(height: int) -> int:
    return max(8, round(height / 30))


def gauge_box(width: int, height: int) -> Box:
    """Where the force bar is drawn."""
    m, h = round(0.04 * width), max(4, round(0.045 * height))
    y1 = height - round(0.085 * height)
    return Box(m, y1 - h, width - m, y1)


def gauge_x(force_n: float, scale_n: float, box: Box) -> int:
    """The column a force reaches on the bar (the fill covers ``box.x0`` up to it, exclusive)."""
    share = min(max(force_n / scale_n, 0.0), 1.0) if scale_n > 0 and math.isfinite(force_n) else 0.0
    return box.x0 + round(share * (box.x1 - box.x0))


def badge_corner(width: int, height: int) -> tuple[int, int]:
    """The top-left corner of the phase badge (filled LEARNED_RGB or SCRIPTED_RGB)."""
    px = _font_px(height)
    return round(0.04 * width), px + 6 + px // 2


def _badge_h(height: int) -> int:
    return round(1.6 * _font_px(height)) + 8


def card_box(width: int, height: int) -> Box:
    """The decision card's largest extent (its top edge, a border of CARD_BORDER_RGB, is fixed):
    right of centre, below the badge and its line, above the gauge."""
    px = _font_px(height)
    top = badge_corner(width, height)[1] + _badge_h(height) + 3 + px + 6
    return Box(round(0.6 * width), top, width - round(0.04 * width), gauge_box(width, height).y0 - 3 * px)


@lru_cache(maxsize=16)
def _font(px: int) -> ImageFont.FreeTypeFont | ImageFont.ImageFont:
    return ImageFont.load_default(size=px)


def _fit(text: str, font: ImageFont.FreeTypeFont | ImageFont.ImageFont, max_px: float) -> str:
    """``text``, cut with an ellipsis to ``max_px`` wide."""
    if font.getlength(text) <= max_px:
        return text
    while len(text) > 1 and font.getlength(text + "...") > max_px:
        text = text[:-1]
    return text + "..."


def _wrap(text: str, font: ImageFont.FreeTypeFont | ImageFont.ImageFont, max_px: int, lines: int) -> list[str]:
    """``text`` in at most ``lines`` lines of ``max_px``, the last cut if it must be."""
    out: list[str] = []
    for word in text.split():
        if out and font.getlength(out[-1] + " " + word) <= max_px:
            out[-1] += " " + word
        else:
            out.append(word)
    if len(out) > lines:
        out = out[:lines - 1] + [_fit(" ".join(out[lines - 1:]), font, max_px)]
    return [_fit(line, font, max_px) for line in out]


def _draw_gauge(draw: ImageDraw.ImageDraw, s: HudState, w: int, h: int) -> None:
    box, px = gauge_box(w, h), _font_px(h)
    font = _font(px)
    broken = math.isfinite(s.f_break_n) and s.peak_n > s.f_break_n
    draw.rectangle((box.x0, box.y0, box.x1 - 1, box.y1 - 1), fill=GAUGE_BG_RGB)
    fill = BROKEN_RGB if broken and s.contact_n > s.f_break_n else OVER_F_MAX_RGB if s.contact_n > s.f_max_n else FILL_RGB
    end = gauge_x(s.contact_n, s.scale_n, box)
    if end > box.x0:
        draw.rectangle((box.x0, box.y0, end - 1, box.y1 - 1), fill=fill)
    peak = gauge_x(s.peak_n, s.scale_n, box)
    draw.polygon([(peak, box.y0 - 1), (peak - px // 3, box.y0 - px // 2), (peak + px // 3, box.y0 - px // 2)],
                 fill=(220, 220, 220))
    draw.text((box.x0, box.y0 - px // 2 - 2), f"contact {s.contact_n:.2f} N   peak {s.peak_n:.2f} N", fill=(255, 255, 255),
              font=font, anchor="ld")
    x = gauge_x(s.f_max_n, s.scale_n, box)
    draw.rectangle((x - 1, box.y0 - 3, x, box.y1 + 2), fill=F_MAX_RGB)
    draw.text((x, box.y1 + 3), f"F_max {s.f_max_n:.1f}", fill=F_MAX_RGB, font=font, anchor="rt")
    if math.isfinite(s.f_break_n):
        x = gauge_x(s.f_break_n, s.scale_n, box)
        color, wide = (BROKEN_RGB, 2) if broken else (F_BREAK_RGB, 1)
        draw.rectangle((x - wide, box.y0 - 3, x + wide - 1, box.y1 + 2), fill=color)
        text = f"F_break {s.f_break_n:.1f}" + (" EXCEEDED" if broken else " (hidden)")
        draw.text((min(x + 3, w - 2 - round(font.getlength(text))), box.y1 + 3), text, fill=color, font=font, anchor="lt")


def _draw_card(draw: ImageDraw.ImageDraw, d: Decision, w: int, h: int) -> None:
    box, px = card_box(w, h), _font_px(h)
    font = _font(px)
    pad = max(2, px // 3)
    width = box.x1 - box.x0 - 2 * pad
    lines = [_fit(x, font, width) for x in (f"DECISION (attempt {d.attempt})", f"failure: {d.failure}",
                                            f"action: {d.action}", f"backend: {d.backend}")]
    lines += _wrap("signature: " + (d.signature or "(none: a fixed recovery)"), font, width, 4)
    bottom = min(box.y1, box.y0 + 2 * pad + len(lines) * (px + 2))
    draw.rectangle((box.x0, box.y0, box.x1 - 1, bottom), fill=(15, 20, 30), outline=CARD_BORDER_RGB, width=2)
    for k, line in enumerate(lines):
        y = box.y0 + pad + k * (px + 2)
        if y + px > bottom:
            break
        draw.text((box.x0 + pad, y), line, fill=CARD_BORDER_RGB if k == 0 else (235, 235, 235), font=font)


def _draw_outcome(draw: ImageDraw.ImageDraw, s: HudState, w: int, h: int) -> None:
    font = _font(round(1.5 * _font_px(h)))
    text = _fit(s.outcome or "", font, 0.9 * w)
    at = (w // 2, gauge_box(w, h).y0 - 4 * _font_px(h))
    x0, y0, x1, y1 = draw.textbbox(at, text, font=font, anchor="mm")
    color = LEARNED_RGB if s.outcome_ok else BROKEN_RGB if "BROKEN" in text else SCRIPTED_RGB
    draw.rectangle((x0 - 8, y0 - 6, x1 + 8, y1 + 6), fill=color)
    draw.text(at, text, fill=(255, 255, 255), font=font, anchor="mm")


def draw_hud(frame: np.ndarray, s: HudState) -> np.ndarray:
    """``frame`` (h, w, 3) uint8 RGB with the HUD drawn on it; a new array, ``frame`` untouched."""
    if frame.ndim != 3 or frame.shape[2] != 3 or frame.dtype != np.uint8:
        raise RenderError(f"a frame is an (h, w, 3) uint8 RGB array, got {frame.shape} {frame.dtype}")
    h, w = frame.shape[:2]
    px = _font_px(h)
    image = Image.fromarray(frame).convert("RGBA")
    shade = Image.new("RGBA", (w, h), (0, 0, 0, 0))
    bands = ImageDraw.Draw(shade)
    bands.rectangle((0, 0, w, px + 6), fill=(0, 0, 0, 160))
    bands.rectangle((0, gauge_box(w, h).y0 - 2 * px, w, h), fill=(0, 0, 0, 160))
    image = Image.alpha_composite(image, shade).convert("RGB")
    draw = ImageDraw.Draw(image)
    draw.text((4, 3), _fit(s.label, _font(px), w - 8), fill=(255, 255, 255), font=_font(px))
    kind = phase_kind(s.phase)
    big = _font(round(1.6 * px))
    (x0, y0), bh = badge_corner(w, h), _badge_h(h)
    draw.rectangle((x0, y0, x0 + round(big.getlength(kind)) + 11, y0 + bh - 1),
                   fill=LEARNED_RGB if kind == "LEARNED" else SCRIPTED_RGB)
    draw.text((x0 + 6, y0 + bh // 2), kind, fill=(255, 255, 255), font=big, anchor="lm")
    draw.text((x0, y0 + bh + 3), f"phase {s.phase} | attempt {s.attempt} | t {s.time_s:.2f} s | tick {s.tick}",
              fill=(255, 255, 255), font=_font(px), stroke_width=1, stroke_fill=(0, 0, 0))
    _draw_gauge(draw, s, w, h)
    if s.decision is not None:
        _draw_card(draw, s.decision, w, h)
    if s.outcome is not None:
        _draw_outcome(draw, s, w, h)
    return np.array(image)


def gauge_scale_n(episode: Episode) -> float:
    """The gauge's full scale [N]: room above the largest of F_break, F_max and the peak."""
    t = episode.timeline
    top = max(float(np.max(t.f_max_n)), float(np.max(t.peak_n)),
              episode.f_break_n if math.isfinite(episode.f_break_n) else 0.0)
    return max(1.0, 1.15 * top)


def hud_state(episode: Episode, i: int, scale_n: float, *, final: bool = False) -> HudState:
    """The HUD at timeline index ``i``; ``final`` adds the outcome."""
    t = episode.timeline
    tick = int(t.tick[i])
    shown = [d for d in episode.decisions if d.tick <= tick]
    return HudState(label=episode.label.text(), time_s=float(t.time_s[i]), tick=tick, phase=t.phase[i],
                    attempt=int(t.attempt[i]), contact_n=float(t.contact_n[i]), peak_n=float(t.peak_n[i]),
                    f_max_n=float(t.f_max_n[i]), f_break_n=episode.f_break_n, scale_n=scale_n,
                    decision=shown[-1] if shown else None, outcome=episode.outcome if final else None,
                    outcome_ok=episode.outcome_ok)
