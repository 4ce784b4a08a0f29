"""sensor_msgs/PointCloud2 <-> numpy (x, y, z), without sensor_msgs_py (no wheel of it here).

Reading takes the ``x``, ``y``, ``z`` fields at their offsets (FLOAT32 or FLOAT64, either byte
order, any ``point_step`` and ``row_step`` padding), as ``sensor_msgs_py.point_cloud2.read_points``
does; writing makes a dense-layout ``x, y, z`` FLOAT32 cloud, organised when given ``(H, W, 3)``.
"""
from __future__ import annotations

import array

import numpy as np

# sensor_msgs/PointField datatypes
FLOAT32, FLOAT64 = 7, 8
_DTYPES = {FLOAT32: "f4", FLOAT64: "f8"}


def cloud_xyz(msg):
    """``((N, 3) float array, None)`` of a cloud's points, or ``(None, reason)``."""
    fields = {f.name: f for f in msg.fields}
    missing = [name for name in "xyz" if name not in fields]
    if missing:
        return None, f"no field {', '.join(missing)} (fields: {', '.join(fields) or 'none'})"
    order = ">" if msg.is_bigendian else "<"
    names, formats, offsets = [], [], []
    for name in "xyz":
        f = fields[name]
        if f.datatype not in _DTYPES or f.count not in (0, 1):
            return None, f"field {name} is not one FLOAT32 or FLOAT64 (datatype {f.datatype}, count {f.count})"
        names.append(name)
        formats.append(order + _DTYPES[f.datatype])
        offsets.append(int(f.offset))
    step, width, height = int(msg.point_step), int(msg.width), int(msg.height)
    n = width * height
    if n == 0:
        return np.zeros((0, 3)), None
    itemsize = max(o + np.dtype(fm).itemsize for o, fm in zip(offsets, formats))
    if step < itemsize:
        return None, f"point_step {step} is shorter than the fields it holds ({itemsize} bytes)"
    row = int(msg.row_step) if msg.row_step else step * width
    if row < step * width or len(msg.data) < row * (height - 1) + step * width:
        return None, f"data holds {len(msg.data)} bytes, fewer than {height} rows of {width} points need"
    dtype = np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": step})
    try:
        buffer = np.frombuffer(msg.data, np.uint8)  # rclpy's array.array('B'), or bytes
    except TypeError:
        buffer = np.asarray(msg.data, np.uint8)     # a list (a deserialised message elsewhere)
    rows = [np.frombuffer(buffer[r * row: r * row + step * width].tobytes(), dtype) for r in range(height)] \
        if row != step * width else [np.frombuffer(buffer[: step * n].tobytes(), dtype)]
    records = np.concatenate(rows) if len(rows) > 1 else rows[0]
    return np.column_stack([records["x"], records["y"], records["z"]]).astype(float, copy=False), None


def xyz_cloud(points, frame_id: str, stamp=None):
    """A ``PointCloud2`` of ``(N, 3)`` (unorganised) or ``(H, W, 3)`` (organised) points, FLOAT32;
    ``is_dense`` when every point is finite."""
    from sensor_msgs.msg import PointCloud2, PointField
    points = np.asarray(points, np.float32)
    height, width = (points.shape[0], points.shape[1]) if points.ndim == 3 else (1, points.shape[0])
    msg = PointCloud2()
    msg.header.frame_id = frame_id
    if stamp is not None:
        msg.header.stamp = stamp
    msg.height, msg.width = height, width
    msg.fields = [PointField(name=name, offset=4 * k, datatype=PointField.FLOAT32, count=1)
                  for k, name in enumerate("xyz")]
    msg.is_bigendian = False
    msg.point_step, msg.row_step = 12, 12 * width
    msg.is_dense = bool(np.isfinite(points).all())
    # an array.array('B') is taken as it is; bytes would be converted element by element (0.1 s here)
    msg.data = array.array("B", np.ascontiguousarray(points.reshape(-1, 3)).tobytes())
    return msg
