"""Check a Foxglove/Lichtblick layout against a recording: every topic, field and frame the layout
names must be in the file.

usage: foxglove_layout_check.py LAYOUT.json RECORDING.mcap

Topics the layout names: Plot path values (the topic is the part before the first '.'; topic names
have '/' but no '.'), 3D panel `topics` keys, RosOut `topicToRender`, RawMessages `topicPath`; a 3D
`followTf` (and `frame:` keys of its `transforms`) names frames, which must occur as a parent or child
frame id in some message of /leg/transforms (so that topic is required too). Plot fields are checked
against the channel's first decoded message (an empty message of the channel's schema when the
channel has none). Topics written only by daemon sessions with an online filter (/estimate/live) are
reported in `optional_missing` when absent or empty, and do not fail the check.

Prints one JSON object; exits 1 unless `ok`.
"""

import json
import re
import sys

from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

OPTIONAL = {"/estimate/live"}
TRANSFORMS = "/leg/transforms"
# What the panels accept (the schemas the recorder and the live endpoint use).
LOG_SCHEMAS = {"foxglove.Log"}


def layout_names(layout):
    """(topics, plot paths, frames, {topic: panel kind}) named by the layout."""
    topics, paths, frames, kinds = [], [], [], {}

    def add(topic, kind):
        if topic not in topics:
            topics.append(topic)
        kinds.setdefault(topic, kind)

    for panel_id, cfg in layout["configById"].items():
        kind = panel_id.split("!", 1)[0]
        if kind in ("Plot", "StateTransitions"):
            for p in cfg.get("paths", []) + ([cfg["xAxisPath"]] if cfg.get("xAxisPath") else []):
                value = p["value"]
                if value.startswith("/"):  # not a reference line (a number)
                    paths.append(value)
                    add(value.split(".", 1)[0], kind)
        elif kind == "3D":
            for topic in cfg.get("topics", {}):
                add(topic, kind)
            named = [cfg["followTf"]] if cfg.get("followTf") else []
            named += [k[len("frame:"):] for k in cfg.get("transforms", {}) if k.startswith("frame:")]
            for f in named:
                if f not in frames:
                    frames.append(f)
            if named:
                add(TRANSFORMS, kind)
        elif kind == "RosOut" and cfg.get("topicToRender"):
            add(cfg["topicToRender"], kind)
        elif kind == "RawMessages" and cfg.get("topicPath"):
            add(re.split(r"[.\[{]", cfg["topicPath"], maxsplit=1)[0], kind)
    return topics, paths, frames, kinds


def field_missing(descriptor, path):
    """None if the message path's fields exist in `descriptor`, else the first missing part."""
    rest = path.split(".", 1)[1] if "." in path else ""
    rest = re.sub(r"\{[^}]*\}|\[[^\]]*\]", "", rest)  # filters and slices
    for part in filter(None, rest.split(".")):
        if part.startswith("@"):  # a modifier (.@derivative, ...)
            continue
        if descriptor is None:
            return part
        field = descriptor.fields_by_name.get(part)
        if field is None:
            return part
        descriptor = field.message_type
    return None


def main():
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    layout_path, mcap_path = sys.argv[1], sys.argv[2]
    try:
        with open(layout_path, encoding="utf-8") as f:
            layout = json.load(f)
        topics, paths, frames, kinds = layout_names(layout)
        if not isinstance(layout.get("layout"), (str, dict)):
            raise ValueError("no `layout` tree")
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as e:
        print(json.dumps({"ok": False, "error": f"{layout_path}: not a layout: {e}"}))
        sys.exit(1)

    factory = DecoderFactory()
    result = {"topics": topics, "paths": paths, "missing_topics": [], "optional_missing": [],
              "empty_topics": [], "wrong_schemas": [], "missing_fields": [], "frames": [],
              "missing_frames": [], "errors": []}
    with open(mcap_path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        if summary is None:
            sys.exit(f"{mcap_path}: no summary section (file not finished?)")
        channels = {c.topic: c for c in summary.channels.values()}
        counts = summary.statistics.channel_message_counts if summary.statistics else {}

        def schema_of(topic):
            return summary.schemas.get(channels[topic].schema_id)

        def decoder(topic):
            schema = schema_of(topic)
            return factory.decoder_for(channels[topic].message_encoding, schema) if schema else None

        for topic in topics:
            present = topic in channels and counts.get(channels[topic].id, 0) > 0
            if topic in OPTIONAL and not present:
                result["optional_missing"].append(topic)
            elif topic not in channels:
                result["missing_topics"].append(topic)
            elif not present:
                result["empty_topics"].append(topic)
            if topic in channels:
                name = schema_of(topic).name if schema_of(topic) else ""
                if (kinds[topic] == "RosOut" and name not in LOG_SCHEMAS) or (
                        kinds[topic] == "3D" and not name.startswith("foxglove.")):
                    result["wrong_schemas"].append({"topic": topic, "schema": name,
                                                    "panel": kinds[topic]})

        for path in paths:
            topic = path.split(".", 1)[0]
            if topic not in channels:
                continue  # reported above
            try:
                first = next(reader.iter_messages(topics=[topic]), None)
                decode = decoder(topic)
                message = decode(first[2].data if first else b"")
                missing = field_missing(message.DESCRIPTOR, path)
            except Exception as e:  # an undecodable schema or message
                result["errors"].append(f"{path}: {type(e).__name__}: {e}")
                continue
            if missing is not None:
                result["missing_fields"].append({"path": path, "field": missing})

        if frames and TRANSFORMS in channels:
            seen = set()
            try:
                decode = decoder(TRANSFORMS)
                for _, _, message in reader.iter_messages(topics=[TRANSFORMS]):
                    for t in decode(message.data).transforms:
                        seen.update((t.parent_frame_id, t.child_frame_id))
            except Exception as e:
                result["errors"].append(f"{TRANSFORMS}: {type(e).__name__}: {e}")
            result["frames"] = sorted(seen)
            result["missing_frames"] = [f for f in frames if f not in seen]
        elif frames:
            result["missing_frames"] = list(frames)

    result["ok"] = not (result["missing_topics"] or result["missing_fields"]
                        or result["missing_frames"] or result["wrong_schemas"] or result["errors"])
    print(json.dumps(result, indent=1))
    sys.exit(0 if result["ok"] else 1)


if __name__ == "__main__":
    main()
