#!/usr/bin/env python3
"""An independent scorer of BVH motions: forward kinematics that shares no code with StyleBridge.

Checks a written transfer the way a user's own tools would read it (whole takes through
`coordinator transfer`, scored apart from `examples/evaluate`). Pure Python 3, no third-party
modules.

    fk_score.py [--json] FILE.bvh...   per file: frames, frame time, mean joint speed (m/s),
                                       mean joint acceleration magnitude (m/s^2), the hips'
                                       horizontal speed (m/s), non-finite values
    fk_score.py --per-joint FILE.bvh   mean acceleration of each joint (m/s^2)
    fk_score.py --self-test            known answers on synthetic files; exit 1 on a mismatch

Reading: HIERARCHY with ROOT / JOINT / End Site, OFFSET, CHANNELS in any order; position
channels replace the OFFSET's components; rotations are intrinsic in the written channel order,
in degrees; positions are taken to be centimetres. End Sites are not scored. Speed and
acceleration are finite differences at the file's frame time over every joint and frame.
"""
import json
import math
import os
import sys
import tempfile

CM_TO_M = 0.01


class Joint:
    def __init__(self, name, parent, end_site):
        self.name = name
        self.parent = parent
        self.end_site = end_site
        self.offset = [0.0, 0.0, 0.0]
        self.channels = []
        self.first_channel = 0


def parse_bvh(path):
    with open(path) as f:
        head, found, motion = f.read().partition("MOTION")
    if not found:
        raise ValueError(path + ": no MOTION section")
    tokens = head.split()
    if not tokens or tokens[0] != "HIERARCHY":
        raise ValueError(path + ": no HIERARCHY")
    joints, stack, pending, channels, i = [], [], None, 0, 1
    while i < len(tokens):
        t = tokens[i]
        if t in ("ROOT", "JOINT"):
            pending = Joint(tokens[i + 1], stack[-1] if stack else None, False)
            i += 2
        elif t == "End":
            pending = Joint(stack[-1].name + "_end", stack[-1], True)
            i += 2
        elif t == "{":
            stack.append(pending)
            joints.append(pending)
            i += 1
        elif t == "}":
            stack.pop()
            i += 1
        elif t == "OFFSET":
            stack[-1].offset = [float(v) for v in tokens[i + 1:i + 4]]
            i += 4
        elif t == "CHANNELS":
            n = int(tokens[i + 1])
            stack[-1].channels = tokens[i + 2:i + 2 + n]
            stack[-1].first_channel = channels
            channels += n
            i += 2 + n
        else:
            raise ValueError("%s: unexpected token %r" % (path, t))
    if stack:
        raise ValueError(path + ": unbalanced braces")
    lines = [ln.strip() for ln in motion.strip().splitlines() if ln.strip()]
    count = int(lines[0].split(":", 1)[1]) if lines and lines[0].startswith("Frames:") else None
    if len(lines) < 2 or not lines[1].startswith("Frame Time:"):
        raise ValueError(path + ": no Frames / Frame Time header")
    frame_time = float(lines[1].split(":", 1)[1])
    frames = [[float(v) for v in ln.split()] for ln in lines[2:]]
    for k, values in enumerate(frames):
        if len(values) != channels:
            raise ValueError("%s: frame %d has %d values, expected %d" %
                             (path, k, len(values), channels))
    if count != len(frames):
        raise ValueError("%s: header says %s frames, file has %d" % (path, count, len(frames)))
    return joints, frames, frame_time


def rotation(axis, degrees):
    c, s = math.cos(math.radians(degrees)), math.sin(math.radians(degrees))
    if axis == "X":
        return ((1, 0, 0), (0, c, -s), (0, s, c))
    if axis == "Y":
        return ((c, 0, s), (0, 1, 0), (-s, 0, c))
    return ((c, -s, 0), (s, c, 0), (0, 0, 1))


def matmul(a, b):
    return tuple(tuple(sum(a[r][k] * b[k][c] for k in range(3)) for c in range(3))
                 for r in range(3))


def apply(m, v):
    return tuple(m[r][0] * v[0] + m[r][1] * v[1] + m[r][2] * v[2] for r in range(3))


IDENTITY = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))


def forward_kinematics(joints, frame):
    """World positions (file units) of every joint, End Sites included, for one frame."""
    world = {}
    out = []
    for j in joints:
        local_t, local_r = list(j.offset), IDENTITY
        for k, name in enumerate(j.channels):
            value = frame[j.first_channel + k]
            if name.endswith("position"):
                local_t["XYZ".index(name[0])] = value
            elif name.endswith("rotation"):
                local_r = matmul(local_r, rotation(name[0], value))
            else:
                raise ValueError("unknown channel " + name)
        parent_r, parent_p = world[id(j.parent)] if j.parent else (IDENTITY, (0.0, 0.0, 0.0))
        d = apply(parent_r, local_t)
        p = (parent_p[0] + d[0], parent_p[1] + d[1], parent_p[2] + d[2])
        world[id(j)] = (matmul(parent_r, local_r), p)
        out.append(p)
    return out


