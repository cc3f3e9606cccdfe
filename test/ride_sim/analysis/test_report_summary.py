"""The analysis report's layout: a summary first (question, runs, a_w and the ISO 2631-1 verdict,
validity warnings, the key figure), every other figure, then the appendix with the definitions and
the data tables. Bags from the offline writer (no ROS), numbers checked against the bag signals."""

from __future__ import annotations

import html.parser
import re

import numpy as np
import pytest

from ride_sim.analysis import metrics as mt
from ride_sim.core.iso2631 import weight
from ride_sim.analysis.report_summary import APPENDIX_HEADING, SUMMARY_HEADING
from ride_sim.analysis.rundata import load_run
from ride_sim.app.offline_bag import write_offline_bag
from ride_sim.app.report import analyse_bags
from ride_sim.core.runconfig import RunConfig

#: the key figure must be among the first blocks of the page (title, summary heading, question,
#: runs, a_w table, verdict heading and list, warnings heading and list, figure: 10)
FIRST_IMAGE_WITHIN = 12


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    root = tmp_path_factory.mktemp("summary")
    bags = []
    for controller in ("passive", "pid_seed"):
        config = RunConfig(model="quarter_car", road="seed_sine_bump", controller=controller, duration_s=2.0,
                           rate_hz=1000.0)
        bags.append(write_offline_bag(config, root / controller))
    out = root / "out"
    return analyse_bags(bags, out), out, bags


class Blocks(html.parser.HTMLParser):
    """The elements directly under <body>, in order: (tag, text of its headings, has an <img>)."""

    def __init__(self):
        super().__init__()
        self.depth = 0
        self.blocks: list[list] = []

    def handle_starttag(self, tag, attrs):
        if tag in ("meta", "img", "br"):  # void elements
            if tag == "img" and self.blocks and self.depth >= 1:
                self.blocks[-1][2] = True
            return
        if self.depth == 1:
            self.blocks.append([tag, "", False])
        if tag == "body":
            self.depth = 1
            return
        if self.depth >= 1:
            self.depth += 1

    def handle_endtag(self, tag):
        if tag in ("body", "html"):
            return
        if self.depth > 1:
            self.depth -= 1

    def handle_data(self, data):
        if self.depth >= 2 and self.blocks and self.blocks[-1][0] in ("h1", "h2", "h3"):
            self.blocks[-1][1] += data


def test_html_opens_with_the_summary_and_its_key_figure(report):
    result, out, _ = report
    page = (out / "analysis.html").read_text()
    parser = Blocks()
    parser.feed(page)
    blocks = parser.blocks
    headings = [(i, text) for i, (tag, text, _) in enumerate(blocks) if tag == "h2"]
    summary = next(i for i, text in headings if text == SUMMARY_HEADING)
    appendix = next(i for i, text in headings if text == APPENDIX_HEADING)
    first_image = next(i for i, (_, _, img) in enumerate(blocks) if img)
    assert summary < first_image < appendix
    assert first_image < FIRST_IMAGE_WITHIN, blocks[:first_image + 1]
    assert re.search(r'<img src="figures/comfort.png"', page).start() == page.index("<img")  # the key figure
    # the definitions and every data table come after the appendix heading
    after = [text for tag, text, _ in blocks[appendix:] if tag == "h3"]
    assert after[0] == "Definitions"
    for t in result.tables:
        assert t.title in after
    assert page.index("<h3>Body segments</h3>") > page.index(f"<h2>{APPENDIX_HEADING}</h2>")
    # the Markdown follows the same order
    md = result.markdown
    assert md.index(f"## {SUMMARY_HEADING}") < md.index("![") < md.index(f"## {APPENDIX_HEADING}")


def test_summary_states_the_question_the_a_w_the_verdict_and_the_tyre_warning(report):
    result, out, bags = report
    page = (out / "analysis.html").read_text()
    summary = page[page.index(f"<h2>{SUMMARY_HEADING}</h2>"):page.index("<img")]
    assert "quarter_car" in summary and "passive (the reference)" in summary and "pid_seed" in summary
    assert "half-sine bump 50 mm" in summary  # the road as its description says
    for bag in bags:
        run = load_run(bag)
        seat = run.output("seat.z.acc")
        a_w = float(np.sqrt(np.mean(weight(seat, run.rate_hz, "Wk", "auto") ** 2)))  # independent of the analyser
        label = mt.comfort_reaction(a_w)
        assert f"a_w at the seat {a_w:.3g} m/s^2 - {label}" in summary
        total = run.model().static_tyre_load_n("tyre") * (1 + run.output("tyre.load_ratio"))
        n = int(np.count_nonzero(total < 0))
        assert n > 0
        assert f"in tension (total force &lt; 0: it pulls the wheel to the road) for {n / 1000:.3g} s" in summary
    assert "Validity warnings" in summary
