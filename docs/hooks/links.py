"""mkdocs hook: the docs name each other in prose as ``docs/<page>.md`` (readable as plain text
and on a code host); on the site each such name becomes a link to the page (with its
``#anchor``, if any), also when it is inline code (`` `docs/model.md` ``); fenced code blocks
are left as they are; a name of a page that does not exist is left as text and
reported (strict builds fail on it). The docstrings' Sphinx roles (``:func:`dcmg.simulate```)
are shown as plain code."""

from __future__ import annotations

import logging
import posixpath
import re

log = logging.getLogger("mkdocs.hooks.links")

_FENCE = re.compile(r"^(\s*)(```|~~~).*?^\1\2[^\n]*$", re.S | re.M)
_CODE = re.compile(r"`[^`\n]+`")
_NAME = re.compile(r"(?<![\w/.\[(])docs/([\w-]+(?:/[\w-]+)*\.md)(#[\w-]+)?")


def _link(text: str, page, pages: set[str]) -> str:
    here = posixpath.dirname(page.file.src_uri)

    def sub(m):
        target = m.group(1)
        if target not in pages:
            log.warning("%s: names docs/%s, which is not a page of the site", page.file.src_uri,
                        target)
            return m.group(0)
        anchor = m.group(2) or ""
        return f"[docs/{target}{anchor}]({posixpath.relpath(target, here or '.')}{anchor})"

    out, last = [], 0
    for c in _CODE.finditer(text):
        out.append(_NAME.sub(sub, text[last:c.start()]))
        inner = c.group(0)
        m = _NAME.fullmatch(inner[1:-1])
        out.append(sub(m).replace("[docs/", "[`docs/").replace("](", "`](", 1)
                   if m and m.group(1) in pages else inner)
        last = c.end()
    out.append(_NAME.sub(sub, text[last:]))
    return "".join(out)


def on_page_markdown(markdown, page, config, files):
    pages = {f.src_uri for f in files if f.src_uri.endswith(".md")}
    out, last = [], 0
    for m in _FENCE.finditer(markdown):
        out.append(_link(markdown[last:m.start()], page, pages))
        out.append(m.group(0))
        last = m.end()
    out.append(_link(markdown[last:], page, pages))
    return "".join(out)


#: the Sphinx roles the docstrings use (``:func:`x```): plain code on the site
_ROLE = re.compile(r":(?:func|class|meth|attr|data|mod|exc|obj):(?=<code>)")


def on_page_content(html, page, config, files):
    return _ROLE.sub("", html)
