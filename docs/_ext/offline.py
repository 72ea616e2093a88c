"""Keep the built site offline: math rendered as text instead of by MathJax from a CDN.

Sphinx renders math with MathJax, a script it loads from a CDN, which fails (and logs a console
error) without a network. Docstrings and pages hold few formulas; they are shown as monospace
text, readable as they are written.
"""

from __future__ import annotations

from docutils import nodes


def _inline(self, node: nodes.Element) -> None:
    self.body.append(f'<code class="math">{self.encode(node.astext())}</code>')
    raise nodes.SkipNode


def _block(self, node: nodes.Element) -> None:
    self.body.append(f'<pre class="math">{self.encode(node.astext())}</pre>')
    raise nodes.SkipNode


def setup(app):
    app.add_html_math_renderer("text", (_inline, None), (_block, None))
    return {"parallel_read_safe": True, "parallel_write_safe": True}
