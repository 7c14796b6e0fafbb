"""BVH text and independent BVH positions for tests (a test helper, not a test module)."""

import numpy as np
from scipy.spatial.transform import Rotation


def bvh_text(skeleton, frames, frame_time):
    """The BVH file of ``skeleton`` with the given frames.

    ``skeleton``: rows ``(name, parent, offset, channels)``, parents before children,
    ``channels`` a space-separated string or ``None`` for an End Site; the root is the row
    without a parent.
    """
    out = ["HIERARCHY"]

    def emit(name, depth):
        _, parent, offset, channels = next(j for j in skeleton if j[0] == name)
        pad = "\t" * depth
        out.append(
            pad + ("End Site" if channels is None else ("ROOT " if parent is None else "JOINT ") + name)
        )
        out.append(pad + "{")
        out.append(pad + "\tOFFSET " + " ".join(f"{v:.6f}" for v in offset))
        if channels is not None:
            out.append(pad + f"\tCHANNELS {len(channels.split())} {channels}")
        for child in (j[0] for j in skeleton if j[1] == name):
            emit(child, depth + 1)
        out.append(pad + "}")

    emit(next(j[0] for j in skeleton if j[1] is None), 0)
    out += ["MOTION", f"Frames: {len(frames)}", f"Frame Time: {frame_time:.6f}"]
    out += [" ".join(repr(float(v)) for v in row) for row in frames]
    return "\n".join(out) + "\n"


def scipy_positions(skeleton, row):
    """Each joint's and end site's position in one frame (degrees), SciPy rotations composed.

    Independent of rectipose: parent + R_parent (offset + position channels), with a joint's
    rotation the intrinsic product of its rotation channels in the order listed.
    """
    pos, rot, k = {}, {}, 0
    for name, parent, offset, channels in skeleton:
        p0 = np.zeros(3) if parent is None else pos[parent]
        r0 = np.eye(3) if parent is None else rot[parent]
        local, r = np.array(offset), np.eye(3)
        if channels:
            chans = channels.split()
            values = row[k : k + len(chans)]
            k += len(chans)
            for ch, v in zip(chans, values):
                if ch.endswith("position"):
                    local = local + v * np.eye(3)["XYZ".index(ch[0])]
            order = "".join(ch[0] for ch in chans if ch.endswith("rotation"))
            angles = [v for ch, v in zip(chans, values) if ch.endswith("rotation")]
            r = Rotation.from_euler(order, angles, degrees=True).as_matrix()  # intrinsic, in order
        pos[name] = p0 + r0 @ local
        rot[name] = r0 @ r
    return pos
