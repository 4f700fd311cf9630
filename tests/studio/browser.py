"""The headless browser of the studio tests (imported by name): Debian's chromium driven by Playwright, never
a downloaded browser. Without it the browser tests skip locally and FAIL in CI (``CI`` set): `.ci/run`
installs it."""
from __future__ import annotations

import os
import shutil

import pytest

#: flags that work in containers without a GPU (software WebGL through SwiftShader)
CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                  "--disable-background-networking", "--disable-component-update", "--disable-sync"]


def chromium_path() -> str:
    """The system chromium, or skip (locally) / fail (in CI) with the reason."""
    found = os.environ.get("PUPPET_CHROMIUM") or shutil.which("chromium") or shutil.which("chromium-browser")
    why = None
    if not found:
        why = "no chromium on PATH (apt-get install -y chromium chromium-driver)"
    else:
        try:
            import playwright.sync_api  # noqa: F401
        except ImportError:
            why = "python playwright is not installed (pip install -e '.[test]')"
    if why:
        if os.environ.get("CI"):
            pytest.fail(f"the studio's browser tests need a browser in CI: {why}")
        pytest.skip(why)
    return str(found)


def slider(page, label: str):
    """The slider widget labelled ``label`` on a studio page."""
    lab = page.locator("label", has_text=label).first
    target = lab.get_attribute("for")
    return page.locator(f'[id="{target}"]').locator('xpath=descendant-or-self::*[@role="slider"]').first


def number_box(page, label: str):
    """The number box beside the slider labelled ``label``."""
    lab = page.locator("label", has_text=label).first
    target = lab.get_attribute("for")
    return page.locator(f'[id="{target}"]').locator("xpath=ancestor::*[.//input[not(@type=\"hidden\")]][1]"
                                                    "//input[not(@type=\"hidden\")]").first
