"""Read-and-decode an MCAP file the way a Python user would: python mcap's reader with mcap_ros2's
decoder factory, every message decoded (iter_decoded_messages, file order). Prints one JSON line
{"messages", "bytes", "seconds"}: messages decoded, their total CDR payload bytes, and the seconds
the open-read-decode loop took (imports not counted).

    python bench/mcap_python_decode.py FILE.mcap
"""

import json
import sys
import time

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory


def main():
    path = sys.argv[1]
    t0 = time.perf_counter()
    messages = 0
    nbytes = 0
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _schema, _channel, message, decoded in reader.iter_decoded_messages(log_time_order=False):
            if decoded is None:
                sys.exit(f"message on channel {message.channel_id} decoded to None")
            messages += 1
            nbytes += len(message.data)
    seconds = time.perf_counter() - t0
    print(json.dumps({"messages": messages, "bytes": nbytes, "seconds": round(seconds, 4)}))


if __name__ == "__main__":
    main()
