"""Full ``ros2msg`` schema text of ROS 2 interface types, as the MCAP ``ros2`` profile stores it.

The text of a type is its own ``.msg`` definition followed, for every type it
depends on (directly or through nested fields, each exactly once, in the order
they are first met depth-first), by a two-line delimiter and that type's
definition::

    <own definition>
    ================================================================================
    MSG: pkg/Type
    <definition of pkg/Type>

Definitions are read from the ``share/<pkg>/{msg,srv,action}/`` folders of the
install prefixes the caller gives and then of ``sys.prefix`` (the virtualenv, where the
ROS wheels install their interfaces). The ROS side fills the prefixes from its
environment (``handoff_ros.ament.ament_prefixes``: ``AMENT_PREFIX_PATH``); this module
reads no environment variable.
Types generated from services and actions have no ``.msg`` file; their
definitions are built from the ``.srv`` / ``.action`` file:

- ``pkg/srv/Name_Request`` / ``_Response``: the parts of ``Name.srv`` around ``---``;
- ``pkg/srv/Name_Event`` (service introspection events):
  ``service_msgs/ServiceEventInfo info``, ``pkg/Name_Request[<=1] request``,
  ``pkg/Name_Response[<=1] response``;
- ``pkg/action/Name_Goal`` / ``_Result`` / ``_Feedback``, ``_SendGoal_Request`` /
  ``_Response`` / ``_Event``, ``_GetResult_Request`` / ``_Response`` / ``_Event``
  and ``_FeedbackMessage``.

No rclpy here: this module only reads files.
"""

from __future__ import annotations

import json
import re
import sys
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

from handoff_core.errors import HandoffError

DELIMITER_LINE = "=" * 80
"""The line of 80 ``=`` that opens every dependency block."""

BUILTIN_TYPES = frozenset(
    {
        "bool",
        "byte",
        "char",
        "float32",
        "float64",
        "int8",
        "uint8",
        "int16",
        "uint16",
        "int32",
        "uint32",
        "int64",
        "uint64",
        "string",
        "wstring",
    }
)
"""Primitive field types of the ``.msg`` format (they have no definition of their own)."""

INTERFACE_KINDS = ("msg", "srv", "action")

_SERVICE_SUFFIXES = ("_Request", "_Response", "_Event")
_ACTION_SUFFIXES = (
    "_SendGoal_Request",
    "_SendGoal_Response",
    "_SendGoal_Event",
    "_GetResult_Request",
    "_GetResult_Response",
    "_GetResult_Event",
    "_FeedbackMessage",
    "_Goal",
    "_Result",
    "_Feedback",
)
_ARRAY_SUFFIX = re.compile(r"\[[^\]]*\]$")
_STRING_BOUND = re.compile(r"^(w?string)<=\d+$")
_NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")


class MessageDefinitionError(HandoffError):
    """A type name is malformed or its definition cannot be found."""


@dataclass(frozen=True, order=True)
class InterfaceType:
    """A ROS 2 interface type name split into its parts, e.g. ``std_msgs``/``msg``/``String``."""

    package: str
    kind: str
    name: str

    @classmethod
    def parse(cls, type_name: str, *, context_package: str | None = None) -> InterfaceType:
        """Parse ``pkg/msg/Type``, ``pkg/Type`` (a msg) or, with a context package, ``Type``.

        A bare ``Header`` is the ``std_msgs/msg/Header`` shorthand of the ``.msg`` format.

        Raises:
            MessageDefinitionError: the name has no package or a malformed part.
        """
        parts = type_name.strip().split("/")
        if len(parts) == 1:
            if parts[0] == "Header":
                parts = ["std_msgs", "msg", "Header"]
            elif context_package is None:
                raise MessageDefinitionError(
                    f"type name {type_name!r} has no package; expected 'pkg/msg/Type'"
                )
            else:
                parts = [context_package, "msg", parts[0]]
        elif len(parts) == 2:
            parts = [parts[0], "msg", parts[1]]
        if len(parts) != 3 or parts[1] not in INTERFACE_KINDS:
            raise MessageDefinitionError(
                f"type name {type_name!r} is not of the form 'pkg/msg/Type', "
                "'pkg/srv/Type' or 'pkg/action/Type'"
            )
        if not (_NAME.match(parts[0]) and _NAME.match(parts[2])):
            raise MessageDefinitionError(f"type name {type_name!r} has an invalid part")
        return cls(parts[0], parts[1], parts[2])

    @property
    def full_name(self) -> str:
        """``pkg/kind/Type``: the name used for topics, MCAP schemas and rosbag2 metadata."""
        return f"{self.package}/{self.kind}/{self.name}"

    @property
    def block_name(self) -> str:
        """``pkg/Type``: the name in a ``MSG:`` delimiter line and in generated field types.

        The kind is left out for every type, also for those generated from services and
        actions (``pkg/Name_Request``): readers resolve the bare field types of a block
        (``Parameter`` in ``rcl_interfaces/srv/SetParameters``) against the block's
        package, and ``pkg/srv/...`` would make them look for ``pkg/srv/msg/Parameter``.
        """
        return f"{self.package}/{self.name}"


