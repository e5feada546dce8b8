"""Record a short run to MCAP, then read it back with the ``mcap`` library.

A recording (``sloshless sim run --record FILE.mcap``, or the service's own under its data
directory, ``GET /api/recordings``) holds *channels* (a topic, a message encoding, a schema) and
time-stamped *messages*:

- JSON channels with JSON schemas, for plots: ``/telemetry``, ``/commands``, ``/goals``, ...;
- Foxglove's own schemas, protobuf, for its 3D panel: ``/tf`` (``foxglove.FrameTransforms``: the
  whole kinematic tree), ``/scene/payload`` (``foxglove.SceneUpdate``: the objects and their
  water), ``/controller/predicted_path`` (``foxglove.PosesInFrame``), ...;
- the robot's URDF as the attachment ``robot.urdf``, and metadata (scenario, controller, clock).

``mcap`` reads the records; a *decoder factory* turns each message's bytes into an object. The
two small ones below are all it takes: JSON with :func:`json.loads`, protobuf with the classes
built from the schema the file itself carries (a serialized ``FileDescriptorSet``; the
``mcap-protobuf-support`` package ships the same as ``mcap_protobuf.decoder``).

Run from the repository root::

    .venv/bin/python examples/06_read_recording.py                 # records straight-2m first
    .venv/bin/python examples/06_read_recording.py --file run.mcap # any recording of sloshless
"""

from __future__ import annotations

import argparse
import json
import tempfile
from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import Any

from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from mcap.decoder import DecoderFactory
from mcap.reader import make_reader
from mcap.records import Schema


class JsonOrProtobuf(DecoderFactory):
    """Decodes ``json`` messages to dicts and ``protobuf`` ones to protobuf messages."""

    def decoder_for(self, message_encoding: str, schema: Schema | None
                    ) -> Callable[[bytes], Any] | None:
        if message_encoding == "json":
            return json.loads
        if message_encoding == "protobuf" and schema is not None:
            fds = descriptor_pb2.FileDescriptorSet.FromString(schema.data)
            pool = descriptor_pool.DescriptorPool()
            for fd in _dependencies_first(fds.file):
                pool.Add(fd)
            cls = message_factory.GetMessageClass(pool.FindMessageTypeByName(schema.name))
            return cls.FromString
        return None


def _dependencies_first(files: Any) -> list[Any]:
    """The schema's .proto files ordered so that each comes after those it imports."""
    done: list[Any] = []
    pending = list(files)
    while pending:
        ready = [f for f in pending if set(f.dependency) <= {d.name for d in done}]
        if not ready:
            raise ValueError("the schema's files import files it does not hold")
        done += ready
        pending = [f for f in pending if f not in ready]
    return done


def record_a_run(path: Path) -> None:
    """The baseline carrying the cup of ``straight-2m``, recorded as ``sim run --record`` does."""
    from sloshless.sims.run_recording import RunRecorder
    from sloshless.sims.runner import run_scenario
    from sloshless.sims.scenario import load_scenario, scenarios_dir

    scenario = load_scenario(scenarios_dir() / "straight-2m.yaml")
    recorder = RunRecorder(path, scenario.name, "baseline")   # a loop hook
    try:
        result = run_scenario(scenario, "baseline", hooks=[recorder])
    finally:
        recorder.close()
    print(f"recorded {result.sim_time_s:.2f} s of {scenario.name} to {path} "
          f"({path.stat().st_size / 1e3:.0f} kB)")


def read(path: Path) -> None:
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[JsonOrProtobuf()])
        summary = reader.get_summary()
        for meta in reader.iter_metadata():
            print(f"metadata {meta.name}: {dict(meta.metadata)}")
        for att in reader.iter_attachments():
            print(f"attachment {att.name} ({att.media_type}, {len(att.data)} bytes)")
        counts: Counter[str] = Counter()
        max_slosh, first_tf = 0.0, None
        for schema, channel, _message, decoded in reader.iter_decoded_messages():
            counts[channel.topic] += 1
            if channel.topic == "/telemetry":               # the runner's TwinTelemetry, JSON
                max_slosh = max(max_slosh, decoded["slosh_deg"] or 0.0)
            elif schema.name == "foxglove.FrameTransforms" and first_tf is None:
                first_tf = decoded                            # a protobuf message
        for ch in sorted(summary.channels.values(), key=lambda c: c.topic):
            schema = summary.schemas[ch.schema_id]
            print(f"  {ch.topic:<28} {counts[ch.topic]:5d} messages  {ch.message_encoding:<8} "
                  f"{schema.name}")
        if "/telemetry" in counts:
            print(f"largest slosh angle in /telemetry: {max_slosh:.2f} deg")
        if first_tf is not None:
            frames = [f"{t.parent_frame_id}->{t.child_frame_id}" for t in first_tf.transforms]
            print(f"first /tf: {len(frames)} transforms, e.g. {', '.join(frames[:3])}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--file", type=Path, help="an MCAP recording to read (default: record "
                        "one first, to a temporary folder)")
    args = parser.parse_args()
    if args.file:
        read(args.file)
        return
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "straight-2m.mcap"
        record_a_run(path)
        read(path)


if __name__ == "__main__":
    main()
