"""Firmware kinds are typed and asked of the capability table, never compared as strings.

Issue 16, item 2: a new firmware is one more row of ``quadgs.protocol.firmwares.TABLE``. That
holds only while no code names a firmware to decide what it can do, and while every value that
holds a firmware name says which kind of name it is.
"""

from __future__ import annotations

import ast
from pathlib import Path

from quadgs.protocol.firmwares import TABLE

PACKAGE = Path(__file__).resolve().parents[1] / "quadgs"
#: The annotations a value called ``firmware`` may have: ``protocol.firmwares``'s aliases and
#: table row, or the firmware's parameters (``simulator.params.FirmwareParams``).
FIRMWARE_TYPES = {"FirmwareName", "WireFirmware", "ReportedFirmware", "Firmware", "FirmwareParams"}


def _sources() -> list[tuple[Path, ast.Module]]:
    return [(p, ast.parse(p.read_text(), str(p))) for p in sorted(PACKAGE.rglob("*.py"))]


def _annotation_name(node: ast.expr | None) -> str:
    if node is None:
        return ""
    return ast.unparse(node).split("|")[0].strip()


def test_every_firmware_value_is_annotated_with_a_firmware_type():
    loose = []
    for path, tree in _sources():
        for node in ast.walk(tree):
            parameter = isinstance(node, ast.arg) and node.arg == "firmware"
            field = (
                isinstance(node, ast.AnnAssign)
                and isinstance(node.target, ast.Name)
                and node.target.id == "firmware"
            )
            if not (parameter or field):
                continue
            kind = _annotation_name(node.annotation)
            if kind not in FIRMWARE_TYPES:
                loose.append(f"{path.relative_to(PACKAGE)}:{node.lineno} firmware: {kind}")
    assert not loose, "annotate these with a firmware type:\n" + "\n".join(loose)


def test_no_code_compares_a_firmware_with_a_name():
    names = set(TABLE)
    compares = []
    for path, tree in _sources():
        if path.name == "firmwares.py":
            continue
        for node in ast.walk(tree):
            if not isinstance(node, ast.Compare):
                continue
            sides = [node.left, *node.comparators]
            named = any(isinstance(s, ast.Constant) and s.value in names for s in sides)
            about_firmware = any("firmware" in ast.unparse(s) for s in sides)
            if named and about_firmware:
                compares.append(f"{path.relative_to(PACKAGE)}:{node.lineno} {ast.unparse(node)}")
    assert not compares, "ask capabilities() instead:\n" + "\n".join(compares)