def search_prefixes(prefixes: Sequence[Path | str] | None = None) -> list[Path]:
    """The install prefixes to search: `prefixes` in order, then ``sys.prefix``.

    ``sys.prefix`` comes last (unless already listed) because the ROS wheels install
    their prefix into the virtualenv, which a sourced workspace's prefix list may lack.
    """
    out = [Path(p) for p in (prefixes or ())]
    if Path(sys.prefix) not in out:
        out.append(Path(sys.prefix))
    return out


def _split_sections(text: str) -> list[str]:
    """Split a ``.srv`` / ``.action`` text at its ``---`` separator lines."""
    sections: list[list[str]] = [[]]
    for line in text.splitlines(keepends=True):
        if line.strip() == "---":
            sections.append([])
        else:
            sections[-1].append(line)
    return ["".join(lines) for lines in sections]


def _field_types(text: str) -> Iterator[str]:
    """Yield the non-builtin base field types used in a ``.msg`` text, in order."""
    for raw in text.splitlines():
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        type_token = line.split(None, 1)[0]
        base = _ARRAY_SUFFIX.sub("", type_token)
        bound = _STRING_BOUND.match(base)
        if bound:
            base = bound.group(1)
        if base not in BUILTIN_TYPES:
            yield base


def _as_type(type_name: str | InterfaceType) -> InterfaceType:
    return type_name if isinstance(type_name, InterfaceType) else InterfaceType.parse(type_name)


def _with_newline(text: str) -> str:
    return text if text.endswith("\n") or not text else text + "\n"


