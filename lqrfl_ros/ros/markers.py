"""
visualization_msgs/MarkerArray written as CDR bytes, for drawing at a steady rate cheaply.

rclpy converts a MarkerArray from Python objects field by field, which in a one-process
suite is time taken from the 1 kHz loop at every drawing (doc/visualization.md has the
figures). Every marker drawn here is a list type (LINE_STRIP, SPHERE_LIST, ...) whose only changing
fields are the header stamp and the points, so the bytes of everything else are written
once per marker layout (style, frame, point count, alignment) and reused: a drawing is a few
``struct`` calls per marker. The bytes are the standard message (tested against rclpy's).
"""

from dataclasses import dataclass
import functools
import struct

_ENCAPSULATION = b'\x00\x01\x00\x00'  # XCDR1 little endian, as ros/cdr.py writes


@dataclass(frozen=True)
class MarkerStyle:
    """What stays the same in one marker: namespace, id, type, scale and colour."""

    ns: str
    id: int  # noqa: A003 - the Marker field's name
    type: int  # noqa: A003 - the Marker field's name
    scale: tuple
    color: tuple  # r, g, b, a in [0, 1]


class _Blob:
    """XCDR1 little-endian fields; alignment counts from ``start`` bytes into the data."""

    def __init__(self, start):
        self.parts, self.offset = [], start

    def _add(self, data, alignment):
        pad = -self.offset % alignment
        self.parts.append(bytes(pad) + data)
        self.offset += pad + len(data)

    def pack(self, fmt, *values, alignment):
        """Append ``values`` packed with ``fmt`` after aligning to ``alignment`` bytes."""
        self._add(struct.pack('<' + fmt, *values), alignment)

    def string(self, text):
        """Append ``text``: its length with the NUL, then the characters."""
        data = text.encode() + b'\0'
        self.pack('I', len(data), alignment=4)
        self._add(data, 1)

    def written(self):
        """Return what has been written."""
        return b''.join(self.parts)


@functools.lru_cache(maxsize=512)
def _layout(style, frame_id, count, start):
    """
    Return ``(head, tail, points_struct, end)`` of a marker with ``count`` points.

    The marker starts ``start`` bytes into the data (a multiple of 4). ``head`` is what
    follows the header stamp up to the points' values, ``tail`` what follows them; ``end``
    is the data offset after the marker.
    """
    blob = _Blob(start + 8)  # after the stamp
    blob.string(frame_id)
    blob.string(style.ns)
    blob.pack('iii', style.id, style.type, 0, alignment=4)  # action ADD
    blob.pack('7d', 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, alignment=8)  # identity pose
    blob.pack('3d', *style.scale, alignment=8)
    blob.pack('4f', *style.color, alignment=4)
    blob.pack('iIB', 0, 0, 0, alignment=4)  # lifetime forever, not frame-locked
    blob.pack('I', count, alignment=4)
    if count:
        blob.pack('', alignment=8)
    head = blob.written()
    blob = _Blob(blob.offset + 24 * count)
    blob.pack('I', 0, alignment=4)  # colors
    blob.string('')  # texture_resource
    blob.pack('iI', 0, 0, alignment=4)  # texture.header.stamp
    blob.string('')  # texture.header.frame_id
    blob.string('')  # texture.format
    blob.pack('I', 0, alignment=4)  # texture.data
    blob.pack('I', 0, alignment=4)  # uv_coordinates
    blob.string('')  # text
    blob.string('')  # mesh_resource
    blob.string('')  # mesh_file.filename
    blob.pack('I', 0, alignment=4)  # mesh_file.data
    blob.pack('B', 0, alignment=1)  # mesh_use_embedded_materials
    return head, blob.written(), struct.Struct(f'<{3 * count}d'), blob.offset


def marker_array_cdr(stamp_ns, frame_id, markers):
    """
    Return the bytes of a MarkerArray of list-type markers stamped ``stamp_ns``.

    :param markers: a sequence of ``(MarkerStyle, points)``, points a flat list of
        ``x, y, z`` floats (m) in ``frame_id``.
    """
    sec, nanosec = divmod(stamp_ns, 1_000_000_000)
    stamp = struct.pack('<iI', sec, nanosec)
    parts = [_ENCAPSULATION, struct.pack('<I', len(markers))]
    offset = 4
    for style, points in markers:
        pad = -offset % 4
        if pad:
            parts.append(bytes(pad))
            offset += pad
        head, tail, values, offset = _layout(style, frame_id, len(points) // 3, offset)
        parts += [stamp, head, values.pack(*points), tail]
    return b''.join(parts)
