"""One vocabulary: every MAVLink number lavlink uses comes from the generated dialect.

``lavlink/mavlink/dialects/lavlink_v20.py`` (mavgen's output for ``lavlink.xml`` and common.xml)
defines every enum value and message id as a module-level int. A module that writes
``MAV_CMD_NAV_WAYPOINT = 16`` again keeps a second copy that nothing checks; these tests fail on
such a copy, and check that the enums lavlink wraps (MissionType, MissionResult, PlanState, the
operator codes) hold exactly the dialect's values.
"""

from __future__ import annotations

import ast
from collections.abc import Iterator
from pathlib import Path
from types import ModuleType

import pytest

from lavlink.bridge.core import PlanState
from lavlink.mavlink import dialect
from lavlink.mavlink.items import MissionType
from lavlink.mavlink.result import MissionResult
from lavlink.mavlink import lav_codes as codes

REPO = Path(__file__).resolve().parent.parent
SCANNED = ("lavlink", "sim")
GENERATED = REPO / "lavlink" / "mavlink" / "dialects"
PREFIXES = ("MAV_", "LAV_", "MAVLINK_")


@pytest.fixture(scope="module")
def mav() -> ModuleType:
    return dialect.load()


def _entries(mav: ModuleType, enum: str) -> dict[str, int]:
    """The dialect's entries of ``enum`` (name -> value), without mavgen's ``*_ENUM_END``."""
    return {e.name: value for value, e in mav.enums[enum].items() if not e.name.endswith("_ENUM_END")}


def _is_number(node: ast.AST) -> bool:
    """A literal number: ``16``, ``-1``, ``0x01``, ``1 | 4 | 8`` (not True/False)."""
    if isinstance(node, ast.Constant):
        return isinstance(node.value, (int, float)) and not isinstance(node.value, bool)
    if isinstance(node, ast.UnaryOp):
        return _is_number(node.operand)
    if isinstance(node, ast.BinOp):
        return _is_number(node.left) and _is_number(node.right)
    return False


def _assignments(tree: ast.AST) -> Iterator[tuple[str, ast.AST, int]]:
    """(name, value, line) of every assignment to a plain name, ``A, B = 1, 2`` paired up."""
    for node in ast.walk(tree):
        if isinstance(node, ast.Assign):
            pairs = [(t, node.value) for t in node.targets]
        elif isinstance(node, ast.AnnAssign) and node.value is not None:
            pairs = [(node.target, node.value)]
        else:
            continue
        while pairs:
            target, value = pairs.pop(0)
            if isinstance(target, ast.Name):
                yield target.id, value, node.lineno
            elif (isinstance(target, (ast.Tuple, ast.List)) and isinstance(value, (ast.Tuple, ast.List))
                  and len(target.elts) == len(value.elts)):
                pairs.extend(zip(target.elts, value.elts))


def _sources() -> Iterator[Path]:
    for top in SCANNED:
        for path in sorted((REPO / top).rglob("*.py")):
            if GENERATED not in path.parents:
                yield path


def test_no_module_redeclares_a_mavlink_number(mav: ModuleType) -> None:
    """A MAV_/LAV_/MAVLINK_ name, any other name the dialect defines (MISSION_STATE_ACTIVE,
    ADSB_FLAGS_VALID_COORDS, PROTOCOL_MARKER_V2, ...) or a MSG_X naming message id X must be
    imported from the dialect, never assigned a number."""
    dialect_ints = {k for k, v in vars(mav).items() if k.isupper() and isinstance(v, int) and not isinstance(v, bool)}

    def vocabulary(name: str) -> bool:
        if name.startswith(PREFIXES) or name in dialect_ints:
            return True
        bare = name.removeprefix("MSG_ID_").removeprefix("MSG_") if name.startswith("MSG_") else None
        return bare is not None and f"MAVLINK_MSG_ID_{bare}" in dialect_ints

    found = [f"{path.relative_to(REPO)}:{line}: {name} = {ast.unparse(value)}"
             for path in _sources()
             for name, value, line in _assignments(ast.parse(path.read_text(), str(path)))
             if vocabulary(name) and _is_number(value)]
    assert not found, ("MAVLink numbers declared by hand (import them from "
                       "lavlink.mavlink.dialects.lavlink_v20 instead):\n" + "\n".join(found))


def test_the_scan_sees_a_redeclaration() -> None:
    """The scan itself: the forms a copy takes are all found."""
    tree = ast.parse("MAV_CMD_NAV_WAYPOINT = 16\nA, MAV_RESULT_FAILED = 0, 4\nX: int = -1\n"
                     "class C:\n    LAV_REASON_OTHER = 0xFF\nFLAGS = 1 | 4\nOK = MAV_CMD_NAV_WAYPOINT\n")
    numbers = {name for name, value, _ in _assignments(tree) if _is_number(value)}
    assert numbers == {"MAV_CMD_NAV_WAYPOINT", "A", "MAV_RESULT_FAILED", "X", "LAV_REASON_OTHER", "FLAGS"}


def _class_literals(path: Path, cls: str) -> dict[str, object]:
    """The members of class ``cls`` in ``path`` that are assigned a literal number."""
    tree = ast.parse(path.read_text())
    body = next(n for n in ast.walk(tree) if isinstance(n, ast.ClassDef) and n.name == cls).body
    return {name: ast.literal_eval(value) for node in body if isinstance(node, (ast.Assign, ast.AnnAssign))
            for name, value, _ in _assignments(node) if _is_number(value)}


