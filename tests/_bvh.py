"""BVH text for tests (a test helper, not a test module)."""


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
