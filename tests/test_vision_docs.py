"""docs/vision.md's copy of the camera.json schema is the one the loader validates against."""

from __future__ import annotations

import json
import re
from pathlib import Path

from hilrt.runtime.rgbd import camera_json_schema

DOC = Path(__file__).resolve().parent.parent / "docs" / "vision.md"


def test_the_documented_schema_is_the_loaders():
    text = DOC.read_text()
    block = re.search(r"## camera\.json schema.*?```json\n(.*?)```", text, re.S)
    assert block is not None, "docs/vision.md lost its camera.json schema block"
    assert json.loads(block.group(1)) == camera_json_schema()