def positions_m(joints, frames):
    scored = [i for i, j in enumerate(joints) if not j.end_site]
    return scored, [[tuple(c * CM_TO_M for c in forward_kinematics(joints, f)[i]) for i in scored]
                    for f in frames]


def acceleration(p, t, j, dt):
    return math.sqrt(sum((p[t + 1][j][k] - 2 * p[t][j][k] + p[t - 1][j][k]) ** 2
                         for k in range(3))) / dt ** 2


def score(path):
    joints, frames, dt = parse_bvh(path)
    scored, p = positions_m(joints, frames)
    n, m = len(p), len(scored)
    if n < 3:
        raise ValueError(path + ": fewer than 3 frames")
    speed = sum(math.dist(p[t + 1][j], p[t][j]) for t in range(n - 1) for j in range(m))
    accel = sum(acceleration(p, t, j, dt) for t in range(1, n - 1) for j in range(m))
    # The hips: the first scored child of the root (some rigs keep a static root node).
    hips = next((k for k, i in enumerate(scored) if joints[i].parent is joints[scored[0]]), 0)
    horizontal = sum(math.hypot(p[t + 1][hips][0] - p[t][hips][0],
                                p[t + 1][hips][2] - p[t][hips][2]) for t in range(n - 1))
    return {"file": path, "frames": n, "frame_time": dt, "joints": m,
            "speed": speed / ((n - 1) * m * dt), "accel": accel / ((n - 2) * m),
            "hips_horizontal_speed": horizontal / ((n - 1) * dt),
            "non_finite": sum(1 for f in frames for v in f if not math.isfinite(v))}


def per_joint(path):
    joints, frames, dt = parse_bvh(path)
    scored, p = positions_m(joints, frames)
    return {joints[i].name: sum(acceleration(p, t, k, dt) for t in range(1, len(p) - 1)) /
            (len(p) - 2) for k, i in enumerate(scored)}


def synthetic(order, angles, child_offset, frames=5, velocity=(0, 0, 0), frame_time=0.1):
    lines = ["HIERARCHY", "ROOT r", "{", "OFFSET 0 0 0",
             "CHANNELS %d Xposition Yposition Zposition %s" % (3 + len(order), " ".join(order)),
             "JOINT c", "{", "OFFSET %g %g %g" % child_offset,
             "CHANNELS 3 Zrotation Xrotation Yrotation", "End Site", "{", "OFFSET 0 0 0", "}",
             "}", "}", "MOTION", "Frames: %d" % frames, "Frame Time: %g" % frame_time]
    for t in range(frames):
        root = [v * t * frame_time for v in velocity]
        lines.append(" ".join(str(v) for v in root + list(angles) + [0, 0, 0]))
    f = tempfile.NamedTemporaryFile("w", suffix=".bvh", delete=False)
    f.write("\n".join(lines) + "\n")
    f.close()
    return f.name


def self_test():
    failures = 0

    def expect(what, got, want, tolerance=1e-9):
        nonlocal failures
        good = all(abs(a - b) <= tolerance for a, b in zip(got, want))
        failures += not good
        print("%-4s %s: got %s, want %s" % ("ok" if good else "FAIL", what,
                                             tuple(round(x, 9) for x in got), want))

    def child(order, angles, offset):
        path = synthetic(order, angles, offset)
        try:
            joints, frames, _ = parse_bvh(path)
            return forward_kinematics(joints, frames[0])[1]
        finally:
            os.unlink(path)

    expect("Y 90 turns +X to -Z", child(["Yrotation"], [90], (1, 0, 0)), (0, 0, -1))
    expect("X 90 turns +Y to +Z", child(["Xrotation"], [90], (0, 1, 0)), (0, 0, 1))
    expect("Z 90 turns +X to +Y", child(["Zrotation"], [90], (1, 0, 0)), (0, 1, 0))
    expect("written Z X is Rz Rx", child(["Zrotation", "Xrotation"], [90, 90], (0, 0, 1)),
           (1, 0, 0))
    expect("written X Z is Rx Rz", child(["Xrotation", "Zrotation"], [90, 90], (0, 0, 1)),
           (0, -1, 0))
    path = synthetic(["Yrotation"], [0], (0, 100, 0), frames=10, velocity=(200, 0, 0))
    try:
        r = score(path)
    finally:
        os.unlink(path)
    expect("a root at 200 cm/s: speed, acceleration, hips speed in m/s",
           (r["speed"], r["accel"], r["hips_horizontal_speed"]), (2, 0, 2))
    return failures == 0


def main(args):
    if args == ["--self-test"]:
        return 0 if self_test() else 1
    if args[:1] == ["--per-joint"]:
        for path in args[1:]:
            for name, value in per_joint(path).items():
                print("%s\t%s\t%.4f" % (path, name, value))
        return 0
    as_json = "--json" in args
    paths = [a for a in args if a != "--json"]
    if not paths:
        print(__doc__.strip(), file=sys.stderr)
        return 2
    status = 0
    for path in paths:
        try:
            r = score(path)
        except (OSError, ValueError) as e:
            r, status = {"file": path, "error": str(e)}, 1
        print(json.dumps(r) if as_json else r)
    return status


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
