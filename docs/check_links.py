"""Check every link inside the built site: each relative href/src names a file of the site, and each
#fragment an id in that file. Usage: python docs/check_links.py docs/_build/html (exit 1 naming the
broken links)."""

from __future__ import annotations

import sys
from html.parser import HTMLParser
from pathlib import Path
from urllib.parse import unquote, urlsplit


class _Page(HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.links: list[str] = []
        self.ids: set[str] = set()

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        for name in ("id", "name"):
            if a.get(name):
                self.ids.add(a[name])
        for name in ("href", "src"):
            if a.get(name) and not (tag == "link" and a.get("rel") == "preload"):
                self.links.append(a[name])


def broken_links(site: Path) -> list[str]:
    """Every internal link of the HTML files under *site* whose target file or anchor is missing."""
    pages, bad = {}, []
    for path in sorted(site.rglob("*.html")):
        if "_static" in path.relative_to(site).parts:   # the theme's templates, not pages
            continue
        page = _Page()
        page.feed(path.read_text(encoding="utf-8", errors="replace"))
        pages[path.resolve()] = page
    for path, page in pages.items():
        for link in page.links:
            parts = urlsplit(link)
            if parts.scheme or parts.netloc or link.startswith(("mailto:", "javascript:", "data:")):
                continue
            target = path if not parts.path else (path.parent / unquote(parts.path)).resolve()
            if target.is_dir():
                target = target / "index.html"
            if not target.exists():
                bad.append(f"{path.relative_to(site.resolve())}: {link} (no such file)")
            elif parts.fragment and target.suffix == ".html":
                ids = pages[target].ids if target in pages else set()
                if unquote(parts.fragment) not in ids:
                    bad.append(f"{path.relative_to(site.resolve())}: {link} (no such anchor)")
    return bad


def main(argv: list[str]) -> int:
    site = Path(argv[1] if len(argv) > 1 else "docs/_build/html")
    if not (site / "index.html").exists():
        print(f"error: {site} has no index.html (build the docs first: make docs)", file=sys.stderr)
        return 2
    bad = broken_links(site)
    n = sum(1 for p in site.rglob("*.html") if "_static" not in p.relative_to(site).parts)
    for line in bad:
        print(f"broken link: {line}", file=sys.stderr)
    print(f"{n} pages, {'no broken internal links' if not bad else f'{len(bad)} broken internal links'}")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
