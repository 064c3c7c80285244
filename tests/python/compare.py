"""Compares a decoded ROS message (an object, or numpy arrays and lists
of them) with the JSON value of the same message; shared by the checks."""


def same(a, b):
    if isinstance(b, dict):
        return all(same(getattr(a, k), v) for k, v in b.items())
    if isinstance(b, list):
        if getattr(a, 'dtype', None) == 'int8' and all(isinstance(y, int) and y >= 0 for y in b):
            # rosbags decodes ROS 2's byte (an octet, 0..255) as int8.
            a = a.astype('uint8')
        a = list(a)
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
    if isinstance(b, float) or isinstance(a, float):
        return float(a) == float(b)  # the values are exact in binary
    if isinstance(b, bool):
        return bool(a) == b
    if isinstance(b, int):
        return int(a) == b
    return a == b
