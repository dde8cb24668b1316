"""Server-side inline SVG plots: no JavaScript, no external service, a few kB each.

Every function takes plain numbers (already computed by the evaluator and stored with the
results) and returns one ``<svg>`` element with a ``<title>``/``<desc>`` for screen readers.
Only presentation attributes (``fill``, ``stroke``) are used, never ``style=``, so the pages'
Content-Security-Policy needs no ``'unsafe-inline'``. Colours come from CSS classes in
``static/style.css``; missing values (None / NaN) are left out of a plot, never drawn as 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from html import escape

WIDTH, HEIGHT = 560, 320
MARGIN_LEFT, MARGIN_RIGHT, MARGIN_TOP, MARGIN_BOTTOM = 56, 16, 30, 44


@dataclass(frozen=True)
class Point:
    """One submission in a scatter plot."""

    label: str
    x: float
    y: float
    baseline: bool = False
    href: str = ""


@dataclass(frozen=True)
class Series:
    """One curve: ``ys[i]`` at ``xs[i]``; ``marker`` is the index to highlight (best value) or -1."""

    label: str
    xs: tuple[float, ...]
    ys: tuple[float, ...]
    marker: int = -1


@dataclass(frozen=True)
class Bar:
    label: str
    value: float
    href: str = ""


def finite(value) -> bool:
    return value is not None and isinstance(value, (int, float)) and math.isfinite(value)


def nice_ticks(low: float, high: float, count: int = 5) -> list[float]:
    """Round tick values covering [low, high]: step = 1, 2 or 5 x 10^k, about ``count`` ticks."""
    if not (math.isfinite(low) and math.isfinite(high)) or high <= low:
        high = low + 1.0
    raw = (high - low) / max(count, 1)
    magnitude = 10 ** math.floor(math.log10(raw))
    step = next(m * magnitude for m in (1, 2, 5, 10) if m * magnitude >= raw)
    first, last = math.floor(low / step + 1e-9), math.ceil(high / step - 1e-9)
    return [round(i * step, 10) for i in range(first, last + 1)]


def _fmt(value: float) -> str:
    return f"{value:.0f}" if abs(value - round(value)) < 1e-9 else f"{value:g}"


class _Frame:
    """Linear mapping from data to pixel coordinates inside the plot margins."""

    def __init__(self, xs: list[float], ys: list[float], *, x_range=None, y_range=None):
        self.xticks = nice_ticks(*(x_range or _padded(xs)))
        self.yticks = nice_ticks(*(y_range or _padded(ys)))
        self.x0, self.x1 = self.xticks[0], self.xticks[-1]
        self.y0, self.y1 = self.yticks[0], self.yticks[-1]

    def px(self, x: float) -> float:
        span = (self.x1 - self.x0) or 1.0
        return MARGIN_LEFT + (x - self.x0) / span * (WIDTH - MARGIN_LEFT - MARGIN_RIGHT)

    def py(self, y: float) -> float:
        span = (self.y1 - self.y0) or 1.0
        return HEIGHT - MARGIN_BOTTOM - (y - self.y0) / span * (HEIGHT - MARGIN_TOP - MARGIN_BOTTOM)

    def axes(self, x_label: str, y_label: str) -> list[str]:
        out = ['<g class="axis">']
        for t in self.xticks:
            x = self.px(t)
            out.append(f'<line class="grid" x1="{x:.1f}" y1="{MARGIN_TOP}" x2="{x:.1f}" y2="{HEIGHT - MARGIN_BOTTOM}"/>')
            out.append(f'<text x="{x:.1f}" y="{HEIGHT - MARGIN_BOTTOM + 16}" text-anchor="middle">{_fmt(t)}</text>')
        for t in self.yticks:
            y = self.py(t)
            out.append(f'<line class="grid" x1="{MARGIN_LEFT}" y1="{y:.1f}" x2="{WIDTH - MARGIN_RIGHT}" y2="{y:.1f}"/>')
            out.append(f'<text x="{MARGIN_LEFT - 6}" y="{y + 4:.1f}" text-anchor="end">{_fmt(t)}</text>')
        out.append(f'<text class="label" x="{(MARGIN_LEFT + WIDTH - MARGIN_RIGHT) / 2:.1f}" y="{HEIGHT - 8}" '
                   f'text-anchor="middle">{escape(x_label)}</text>')
        out.append(f'<text class="label" x="14" y="{(MARGIN_TOP + HEIGHT - MARGIN_BOTTOM) / 2:.1f}" text-anchor="middle" '
                   f'transform="rotate(-90 14 {(MARGIN_TOP + HEIGHT - MARGIN_BOTTOM) / 2:.1f})">{escape(y_label)}</text>')
        out.append("</g>")
        return out


def _padded(values: list[float]) -> tuple[float, float]:
    low, high = min(values), max(values)
    pad = max((high - low) * 0.05, 1.0)
    return low - pad, high + pad


def _svg(kind: str, title: str, desc: str, body: list[str], height: int = HEIGHT) -> str:
    return (f'<svg class="plot plot-{kind}" role="img" viewBox="0 0 {WIDTH} {height}" width="{WIDTH}" '
            f'height="{height}" xmlns="http://www.w3.org/2000/svg" data-plot="{kind}">'
            f"<title>{escape(title)}</title><desc>{escape(desc)}</desc>"
            f'<text class="heading" x="8" y="16">{escape(title)}</text>{"".join(body)}</svg>')


def empty_plot(kind: str, title: str, reason: str) -> str:
    """A plot without data says so (the page stays honest and the layout stable)."""
    return _svg(kind, title, reason, [f'<text class="empty" x="{WIDTH / 2}" y="{HEIGHT / 2}" text-anchor="middle">'
                                      f'{escape(reason)}</text>'])


LEGEND_POINTS = 20  # scatter points numbered and listed under the plot; the rest have hover titles only
LEGEND_CHARS = 64  # a longer method (team) label is cut in the legend (the hover title keeps it whole)


def _cut(label: str, limit: int = LEGEND_CHARS) -> str:
    return label if len(label) <= limit else label[:limit - 1] + "…"


def scatter(points: list[Point], *, title: str, x_label: str, y_label: str) -> str:
    """Submissions as dots at (x, y); baselines drawn as squares; each dot links to its page and
    has a hover title. The first ``LEGEND_POINTS`` (in the given order: the board's) are numbered
    on the plot and named in a legend below it."""
    shown = [p for p in points if finite(p.x) and finite(p.y)]
    if not shown:
        return empty_plot("scatter", title, "no submission has both numbers yet")
    frame = _Frame([p.x for p in shown], [p.y for p in shown])
    body = frame.axes(x_label, y_label)
    body.append('<g class="marks">')
    for index, p in enumerate(shown):
        x, y = frame.px(p.x), frame.py(p.y)
        tip = f"<title>{escape(p.label)}: {escape(x_label)} {p.x:.1f}, {escape(y_label)} {p.y:.1f}</title>"
        mark = (f'<rect class="mark baseline" x="{x - 4:.1f}" y="{y - 4:.1f}" width="8" height="8">{tip}</rect>'
                if p.baseline else f'<circle class="mark" cx="{x:.1f}" cy="{y:.1f}" r="4">{tip}</circle>')
        if index < LEGEND_POINTS:
            mark += f'<text class="point-label" x="{x + 6:.1f}" y="{y - 5:.1f}">{index + 1}</text>'
        body.append(f'<a href="{escape(p.href)}">{mark}</a>' if p.href else mark)
    body.append("</g>")
    listed = shown[:LEGEND_POINTS]
    body.append('<g class="legend">')
    for index, p in enumerate(listed):
        ly = HEIGHT + 14 + 16 * index
        shape = "square (baseline)" if p.baseline else ""
        entry = f"{index + 1}. {_cut(p.label)}: {p.x:.1f}, {p.y:.1f}" + (f" – {shape}" if shape else "")
        body.append(f'<text class="legend-entry" x="{MARGIN_LEFT}" y="{ly}">{escape(entry)}</text>')
    extra = len(shown) - len(listed)
    if extra:
        body.append(f'<text class="legend-entry" x="{MARGIN_LEFT}" y="{HEIGHT + 14 + 16 * len(listed)}">'
                    f'{extra} more without a number; hover a point for its name</text>')
    body.append("</g>")
    height = HEIGHT + 16 * (len(listed) + (1 if extra else 0)) + 8
    return _svg("scatter", title, f"{len(shown)} submissions; {x_label} on x, {y_label} on y; squares are baselines; "
                f"numbered points are listed under the plot.", body, height=height)


def curves(series: list[Series], *, title: str, x_label: str, y_label: str) -> str:
    """Polylines over a shared x axis, with the highlighted point of each series as a dot and a legend."""
    drawn = [s for s in series if any(finite(v) for v in s.ys)]
    if not drawn:
        return empty_plot("curves", title, "no curve data in the stored results")
    xs = [x for s in drawn for x, y in zip(s.xs, s.ys) if finite(y)]
    ys = [y for s in drawn for y in s.ys if finite(y)]
    frame = _Frame(xs, ys, x_range=(min(xs), max(xs)))  # thresholds: the sweep's own range, unpadded
    legend_height = 16 * len(drawn)
    body = frame.axes(x_label, y_label)
    for index, s in enumerate(drawn):
        points = " ".join(f"{frame.px(x):.1f},{frame.py(y):.1f}" for x, y in zip(s.xs, s.ys) if finite(y))
        css = f"series s{index % 8}"
        body.append(f'<polyline class="{css}" fill="none" points="{points}"><title>{escape(s.label)}</title></polyline>')
        if 0 <= s.marker < len(s.ys) and finite(s.ys[s.marker]):
            mx, my = frame.px(s.xs[s.marker]), frame.py(s.ys[s.marker])
            body.append(f'<circle class="{css} best" cx="{mx:.1f}" cy="{my:.1f}" r="4">'
                        f'<title>{escape(s.label)}: best {y_label} {s.ys[s.marker]:.1f} at {x_label} '
                        f'{s.xs[s.marker]:g}</title></circle>')
        ly = HEIGHT + 14 + 16 * index
        body.append(f'<line class="{css}" x1="{MARGIN_LEFT}" y1="{ly - 4}" x2="{MARGIN_LEFT + 20}" y2="{ly - 4}"/>'
                    f'<text x="{MARGIN_LEFT + 26}" y="{ly}">{escape(s.label)}</text>')
    return _svg("curves", title, f"{len(drawn)} curves of {y_label} against {x_label}; dots mark each curve's best.",
                body, height=HEIGHT + legend_height + 8)


def bars(items: list[Bar], *, title: str, value_label: str, kind: str = "bars") -> str:
    """Horizontal bars in the given order, labelled with their values; missing values are listed as n/a."""
    if not items:
        return empty_plot(kind, title, "nothing to show yet")
    values = [b.value for b in items if finite(b.value)]
    low = min(0.0, min(values)) if values else 0.0
    high = max(values) if values else 1.0
    ticks = nice_ticks(low, high if high > low else low + 1.0)
    row, label_width = 18, 150
    height = MARGIN_TOP + row * len(items) + MARGIN_BOTTOM
    left, right = label_width, WIDTH - 48

    def px(v: float) -> float:
        return left + (v - ticks[0]) / ((ticks[-1] - ticks[0]) or 1.0) * (right - left)

    body = ['<g class="axis">']
    for t in ticks:
        body.append(f'<line class="grid" x1="{px(t):.1f}" y1="{MARGIN_TOP}" x2="{px(t):.1f}" '
                    f'y2="{height - MARGIN_BOTTOM}"/><text x="{px(t):.1f}" y="{height - MARGIN_BOTTOM + 16}" '
                    f'text-anchor="middle">{_fmt(t)}</text>')
    body.append(f'<text class="label" x="{(left + right) / 2:.1f}" y="{height - 8}" text-anchor="middle">'
                f'{escape(value_label)}</text></g><g class="marks">')
    for i, b in enumerate(items):
        y = MARGIN_TOP + i * row
        label = f'<text x="{left - 6}" y="{y + 13}" text-anchor="end">{escape(b.label)}</text>'
        body.append(f'<a href="{escape(b.href)}">{label}</a>' if b.href else label)
        if finite(b.value):
            x0, x1 = px(min(0.0, b.value)), px(max(0.0, b.value))
            body.append(f'<rect class="bar" x="{x0:.1f}" y="{y + 3}" width="{max(x1 - x0, 1.0):.1f}" height="{row - 6}">'
                        f'<title>{escape(b.label)}: {b.value:.1f}</title></rect>'
                        f'<text x="{x1 + 4:.1f}" y="{y + 13}">{b.value:.1f}</text>')
        else:
            body.append(f'<text x="{left + 4}" y="{y + 13}">n/a</text>')
    body.append("</g>")
    return _svg(kind, title, f"{len(items)} bars of {value_label}.", body, height=height)
