"""Decoding Foxglove messages with the schema a recording (or the live server) carries: the
protobuf ``FileDescriptorSet`` that Foxglove's SDK registers for each of its message types."""

from __future__ import annotations

from typing import Any

from google.protobuf import descriptor_pb2, descriptor_pool, json_format, message_factory


def message_class(schema_name: str, schema_data: bytes) -> type:
    """The protobuf class of ``schema_name`` (``foxglove.FrameTransforms``) built from the
    schema's own bytes (a serialized ``FileDescriptorSet``), nothing else."""
    fds = descriptor_pb2.FileDescriptorSet.FromString(bytes(schema_data))
    pool = descriptor_pool.DescriptorPool()
    pending = list(fds.file)
    while pending:  # dependencies first, whatever order the set lists them in
        added = [fd for fd in pending if all(_has(pool, d) for d in fd.dependency)]
        assert added, f"{schema_name}: the schema's files do not resolve"
        for fd in added:
            pool.Add(fd)
        pending = [fd for fd in pending if fd not in added]
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(schema_name))


def _has(pool: descriptor_pool.DescriptorPool, name: str) -> bool:
    try:
        pool.FindFileByName(name)
        return True
    except KeyError:
        return False


def decode_strict(cls: type, data: bytes) -> dict[str, Any]:
    """``data`` decoded as ``cls``, checked to hold nothing but ``cls``'s fields (it encodes back
    to the same bytes), as a dict (proto field names, every field)."""
    msg = cls.FromString(bytes(data))
    assert msg.SerializeToString(deterministic=True) == bytes(data), \
        f"{cls.DESCRIPTOR.full_name}: bytes that are not this schema's fields"
    return json_format.MessageToDict(msg, preserving_proto_field_name=True,
                                     always_print_fields_with_no_presence=True)
