"""Read a recording whose writing failed and was salvaged (no summary section) with only `mcap` +
`mcap-protobuf-support`, and print what it holds as JSON: message counts per topic, the last
event's kind, the fault messages and the `recorder` metadata.

usage: salvaged_decode.py SESSION.mcap
"""

import json
import sys

from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory


def main():
    counts = {}
    last_event = None
    faults = []
    with open(sys.argv[1], "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _schema, channel, _message, decoded in reader.iter_decoded_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if channel.topic == "/experiment/events":
                last_event = decoded.kind
            elif channel.topic == "/faults":
                faults.append(decoded.message)
        metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
    print(json.dumps({
        "counts": counts,
        "last_event": last_event,
        "faults": faults,
        "recorder": metadata.get("recorder"),
    }))


if __name__ == "__main__":
    main()
