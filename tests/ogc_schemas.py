"""The OGC API - Processes 1.0 response schemas the OGC tests validate against, and the requirements' texts' home.

Transcribed (as JSON Schema, YAML's ``$ref: "x.yaml"`` as ``#/$defs/x``) from
core/openapi/schemas/*.yaml of github.com/opengeospatial/ogcapi-processes at bf31850 (2021-12-16,
"Editorial changes based on review of published specification"), the text published as
OGC 18-062r2 (1.0.0); the requirement identifiers the tests cite are that commit's
core/requirements/{core,json,job-list,dismiss}/REQ_*.adoc labels. Only what the responses of
this server can contain is transcribed (no bbox, binary or metadata members).
"""

from __future__ import annotations

from typing import Any

import jsonschema

__all__ = ["SCHEMAS", "validate", "CONF", "EXC"]

#: Conformance class URIs (OGC API - Processes 1.0).
CONF = "http://www.opengis.net/spec/ogcapi-processes-1/1.0/conf/"
#: Exception types (OGC API - Processes 1.0).
EXC = "http://www.opengis.net/def/exceptions/ogcapi-processes-1/1.0/"

_DEFS: dict[str, Any] = {
    "link": {"type": "object", "required": ["href"], "properties": {
        "href": {"type": "string"}, "rel": {"type": "string"}, "type": {"type": "string"},
        "hreflang": {"type": "string"}, "title": {"type": "string"}}},
    "links": {"type": "array", "items": {"$ref": "#/$defs/link"}},
    "landingPage": {"type": "object", "required": ["links"], "properties": {
        "title": {"type": "string"}, "description": {"type": "string"}, "links": {"$ref": "#/$defs/links"}}},
    "confClasses": {"type": "object", "required": ["conformsTo"], "properties": {
        "conformsTo": {"type": "array", "items": {"type": "string"}}}},
    "exception": {"type": "object", "required": ["type"], "properties": {
        "type": {"type": "string"}, "title": {"type": "string"}, "status": {"type": "integer"},
        "detail": {"type": "string"}, "instance": {"type": "string"}}, "additionalProperties": True},
    "statusCode": {"type": "string", "enum": ["accepted", "running", "successful", "failed", "dismissed"]},
    "statusInfo": {"type": "object", "required": ["jobID", "status", "type"], "properties": {
        "processID": {"type": "string"}, "type": {"type": "string", "enum": ["process"]}, "jobID": {"type": "string"},
        "status": {"$ref": "#/$defs/statusCode"}, "message": {"type": "string"},
        "created": {"type": "string", "format": "date-time"}, "started": {"type": "string", "format": "date-time"},
        "finished": {"type": "string", "format": "date-time"}, "updated": {"type": "string", "format": "date-time"},
        "progress": {"type": "integer", "minimum": 0, "maximum": 100}, "links": {"$ref": "#/$defs/links"}}},
    "jobList": {"type": "object", "required": ["jobs", "links"], "properties": {
        "jobs": {"type": "array", "items": {"$ref": "#/$defs/statusInfo"}}, "links": {"$ref": "#/$defs/links"}}},
    "descriptionType": {"type": "object", "properties": {
        "title": {"type": "string"}, "description": {"type": "string"},
        "keywords": {"type": "array", "items": {"type": "string"}}}},
    "processSummary": {"allOf": [{"$ref": "#/$defs/descriptionType"}, {"type": "object", "required": ["id", "version"],
                                                                          "properties": {
        "id": {"type": "string"}, "version": {"type": "string"},
        "jobControlOptions": {"type": "array", "items": {"type": "string", "enum": ["sync-execute", "async-execute",
                                                                                  "dismiss"]}},
        "outputTransmission": {"type": "array", "items": {"type": "string", "enum": ["value", "reference"]}},
        "links": {"$ref": "#/$defs/links"}}}]},
    "processList": {"type": "object", "required": ["processes", "links"], "properties": {
        "processes": {"type": "array", "items": {"$ref": "#/$defs/processSummary"}}, "links": {"$ref": "#/$defs/links"}}},
    "inputDescription": {"allOf": [{"$ref": "#/$defs/descriptionType"}, {"type": "object", "required": ["schema"],
                                                                            "properties": {
        "minOccurs": {"type": "integer"},
        "maxOccurs": {"oneOf": [{"type": "integer"}, {"type": "string", "enum": ["unbounded"]}]},
        "schema": {"type": "object"}}}]},
    "outputDescription": {"allOf": [{"$ref": "#/$defs/descriptionType"}, {"type": "object", "required": ["schema"],
                                                                             "properties": {"schema": {"type": "object"}}}]},
    "process": {"allOf": [{"$ref": "#/$defs/processSummary"}, {"type": "object", "properties": {
        "inputs": {"type": "object", "additionalProperties": {"$ref": "#/$defs/inputDescription"}},
        "outputs": {"type": "object", "additionalProperties": {"$ref": "#/$defs/outputDescription"}}}}]},
    # results.yaml: output id -> inlineOrRefData (an in-line value, a qualified value or a link)
    "results": {"type": "object", "additionalProperties": {"anyOf": [
        {"$ref": "#/$defs/link"}, {"type": ["string", "number", "integer", "boolean", "array"]},
        {"type": "object", "required": ["value"]}]}},
}

SCHEMAS = tuple(_DEFS)


def validate(doc: Any, name: str) -> None:
    """Raise ``jsonschema.ValidationError`` unless ``doc`` is an instance of OGC schema ``name``."""
    schema = {"$defs": _DEFS, "$ref": f"#/$defs/{name}"}
    jsonschema.Draft202012Validator(schema, format_checker=jsonschema.FormatChecker()).validate(doc)