def test_wrapped_enums_are_defined_from_the_dialect_not_copied() -> None:
    """Only the values that never travel on the wire are written as numbers in these classes."""
    assert _class_literals(REPO / "lavlink/mavlink/items.py", "MissionType") == {}
    assert _class_literals(REPO / "lavlink/mavlink/result.py", "MissionResult") == {
        "TIMEOUT": 100, "CANCELLED": 101, "PROTOCOL_ERROR": 102, "NO_ITEMS": 103, "BUSY": 104, "REFUSED": 105}
    assert _class_literals(REPO / "lavlink/bridge/core.py", "PlanState") == {"SUPERSEDED": -1}


def test_mission_type_is_mav_mission_type(mav: ModuleType) -> None:
    wire = _entries(mav, "MAV_MISSION_TYPE")
    assert {f"MAV_MISSION_TYPE_{m.name}": int(m) for m in MissionType} == \
        {k: v for k, v in wire.items() if k != "MAV_MISSION_TYPE_ALL"}       # ALL only clears, it is no plan


def test_mission_result_is_mav_mission_result_plus_local_outcomes(mav: ModuleType) -> None:
    wire = _entries(mav, "MAV_MISSION_RESULT")
    members = {f"MAV_MISSION_{r.name}": int(r) for r in MissionResult if f"MAV_MISSION_{r.name}" in wire}
    assert members == wire
    local = [r for r in MissionResult if f"MAV_MISSION_{r.name}" not in wire]
    assert local and all(int(r) >= 100 > max(wire.values()) for r in local)
    assert MissionResult.from_ack(mav.MAV_MISSION_INVALID_SEQUENCE) is MissionResult.INVALID_SEQUENCE
    assert MissionResult.from_ack(int(MissionResult.TIMEOUT)) is MissionResult.PROTOCOL_ERROR


def test_plan_state_is_lav_plan_state(mav: ModuleType) -> None:
    wire = _entries(mav, "LAV_PLAN_STATE")
    assert {f"LAV_PLAN_STATE_{n.upper()}": getattr(PlanState, n.upper()) for n in PlanState.NAMES} == wire
    assert PlanState.NAMES == tuple(name.removeprefix("LAV_PLAN_STATE_").lower()
                                    for name, _ in sorted(wire.items(), key=lambda kv: kv[1]))
    assert PlanState.ACTIVE == mav.LAV_PLAN_STATE_ACTIVE and PlanState.name(PlanState.HOLDING) == "holding"
    assert PlanState.SUPERSEDED == -1 and PlanState.name(PlanState.SUPERSEDED) == "superseded"
    assert PlanState.SUPERSEDED not in wire.values()      # never on the wire
    assert codes.PLAN_STATES == PlanState.NAMES


@pytest.mark.parametrize(("enum", "table", "prefix"), [
    ("LAV_CYCLE_KIND", codes.KIND_NAMES, "LAV_CYCLE_KIND_"),
    ("LAV_THREAT_SOURCE", codes.SOURCE_NAMES, "LAV_THREAT_SOURCE_"),
    ("LAV_COUNTER_GROUP", codes.GROUP_NAMES, "LAV_COUNTER_GROUP_"),
])
def test_operator_name_tables_follow_the_dialect(mav: ModuleType, enum: str, table: tuple[str, ...],
                                                 prefix: str) -> None:
    """The names the operator's tools print, indexed by the wire value."""
    wire = _entries(mav, enum)
    assert sorted(wire.values()) == list(range(len(table)))
    assert table == tuple(name.removeprefix(prefix).lower().replace("_", " ")
                          for name, _ in sorted(wire.items(), key=lambda kv: kv[1]))


def test_operator_codes_are_the_dialect_values(mav: ModuleType) -> None:
    assert (codes.ADD_OR_UPDATE, codes.REMOVE, codes.CLEAR_ALL, codes.MOVE) == (
        mav.LAV_THREAT_ACTION_ADD_OR_UPDATE, mav.LAV_THREAT_ACTION_REMOVE, mav.LAV_THREAT_ACTION_CLEAR_ALL,
        mav.LAV_THREAT_ACTION_MOVE)
    assert (codes.ACCEPTED, codes.REJECTED) == (mav.LAV_RESULT_ACCEPTED, mav.LAV_RESULT_REJECTED)
    assert (codes.MSG_LAV_THREAT, codes.MSG_LAV_TARGET) == (mav.MAVLINK_MSG_ID_LAV_THREAT, mav.MAVLINK_MSG_ID_LAV_TARGET)
    reasons = _entries(mav, "LAV_REASON")
    assert {f"LAV_REASON_{name}": code for code, name in codes.REASON_NAMES.items()} == reasons
    assert set(codes.REASON_CODES.values()) <= set(reasons.values()) - {codes.REASON_NONE, codes.REASON_OTHER}
    # lavlink's own sentinels are not values of the fields' enums
    assert codes.NO_UPLOAD not in _entries(mav, "MAV_MISSION_RESULT").values()
    assert codes.AUTOPILOT_UNKNOWN not in _entries(mav, "MAV_AUTOPILOT").values()


def test_planning_code_never_imports_mavlink() -> None:
    """lavlink.plan is pure planning: the vocabulary must not creep into it."""
    found = []
    for path in sorted((REPO / "lavlink" / "plan").rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                     else [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
            found += [f"{path.relative_to(REPO)}: {n}" for n in names
                      if n.startswith(("pymavlink", "lavlink.mavlink", "lavlink.operator", "lavlink.bridge"))]
    assert not found, found