class MessageDefinitionResolver:
    """Resolves and caches definitions of interface types found under install prefixes."""

    def __init__(self, prefixes: Sequence[Path | str] | None = None) -> None:
        """Search `prefixes` in order, then ``sys.prefix`` (:func:`search_prefixes`)."""
        self.prefixes = search_prefixes(prefixes)
        self._files: dict[tuple[str, str, str], Path | None] = {}
        self._texts: dict[InterfaceType, str] = {}

    # -- files ------------------------------------------------------------------------------
    def find_file(self, package: str, kind: str, stem: str, ext: str) -> Path | None:
        """The first ``<prefix>/share/<package>/<kind>/<stem>.<ext>`` that exists, if any."""
        key = (package, f"{kind}/{stem}", ext)
        if key not in self._files:
            found = None
            for prefix in self.prefixes:
                candidate = prefix / "share" / package / kind / f"{stem}.{ext}"
                if candidate.is_file():
                    found = candidate
                    break
            self._files[key] = found
        return self._files[key]

    def _read(self, package: str, kind: str, stem: str, ext: str, wanted: str) -> str:
        path = self.find_file(package, kind, stem, ext)
        if path is None:
            raise MessageDefinitionError(
                f"no definition for {wanted}: share/{package}/{kind}/{stem}.{ext} is not under "
                f"any of the install prefixes {[str(p) for p in self.prefixes]}"
            )
        return path.read_text(encoding="utf-8")

    # -- own text of one type ---------------------------------------------------------------
    def own_text(self, type_name: str | InterfaceType) -> str:
        """The definition of one type alone (no dependencies), ending with a newline."""
        itype = _as_type(type_name)
        if itype not in self._texts:
            self._texts[itype] = _with_newline(self._build_own_text(itype))
        return self._texts[itype]

    def _build_own_text(self, itype: InterfaceType) -> str:
        pkg, name = itype.package, itype.name
        if itype.kind == "msg":
            if self.find_file(pkg, "msg", name, "msg") is not None:
                return self._read(pkg, "msg", name, "msg", itype.full_name)
            # A two-part name of a generated type ('pkg/Name_Request'): look in srv/action.
            for kind in ("srv", "action"):
                try:
                    return self._build_own_text(InterfaceType(pkg, kind, name))
                except MessageDefinitionError:
                    continue
            return self._read(pkg, "msg", name, "msg", itype.full_name)
        if itype.kind == "srv":
            return self._service_part(itype)
        return self._action_part(itype)

    def _service_part(self, itype: InterfaceType) -> str:
        for suffix in _SERVICE_SUFFIXES:
            if itype.name.endswith(suffix) and len(itype.name) > len(suffix):
                base = itype.name[: -len(suffix)]
                break
        else:
            raise MessageDefinitionError(
                f"{itype.full_name} is a service type name but not Name_Request, "
                "Name_Response or Name_Event"
            )
        srv_text = self._read(itype.package, "srv", base, "srv", itype.full_name)
        sections = _split_sections(srv_text)
        if len(sections) != 2:
            raise MessageDefinitionError(
                f"{itype.package}/srv/{base}.srv has {len(sections)} sections; expected 2"
            )
        if suffix == "_Request":
            return sections[0]
        if suffix == "_Response":
            return sections[1]
        return service_event_text(InterfaceType(itype.package, "srv", base))

    def _action_part(self, itype: InterfaceType) -> str:
        for suffix in _ACTION_SUFFIXES:
            if itype.name.endswith(suffix) and len(itype.name) > len(suffix):
                base = itype.name[: -len(suffix)]
                break
        else:
            raise MessageDefinitionError(
                f"{itype.full_name} is not a type generated from an action "
                f"(suffixes {', '.join(_ACTION_SUFFIXES)})"
            )
        action_text = self._read(itype.package, "action", base, "action", itype.full_name)
        sections = _split_sections(action_text)
        if len(sections) != 3:
            raise MessageDefinitionError(
                f"{itype.package}/action/{base}.action has {len(sections)} sections; expected 3"
            )

        def part(sub: str) -> str:
            return InterfaceType(itype.package, "action", base + sub).block_name

        derived = {
            "_Goal": sections[0],
            "_Result": sections[1],
            "_Feedback": sections[2],
            "_SendGoal_Request": f"unique_identifier_msgs/UUID goal_id\n{part('_Goal')} goal\n",
            "_SendGoal_Response": "bool accepted\nbuiltin_interfaces/Time stamp\n",
            "_GetResult_Request": "unique_identifier_msgs/UUID goal_id\n",
            "_GetResult_Response": f"int8 status\n{part('_Result')} result\n",
            "_FeedbackMessage": (
                f"unique_identifier_msgs/UUID goal_id\n{part('_Feedback')} feedback\n"
            ),
        }
        if suffix in derived:
            return derived[suffix]
        service = suffix[: -len("_Event")]  # _SendGoal or _GetResult
        return service_event_text(InterfaceType(itype.package, "action", base + service))

    # -- dependencies and full text ---------------------------------------------------------
    def direct_dependencies(self, type_name: str | InterfaceType) -> list[InterfaceType]:
        """The types used by the fields of one type, in order of appearance, without repeats."""
        itype = _as_type(type_name)
        deps: list[InterfaceType] = []
        for field_type in _field_types(self.own_text(itype)):
            dep = InterfaceType.parse(field_type, context_package=itype.package)
            if dep not in deps:
                deps.append(dep)
        return deps

    def dependencies(self, type_name: str | InterfaceType) -> list[InterfaceType]:
        """Every type the given type depends on, depth-first in order of first use, once each."""
        root = _as_type(type_name)
        seen: set[InterfaceType] = {self._canonical(root)}
        order: list[InterfaceType] = []
        stack: list[Iterator[InterfaceType]] = [iter(self.direct_dependencies(root))]
        while stack:
            dep = next(stack[-1], None)
            if dep is None:
                stack.pop()
                continue
            key = self._canonical(dep)
            if key in seen:
                continue
            seen.add(key)
            order.append(key)
            stack.append(iter(self.direct_dependencies(key)))
        return order

    def _canonical(self, itype: InterfaceType) -> InterfaceType:
        """Map a two-part name of a generated type (``pkg/Name_Request``) to its real kind."""
        if itype.kind != "msg" or self.find_file(itype.package, "msg", itype.name, "msg"):
            return itype
        for kind, suffixes in (("srv", _SERVICE_SUFFIXES), ("action", _ACTION_SUFFIXES)):
            if any(itype.name.endswith(s) for s in suffixes):
                candidate = InterfaceType(itype.package, kind, itype.name)
                try:
                    self.own_text(candidate)
                except MessageDefinitionError:
                    continue
                return candidate
        return itype

    def full_text(self, type_name: str | InterfaceType) -> str:
        """The complete ``ros2msg`` schema text: own definition, then each dependency block."""
        root = _as_type(type_name)
        pieces = [self.own_text(root)]
        for dep in self.dependencies(root):
            pieces.append(f"{DELIMITER_LINE}\nMSG: {dep.block_name}\n{self.own_text(dep)}")
        return "".join(pieces)

    def type_description_hash(self, type_name: str | InterfaceType) -> str:
        """The ``RIHS01_...`` type hash that rosidl generated for a type, or ``""`` if unknown.

        Read from the ``.json`` type description installed next to the interface file
        (``Name.json`` of the message, service or action the type belongs to).
        """
        itype = _as_type(type_name)
        itype = self._canonical(itype)
        stems = [itype.name]
        suffixes = {"srv": _SERVICE_SUFFIXES, "action": _ACTION_SUFFIXES}.get(itype.kind, ())
        stems += [itype.name[: -len(s)] for s in suffixes if itype.name.endswith(s)]
        for stem in stems:
            path = self.find_file(itype.package, itype.kind, stem, "json")
            if path is None:
                continue
            try:
                hashes = json.loads(path.read_text(encoding="utf-8")).get("type_hashes", [])
            except (OSError, ValueError):
                continue
            for entry in hashes:
                if entry.get("type_name") == itype.full_name:
                    return str(entry.get("hash_string", ""))
        return ""


