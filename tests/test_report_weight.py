"""The report's weight: the committed page stays light, and the page's figure encodings keep their content."""

from __future__ import annotations

import io
import re
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from PIL import Image  # noqa: E402

from study.report.figures import figure_to_png, figure_to_svg  # noqa: E402
from study.report.base import PAGE_CONTENT_WIDTH_PX, PAGE_PNG_COLOURS, page_png, png_figure  # noqa: E402

REPORT = Path(__file__).resolve().parents[1] / "report" / "index.html"
#: The page's budget [bytes]: 2.5 MiB (issue 26).
PAGE_BUDGET = int(2.5 * 2 ** 20)


def _figure():
    t = np.linspace(0.0, 600.0, 1201)
    fig, ax = plt.subplots(figsize=(6.0, 3.0), dpi=240)
    for k in range(4):
        ax.plot(t, np.sin(t / (20.0 + 5 * k)) + 0.01 * k, label=f"curve {k}")
    ax.legend()
    return fig


def test_committed_page_is_within_its_budget():
    assert REPORT.stat().st_size <= PAGE_BUDGET, (REPORT.stat().st_size, PAGE_BUDGET)


def test_page_png_is_smaller_keeps_two_pixels_per_css_pixel_and_is_on_a_palette():
    data = figure_to_png(_figure())             # 1440 px wide: within twice the page's content width
    small, shown = page_png(data)
    assert len(small) < len(data) / 2
    with Image.open(io.BytesIO(data)) as full, Image.open(io.BytesIO(small)) as page:
        assert page.size == full.size
        assert page.mode == "P" and len(page.getcolors(maxcolors=256)) <= PAGE_PNG_COLOURS
        assert shown == full.width // 2 - 4
    wide = plt.figure(figsize=(16.0, 4.0), dpi=240)          # 3840 px: more than the page can show
    wide.add_subplot().plot([0, 1], [0, 1])
    small, shown = page_png(figure_to_png(wide))
    with Image.open(io.BytesIO(small)) as page:
        assert page.width == 2 * PAGE_CONTENT_WIDTH_PX and shown == PAGE_CONTENT_WIDTH_PX - 4
    data = figure_to_png(_figure())
    assert f"max-width:min(100%,{page_png(data)[1]}px)" in png_figure("x", data, "caption")


def test_svg_coordinates_are_cut_to_one_decimal():
    svg = figure_to_svg(_figure())
    # The text of <text> elements (tick labels such as 0.25, when fonts are kept as text) keeps its digits.
    markup = re.sub(r">[^<]*</text>", "></text>", re.sub(r"(<tspan[^>]*>)[^<]*", r"\1", svg))
    assert not re.search(r"\d\.\d\d", markup)
    assert svg.count("<path") > 10 and "curve 3" in svg


def test_benchmark_prints_progress_per_key_on_a_terminal_only():
    from study.benchmark import _measure

    class Terminal(io.StringIO):
        def isatty(self):
            return True

    terminal, pipe = Terminal(), io.StringIO()
    assert _measure({"a_seconds": lambda: 1.5, "b_seconds": lambda: 2.5}, terminal) == {"a_seconds": 1.5,
                                                                                         "b_seconds": 2.5}
    lines = terminal.getvalue().splitlines()
    assert [line.split("] ")[1] for line in lines] == ["1/2 a_seconds ...", "2/2 b_seconds ...", "done"]
    _measure({"a_seconds": lambda: 1.5}, pipe)
    assert pipe.getvalue() == ""
