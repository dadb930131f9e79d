"""report.md / report.html rendering: same content, escaping, self-contained HTML."""

import base64

import matplotlib.pyplot as plt
import numpy as np

from cptmarl.reproduction import report


def _png(path):
    plt.imsave(path, np.zeros((4, 4, 3)))
    return path


def test_markdown_and_html_render_the_same_blocks(tmp_path):
    img = _png(tmp_path / "figures_x.png")
    blocks = [
        ("h", 1, "Title"),
        ("p", "a **bold** word and `code`"),
        ("ul", ["one", "two"]),
        ("table", ["a", "b"], [["x|y", "1<br>2"]]),
        ("img", img, "caption"),
        ("pre", "<raw> text"),
    ]
    md = report.render_markdown(blocks, tmp_path)
    assert "# Title" in md and "- one" in md
    assert "| x\\|y | 1<br>2 |" in md  # pipes escaped inside cells
    assert "![caption](figures_x.png)" in md
    htm = report.render_html(blocks)
    assert "<b>bold</b>" in htm and "<code>code</code>" in htm
    assert "<td>1<br>2</td>" in htm
    assert "&lt;raw&gt; text" in htm
    data = base64.b64encode(img.read_bytes()).decode()
    assert f"data:image/png;base64,{data}" in htm
    assert "figures_x.png" not in htm.replace("alt='caption'", "")


def test_inline_html_escapes_tags_but_keeps_breaks():
    assert report._inline_html("<script>") == "&lt;script&gt;"
    assert report._inline_html("a<br>b") == "a<br>b"
