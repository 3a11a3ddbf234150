"""A small XML tree reader on the standard library's expat that refuses what hostile files use.

Robot descriptions need elements, attributes and their line numbers, nothing else. Entity
declarations (the "billion laughs" expansion, external entities that would read local files or
fetch URLs) and document type declarations are refused outright, as defusedxml does; parameter
entities are never parsed. Each element keeps the line it starts on, so that an importer's error
can name it.
"""
from __future__ import annotations

import xml.parsers.expat
from dataclasses import dataclass, field

from ..errors import SceneError


@dataclass
class Element:
    tag: str
    attrib: dict[str, str]
    line: int
    children: list["Element"] = field(default_factory=list)

    def find(self, tag: str) -> "Element | None":
        for c in self.children:
            if c.tag == tag:
                return c
        return None

    def findall(self, tag: str) -> list["Element"]:
        return [c for c in self.children if c.tag == tag]

    def get(self, key: str, default=None):
        return self.attrib.get(key, default)


def parse(data: bytes | str, file: str) -> Element:
    """The root element of an XML text, or SceneError (malformed XML, a DTD or an entity)."""
    parser = xml.parsers.expat.ParserCreate()
    parser.SetParamEntityParsing(xml.parsers.expat.XML_PARAM_ENTITY_PARSING_NEVER)
    stack: list[Element] = []
    root: list[Element] = []

    def refuse(what: str):
        def handler(*_args):
            raise SceneError(f"line {parser.CurrentLineNumber}: the file declares {what}, which robot descriptions "
                             "do not use and hostile files do (entity expansion, reading other files): refused",
                             file=file)
        return handler

    def start(tag, attrib):
        e = Element(tag, dict(attrib), parser.CurrentLineNumber)
        (stack[-1].children if stack else root).append(e)
        stack.append(e)

    def end(_tag):
        stack.pop()

    parser.StartDoctypeDeclHandler = refuse("a document type (<!DOCTYPE>)")
    parser.EntityDeclHandler = refuse("an entity (<!ENTITY>)")
    parser.UnparsedEntityDeclHandler = refuse("an unparsed entity")
    parser.ExternalEntityRefHandler = refuse("an external entity")
    parser.StartElementHandler = start
    parser.EndElementHandler = end
    try:
        parser.Parse(data, True)
    except xml.parsers.expat.ExpatError as e:
        raise SceneError(f"line {e.lineno}, column {e.offset + 1}: not well-formed XML "
                         f"({xml.parsers.expat.ErrorString(e.code)})", file=file) from None
    if not root:
        raise SceneError("no XML element in the file", file=file)
    return root[0]
