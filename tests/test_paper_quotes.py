"""Every quotation of the paper in the report is verbatim: figure captions and the claims' sentences.

Checked against the paper's text (``../shared/paper/paper.md`` beside the checkout, as the
developers and CI have it), after normalising whitespace and the TeX of the captions
(``$\\pm 10\\%$`` is printed ±10%).
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from study.paper.claims import CLAIMS
from study.report.figures import FIGURES
from study.report.panels import paper_caption

PAPER = Path(__file__).resolve().parents[2] / "shared" / "paper" / "paper.md"


def _normalise(text: str) -> str:
    text = text.replace("$", "").replace("\\pm", "±").replace("\\%", "%")
    text = re.sub(r"±\s+", "±", text)
    return " ".join(text.split())


@pytest.fixture(scope="module")
def paper_text() -> str:
    if not PAPER.exists():
        pytest.skip(f"the paper's text is not beside this checkout ({PAPER})")
    return _normalise(PAPER.read_text(encoding="utf-8"))


def test_normalisation():
    assert _normalise("for $\\pm 10\\%$  Uncertainty.\n(a)") == "for ±10% Uncertainty. (a)"


@pytest.mark.parametrize("figure", sorted(FIGURES))
def test_figure_captions_are_verbatim(paper_text, figure):
    caption = _normalise(paper_caption(FIGURES[figure]))
    assert caption in paper_text, caption


def test_fig9_caption_has_only_the_papers_panels(paper_text):
    caption = paper_caption(FIGURES["fig9"])
    assert "(c) Stern Angle." in caption and "Depth" not in caption


@pytest.mark.parametrize("claim", CLAIMS, ids=[c.id for c in CLAIMS])
def test_claim_quotes_are_verbatim(paper_text, claim):
    assert _normalise(claim.paper) in paper_text, claim.id