def service_event_text(service: InterfaceType) -> str:
    """The definition of the introspection event type of a service (``Name_Event``)."""
    request = InterfaceType(service.package, service.kind, service.name + "_Request")
    response = InterfaceType(service.package, service.kind, service.name + "_Response")
    return (
        "service_msgs/ServiceEventInfo info\n"
        f"{request.block_name}[<=1] request\n"
        f"{response.block_name}[<=1] response\n"
    )


@lru_cache(maxsize=8)
def _default_resolver(prefixes: tuple[str, ...]) -> MessageDefinitionResolver:
    return MessageDefinitionResolver([Path(p) for p in prefixes])


def resolver_for(prefixes: Sequence[Path | str] | None = None) -> MessageDefinitionResolver:
    """A cached resolver for `prefixes` (then ``sys.prefix``, see :func:`search_prefixes`)."""
    return _default_resolver(tuple(str(p) for p in search_prefixes(prefixes)))


def message_definition(type_name: str, prefixes: Sequence[Path | str] | None = None) -> str:
    """The full ``ros2msg`` schema text of ``type_name`` (``pkg/msg/Type`` and the like).

    Raises:
        MessageDefinitionError: malformed name, or a definition file is missing.
    """
    return resolver_for(prefixes).full_text(type_name)


def type_description_hash(type_name: str, prefixes: Sequence[Path | str] | None = None) -> str:
    """The ``RIHS01_`` hash of ``type_name`` from its installed type description, or ``""``."""
    try:
        return resolver_for(prefixes).type_description_hash(type_name)
    except MessageDefinitionError:
        return ""
