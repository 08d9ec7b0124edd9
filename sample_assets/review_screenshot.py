"""The README's picture of the review page: the sample batch's page, as Debian's chromium shows it.

Runs ``pikupiku-usd batch`` on the two sample files with ``--review`` into a temporary folder,
opens its ``index.html`` from ``file://`` in headless chromium (Playwright, ``/usr/bin/chromium``;
no browser is downloaded), and saves the page as a palette PNG (small enough to commit).

Run: ``python sample_assets/review_screenshot.py [OUT.png]`` (default: ``sample_assets/review_page.png``).
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
CHROMIUM = "/usr/bin/chromium"


def main() -> int:
    out = Path(sys.argv[1]) if len(sys.argv) > 1 else HERE / "review_page.png"
    from PIL import Image
    from playwright.sync_api import sync_playwright

    with tempfile.TemporaryDirectory(prefix="review-screenshot-") as tmp:
        root = Path(tmp)
        # the same paths on every run, relative to the working folder, so the page says what a user's would
        for name in ("blocked_emotions.usda", "blocked_emotions.glb"):
            (root / "sample_assets").mkdir(exist_ok=True)
            (root / "sample_assets" / name).symlink_to(HERE / name)
        argv = [sys.executable, "-c", "import sys; from pikupiku_usd.cli import main; sys.exit(main())",
                "batch", "sample_assets/blocked_emotions.usda", "sample_assets/blocked_emotions.glb",
                "--out-dir", "out/batch", "--map", str(HERE / "facs_map.yaml"), "--review", "out/review", "-q"]
        subprocess.run(argv, cwd=root, check=True)
        with sync_playwright() as playwright:
            browser = playwright.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"])
            page = browser.new_page(viewport={"width": 1440, "height": 300})
            page.goto((root / "out" / "review" / "index.html").as_uri())
            page.wait_for_load_state("load")
            page.screenshot(path=str(root / "page.png"), full_page=True)
            browser.close()
        image = Image.open(root / "page.png").convert("RGB").quantize(colors=64)
        image.save(out, optimize=True)
    print(f"{out}: {out.stat().st_size} bytes")
    return 0


if __name__ == "__main__":
    sys.exit(main())
