"""The two-phase chain-of-thought protocol (paper, "Collaboratively Collecting Data through LLM
and VLM"): the messages of one exchange per scene, the answer schema, and its validation.

One request carries both phases: the task introduction and the answer format (system), one
hand-written in-context example for the scenario and handedness (a user/assistant pair), then
the user information, every item as JSON with its box and category, the phase 1 question (the
detailed functional requirements) and the phase 2 question (the types and quantities needed,
the redundant items deleted, the rest repositioned at coordinate level). The answer is one
compact JSON object, fixed by `LayoutAnswer`. Every answer is parsed as data (fences stripped,
`json.loads`, pydantic) and checked against the items it answers; nothing is ever evaluated.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass
from typing import Any, Literal, Mapping, Sequence

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from lvdiffusor.domains import Domain
from lvdiffusor.errors import LvdError
from lvdiffusor.geometry import footprints
from lvdiffusor.names import DINNER, LAYOUT, LLM_TASKS, OFFICE, ORDER, REFINE
from lvdiffusor.scene import SceneObject

Task = Literal[REFINE, LAYOUT]
TASKS = LLM_TASKS

# Coordinates and sizes travel with 0.1 mm resolution: finer digits are noise to a model.
DIGITS = 4
# Yaws travel in degrees (a model reads 90 more surely than 1.5708), to 0.1 degree.
YAW_DIGITS = 1
# The protocol's version, in every cache entry: 2 gave every object a yaw. A cache of an older
# version misses whole (its requests' text differs), and a replay says so.
PROTOCOL = 2
# A size may differ from the item's by rounding only.
SIZE_TOLERANCE = 1e-3
# A box may poke out of the workspace by rounding only.
WORKSPACE_TOLERANCE = 1e-4

# Items a request may carry: a scene has at most about ten objects, and the reasoner's time
# grows faster than linearly with them (0.1 s for a layout of 32 on one CPU core).
MAX_ITEMS = 32

SCENARIO_WORDS = {DINNER: "dinner table place setting", OFFICE: "office desk"}
# Fences are found with str.find and these anchored, linear patterns: a lazy `(.*?)` between
# fences is quadratic on text with many unterminated ones (a 200 KB request took 33 s).
_ITEMS_OPEN, _ITEMS_CLOSE = "```json", "\n```"
_SPACE = re.compile(r"\s*")
_FENCE_TAG = re.compile(r"[A-Za-z0-9_-]*\s*")


class AnswerError(ValueError):
    """An answer that breaks the schema or the layout checks; the message is re-asked as is."""


class ProtocolError(LvdError, ValueError):
    """A request that the protocol cannot read (no items block, unknown scenario)."""


class _Answer(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


class KeptItem(_Answer):
    id: int = Field(ge=0)
    category: str
    width: float
    height: float
    x: float
    y: float
    # Degrees, counter-clockwise from the table's +x. The schema sent to a model requires it
    # (answer_schema); an answer without it (a model that ignores the schema, a cache entry of
    # protocol 1) reads as 0, as a missing yaw does everywhere.
    yaw_deg: float = Field(default=0.0, ge=-360.0, le=360.0)

    @property
    def yaw(self) -> float:
        """The yaw in radians (the scene model's unit)."""
        return math.radians(self.yaw_deg)


class RemovedItem(_Answer):
    id: int = Field(ge=0)
    reason: str


class LayoutAnswer(_Answer):
    """The answer to both phases: requirements (phase 1), kept and removed items (phase 2)."""

    requirements: str
    objects: list[KeptItem]
    removed: list[RemovedItem]
    # Not None when no functional layout can be made from these items (the reason why).
    rejection: str | None


def answer_schema() -> dict[str, Any]:
    """Returns the JSON schema of LayoutAnswer, in the strict form structured outputs accept:
    every property required, no defaults."""
    schema = LayoutAnswer.model_json_schema()
    for block in [schema, *schema.get("$defs", {}).values()]:
        if "properties" in block:
            block["required"] = list(block["properties"])
            for prop in block["properties"].values():
                prop.pop("default", None)
    return schema


class _BlockModel(BaseModel):
    # Strict: a request is data from outside; "0.2" is not a width, nor true a coordinate.
    model_config = ConfigDict(extra="allow", strict=True, allow_inf_nan=False)


class _BlockItem(_BlockModel):
    id: int | None = Field(default=None, ge=0)
    category: str
    width: float | None = Field(default=None, gt=0)
    height: float | None = Field(default=None, gt=0)
    x: float | None = None
    y: float | None = None
    confidence: float | None = Field(default=None, ge=0, le=1)
    yaw_deg: float | None = Field(default=None, ge=-360, le=360)


class _BlockUser(_BlockModel):
    handedness: Literal["left", "right"]


class _BlockWorkspace(_BlockModel):
    # metres: a table or a desk, not a field
    width: float = Field(gt=0, le=100)
    height: float = Field(gt=0, le=100)


class _Block(_BlockModel):
    """The items block of a request, as `items_block` writes it."""

    task: Literal[LLM_TASKS]
    scenario: str
    user: _BlockUser
    workspace: _BlockWorkspace
    vocabulary: list[str]
    items: list[_BlockItem]


# What each task needs of every item beyond its category.
_ITEM_FIELDS = {REFINE: ("width", "height", "x", "y"), LAYOUT: ("width", "height"), ORDER: ()}


@dataclass(frozen=True)
class Request:
    """What a request's items block says: the task, who it is for, and the items."""

    task: Task
    scenario: str
    handedness: Literal["left", "right"]
    workspace: tuple[float, float]
    vocabulary: list[str]
    items: list[dict[str, Any]]

    def item_objects(self) -> list[SceneObject]:
        """Returns the items as SceneObjects (x, y NaN when the task gives no positions)."""
        return [
            SceneObject(
                str(it["category"]),
                float(it["width"]),
                float(it["height"]),
                float(it.get("x", math.nan)),
                float(it.get("y", math.nan)),
                float(it.get("confidence", 1.0)),
                math.radians(float(it.get("yaw_deg", 0.0))),
            )
            for it in self.items
        ]


def _r(v: float) -> float:
    return round(float(v), DIGITS)


def yaw_degrees(yaw: float) -> float:
    """Returns a yaw (radians) as the protocol's degrees, in [-180, 180), to YAW_DIGITS."""
    deg = round(math.degrees(math.remainder(float(yaw), 2.0 * math.pi)), YAW_DIGITS)
    return -180.0 if deg >= 180.0 else deg + 0.0  # + 0.0: no -0.0 in the JSON


def items_block(task: Task, domain: Domain, objects: Sequence[SceneObject]) -> dict[str, Any]:
    """Returns the JSON the user message carries: the task, the user, the workspace, the items."""
    items = []
    for i, o in enumerate(objects):
        item: dict[str, Any] = {"id": i, "category": o.category, "width": _r(o.width), "height": _r(o.height)}
        if task == REFINE:
            item.update(x=_r(o.x), y=_r(o.y), yaw_deg=yaw_degrees(o.yaw), confidence=round(float(o.confidence), 3))
        items.append(item)
    return {
        "task": task,
        "scenario": domain.scenario,
        "user": {"handedness": domain.handedness},
        "workspace": {"width": domain.workspace.width, "height": domain.workspace.height},
        "vocabulary": domain.categories,
        "items": items,
    }


def system_message(domain: Domain) -> str:
    """Returns the task introduction and the answer format."""
    w, h = domain.workspace.width, domain.workspace.height
    return (
        f"You arrange objects on a {SCENARIO_WORDS[domain.scenario]} for a robot that will set it up. "
        f"The workspace is a {w} m x {h} m rectangle seen from above. Coordinates are metres in the "
        "table frame: origin at the centre of the workspace, +x to the user's right, +y away from "
        "the user (the far side). An object's pose is (x, y, yaw_deg): the centre of its box and the "
        "angle in degrees, counter-clockwise, of its width axis from +x; its width is its own extent "
        "along that axis and its height across it, so at yaw_deg 0 the width lies along x (a fork "
        "pointing away from the user, a keyboard facing them) and at 90 along y. A cup's or a "
        "mug's handle is at the end of its +width axis (yaw_deg 0: the handle to the right). "
        "Reason in two phases. Phase 1: state the detailed functional requirements of the expected "
        "arrangement for this user. Phase 2: infer the types and quantities of objects the "
        "functional scene needs, delete the redundant items and reposition the remaining ones "
        "into a coordinate-level layout that keeps the phase 1 requirements. "
        "Answer with one compact JSON object and nothing else, with exactly these fields: "
        '"requirements" (string, phase 1), '
        '"objects" (the kept items: id, category, width, height, x, y, yaw_deg; ids, categories and '
        "sizes exactly as given), "
        '"removed" (id and reason of every deleted item), '
        '"rejection" (null, or the reason when no functional layout can be made from the items). '
        "Every item appears exactly once, in objects or in removed. No two boxes overlap, except an "
        "object standing on its support; every box lies wholly inside the workspace."
    )


def user_message(block: Mapping[str, Any]) -> str:
    """Returns the user information, the items as JSON, and the two phase questions."""
    hand = block["user"]["handedness"]
    ws = block["workspace"]
    scenario = SCENARIO_WORDS.get(block["scenario"], block["scenario"])
    if block["task"] == REFINE:
        intro = (
            f"User information: the {scenario} is for a {hand}-handed user (dominant hand: {hand}).\n"
            "These items were detected in a generated top-down image of the scene, each with its "
            "box (centre x, y and width, height in metres, yaw_deg in degrees) and category:\n"
        )
        phase2 = (
            "Phase 2: infer the types and quantities of objects this functional scene needs, "
            "delete the redundant and unexpected items, and reposition and turn the remaining ones so "
            "that they keep the requirements, staying as close to their detected poses as the "
            "requirements allow. Sizes stay as detected."
        )
    else:
        intro = (
            f"User information: the {scenario} is for a {hand}-handed user (dominant hand: {hand}).\n"
            "These objects are to be placed, each with its size (width, height in metres) and "
            "category; no positions are given:\n"
        )
        phase2 = (
            "Phase 2: keep every listed object and give each a position and a yaw, so that the layout "
            "keeps the requirements. Sizes stay as given; removed is empty."
        )
    return (
        intro
        + "```json\n"
        + json.dumps(block, separators=(",", ":"))
        + "\n```\n"
        + f"Phase 1: what are the detailed functional requirements of the expected arrangement for "
        f"this user, on the {ws['width']} m x {ws['height']} m workspace?\n"
        + phase2
        + "\nAnswer with the JSON object only."
    )


def reask_message(error: str) -> str:
    """Returns the follow-up that feeds a validation error back to the model."""
    return (
        f"Your answer was rejected: {error}\n"
        "Reply again with the complete, corrected JSON object only."
    )


def build_messages(
    task: Task,
    domain: Domain,
    objects: Sequence[SceneObject],
    example: tuple[str, str] | None = None,
) -> list[dict[str, str]]:
    """Returns the messages of one fresh exchange: system, the example pair, the request."""
    messages = [{"role": "system", "content": system_message(domain)}]
    if example is not None:
        messages += [
            {"role": "user", "content": example[0]},
            {"role": "assistant", "content": example[1]},
        ]
    messages.append({"role": "user", "content": user_message(items_block(task, domain, objects))})
    return messages


def _last_items_block(text: str) -> str | None:
    """Returns the body of the last ```json block of `text` (None if there is none), in linear time.

    A block is "```json", blanks up to a newline, the body, then a newline and "```".
    """
    found, pos = None, 0
    while (start := text.find(_ITEMS_OPEN, pos)) >= 0:
        pos = start + len(_ITEMS_OPEN)
        newline = text.find("\n", pos, _SPACE.match(text, pos).end())
        if newline < 0:
            continue
        close = text.find(_ITEMS_CLOSE, newline + 1)
        if close < 0:
            break  # no fence closes after here: no later block can be complete either
        found, pos = text[newline + 1 : close], close + len(_ITEMS_CLOSE)
    return found


def _parse_block(text: str) -> Request:
    """Returns the Request of an items block's JSON; ProtocolError names what is malformed."""
    where = "the items block of the request is malformed"
    try:
        raw = json.loads(text)
    except (ValueError, RecursionError) as err:
        raise ProtocolError(f"{where}: not valid JSON: {str(err)[:200]}") from None
    items = raw.get("items") if isinstance(raw, dict) else None
    if isinstance(items, list) and len(items) > MAX_ITEMS:
        raise ProtocolError(f"{where}: items: {len(items)} items, at most {MAX_ITEMS} are answered")
    try:
        block = _Block.model_validate(raw)
    except ValidationError as err:
        raise ProtocolError(f"{where}: {_first_errors(err)}") from None
    ws = block.workspace
    for k, item in enumerate(block.items):
        for name in _ITEM_FIELDS[block.task]:
            if getattr(item, name) is None:
                raise ProtocolError(f"{where}: items.{k}.{name}: the {block.task} task needs it")
        # Every item lies on the table: a box larger than it, or a centre far off it, is no scene.
        for name, value, bound in (("width", item.width, ws.width), ("height", item.height, ws.height),
                                   ("x", item.x, ws.width), ("y", item.y, ws.height)):
            if value is not None and abs(value) > bound:
                raise ProtocolError(f"{where}: items.{k}.{name}: {value:g} does not fit the "
                                    f"{ws.width:g} m x {ws.height:g} m workspace")
    return Request(
        task=block.task,
        scenario=block.scenario,
        handedness=block.user.handedness,
        workspace=(block.workspace.width, block.workspace.height),
        vocabulary=list(block.vocabulary),
        items=list(raw["items"]),
    )


def read_request(messages: Sequence[Mapping[str, Any]]) -> Request:
    """Returns the request of the last user message that carries an items block."""
    for k in range(len(messages) - 1, -1, -1):
        message = messages[k]
        if not isinstance(message, Mapping):
            raise ProtocolError(f"messages.{k}: expected an object with a role and a content, got {type(message).__name__}")
        if message.get("role") != "user":
            continue
        found = _last_items_block(str(message.get("content", "")))
        if found is not None:
            return _parse_block(found)
    raise ProtocolError("no user message carries a ```json items block")


def strip_fences(text: str) -> str:
    """Returns the text inside one surrounding Markdown code fence, or the text stripped."""
    body = text.strip()
    newline = body.find("\n")
    if len(body) >= 6 and body.startswith("```") and body.endswith("```") and newline >= 0:
        if _FENCE_TAG.fullmatch(body, 3, newline):
            return body[newline + 1 : -3].strip()
    return body


def _first_errors(err: ValidationError, limit: int = 3) -> str:
    parts = []
    for e in err.errors()[:limit]:
        loc = ".".join(str(p) for p in e["loc"]) or "answer"
        parts.append(f"{loc}: {e['msg']}")
    more = len(err.errors()) - limit
    return "; ".join(parts) + (f"; and {more} more" if more > 0 else "")


def parse_answer(text: str) -> LayoutAnswer:
    """Returns the schema-valid answer in `text`, or raises AnswerError saying what is wrong."""
    if not isinstance(text, (str, type(None))):  # the text of an answer, whatever a backend hands over
        raise AnswerError(f"the answer must be text, got {type(text).__name__}")
    body = strip_fences(text or "")
    try:
        data = json.loads(body)
    except json.JSONDecodeError as err:
        raise AnswerError(f"the answer is not valid JSON ({err.msg} at line {err.lineno} column {err.colno})") from None
    except RecursionError:
        raise AnswerError("the answer is not valid JSON here: it is nested too deeply") from None
    except ValueError as err:  # an integer of thousands of digits (int's conversion limit)
        raise AnswerError(f"the answer is not valid JSON here: {' '.join(str(err).split())[:120]}") from None
    if not isinstance(data, dict):
        raise AnswerError(f"the answer must be a JSON object, got {type(data).__name__}")
    try:
        return LayoutAnswer.model_validate(data)
    except ValidationError as err:
        raise AnswerError(f"the answer does not match the schema: {_first_errors(err)}") from None


def check_layout(answer: LayoutAnswer, request: Request, domain: Domain) -> None:
    """Raises AnswerError when the layout breaks a check: ids, vocabulary, sizes, workspace."""
    if answer.rejection is not None:
        return
    n = len(request.items)
    seen: dict[int, str] = {}
    for where, ids in (("objects", [o.id for o in answer.objects]), ("removed", [r.id for r in answer.removed])):
        for i in ids:
            if i >= n:
                raise AnswerError(f"{where}: id {i} is not one of the items (ids 0..{n - 1})")
            if i in seen:
                raise AnswerError(f"item {i} appears twice (in {seen[i]} and {where})")
            seen[i] = where
    missing = sorted(set(range(n)) - set(seen))
    if missing:
        raise AnswerError(f"items {missing} are neither kept nor removed")
    if request.task == LAYOUT and answer.removed:
        raise AnswerError("every listed object must be kept; removed must be empty")
    if not answer.objects:
        raise AnswerError("objects is empty: a layout needs at least one object (or give a rejection)")
    vocab = set(domain.categories)
    hx, hy = domain.workspace.width / 2.0, domain.workspace.height / 2.0
    for k, o in enumerate(answer.objects):
        item = request.items[o.id]
        if o.category not in vocab:
            raise AnswerError(f"objects.{k}: category {o.category!r} is not in the vocabulary {sorted(vocab)}")
        if o.category != item["category"]:
            raise AnswerError(f"objects.{k}: item {o.id} is a {item['category']}, not a {o.category}")
        if abs(o.width - item["width"]) > SIZE_TOLERANCE or abs(o.height - item["height"]) > SIZE_TOLERANCE:
            raise AnswerError(
                f"objects.{k}: item {o.id} changed size from {item['width']} x {item['height']} "
                f"to {o.width} x {o.height}; sizes stay as given"
            )
        w, h = (float(v) for v in footprints([item["width"], item["height"]], o.yaw)[0])
        if (
            o.x - w / 2 < -hx - WORKSPACE_TOLERANCE
            or o.x + w / 2 > hx + WORKSPACE_TOLERANCE
            or o.y - h / 2 < -hy - WORKSPACE_TOLERANCE
            or o.y + h / 2 > hy + WORKSPACE_TOLERANCE
        ):
            raise AnswerError(
                f"objects.{k}: the {o.category} at ({o.x}, {o.y}) leaves the workspace "
                f"x in [{-hx}, {hx}], y in [{-hy}, {hy}]"
            )


def validate_answer(text: str, request: Request, domain: Domain) -> LayoutAnswer:
    """Returns the answer in `text` after the schema and every layout check (or AnswerError)."""
    answer = parse_answer(text)
    check_layout(answer, request, domain)
    return answer


def dump_answer(answer: LayoutAnswer) -> str:
    """Returns the compact JSON text of an answer."""
    return json.dumps(answer.model_dump(mode="json"), separators=(",", ":"), allow_nan=False)
