"""The preview's speed figures: recompute time per character change, page frame rate with the
shared ICT FaceKit head in headless Chromium, a bare-WebGL baseline, and screenshots.
A thin entry point for `winded.preview.bench` (which the package ships, so the figures can be
measured on an installed copy too).

    python bench/preview.py recompute | fps [--seconds 10] | baseline | screenshots --out docs/img
    python bench/preview.py live [--seconds 75] [--screenshot docs/img/preview_live.png]
"""
import sys
from pathlib import Path

from winded.preview.bench import main

if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from conditions import run

    run(main)
