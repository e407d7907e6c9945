"""sphinx-gallery scraper for the PNG files the rooms' plotting code writes.

The thesis runners (``run_chN_example``) and the plotting helpers save their figures as PNG
files and close them, so the matplotlib scraper sees nothing.  A gallery script names its
output folder ``OUT`` (a :class:`pathlib.Path`); after each code block this scraper picks up
every PNG that appeared or changed in ``OUT`` and puts it on the page, in file-name order.
"""

from __future__ import annotations

import shutil
from pathlib import Path

from sphinx_gallery.scrapers import figure_rst

_SEEN: dict[str, float] = {}


def _example_globals(block_vars) -> dict:
    fake = block_vars.get("fake_main")
    if fake is not None:
        return vars(fake)
    return block_vars.get("example_globals") or {}


def png_scraper(block, block_vars, gallery_conf, **kwargs):
    """Copy the new PNGs of the example's ``OUT`` folder into the gallery's image folder."""
    out = _example_globals(block_vars).get("OUT")
    if not isinstance(out, Path) or not out.is_dir():
        return ""
    new = []
    for png in sorted(out.rglob("*.png")):
        key, mtime = str(png.resolve()), png.stat().st_mtime
        if _SEEN.get(key) != mtime:
            _SEEN[key] = mtime
            new.append(png)
    if not new:
        return ""
    it = block_vars["image_path_iterator"]
    paths = []
    for png, dest in zip(new, it):
        shutil.copyfile(png, dest)
        paths.append(dest)
    return figure_rst(paths, gallery_conf["src_dir"])


def reset(gallery_conf, fname):
    """Nothing to reset: the PNG bookkeeping is per file path and modification time."""
    return None
