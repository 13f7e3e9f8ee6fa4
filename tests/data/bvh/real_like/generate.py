#!/usr/bin/env python3
"""Writes the real_like/*.bvh fixtures: the hierarchies, naming, channel layouts, units, axes and
text quirks of BVH files exported by real tools and datasets (see README.md for the source of
each), with our own procedural walking motion instead of the original capture data.

Usage: python3 generate.py [OUT_DIR]   (default: the directory of this script)

Deterministic: the same script writes the same bytes. The motion is a simple walk: the root
moves along a slowly turning path with a small bounce, sway and lean; each leg swings as a
pendulum whose stance speed matches the root speed (so feet are nearly planted), knees flex in
swing, arms hang and swing opposite to the legs, the spine twists a little.
"""

import math
import os
import sys

# ---- small rotation math (row-major 3x3 matrices; v_world = R v_local) -----------------------


def mat_mul(a, b):
    return [[sum(a[i][k] * b[k][j] for k in range(3)) for j in range(3)] for i in range(3)]


def mat_vec(a, v):
    return [sum(a[i][k] * v[k] for k in range(3)) for i in range(3)]


def transpose(a):
    return [[a[j][i] for j in range(3)] for i in range(3)]


def rot(axis, angle):
    c, s = math.cos(angle), math.sin(angle)
    if axis == "X":
        return [[1, 0, 0], [0, c, -s], [0, s, c]]
    if axis == "Y":
        return [[c, 0, s], [0, 1, 0], [-s, 0, c]]
    return [[c, -s, 0], [s, c, 0], [0, 0, 1]]


IDENTITY = [[1, 0, 0], [0, 1, 0], [0, 0, 1]]
AXIS = {"X": 0, "Y": 1, "Z": 2}


def euler_from_matrix(order, r):
    """Angles (radians) with r = R_order[0](a) R_order[1](b) R_order[2](c) (BVH channel order)."""
    i, j, k = (AXIS[c] for c in order)
    even = (i, j, k) in ((0, 1, 2), (1, 2, 0), (2, 0, 1))
    e = 1.0 if even else -1.0
    b = math.asin(max(-1.0, min(1.0, e * r[i][k])))
    a = math.atan2(-e * r[j][k], r[k][k])
    c = math.atan2(-e * r[i][j], r[i][i])
    return a, b, c


def matrix_from_euler(order, angles):
    m = IDENTITY
    for axis, angle in zip(order, angles):
        m = mat_mul(m, rot(axis, angle))
    return m


def close(a, b, tol=1e-9):
    return all(abs(a[i][j] - b[i][j]) < tol for i in range(3) for j in range(3))


def rotation_channels_order(channels):
    return "".join(c[0] for c in channels if c.endswith("rotation"))


# ---- hierarchy description ----------------------------------------------------------------


class J:
    """One joint: name, OFFSET (file units), CHANNELS, End Site offset, body segment, children.

    seg names the body part the animation drives: root, hip_l/hip_r (thigh), knee_l/knee_r,
    ankle_l/ankle_r, arm_l/arm_r (upper arm), elbow_l/elbow_r, spine, head, or None (follows
    its parent).
    """

    def __init__(self, name, offset, channels, children=(), end=None, seg=None, raw_lines=None):
        self.name = name
        self.offset = offset
        self.channels = channels
        self.children = list(children)
        self.end = end
        self.seg = seg
        self.raw_lines = raw_lines or {}  # per-line formatting overrides ("offset", "channels")


def flatten(root):
    out = []

    def walk(j, parent):
        out.append((j, parent))
        for c in j.children:
            walk(c, j)

    walk(root, None)
    return out


R3 = ["Zrotation", "Xrotation", "Yrotation"]


def ch(order, positions=False):
    rots = [a + "rotation" for a in order]
    return (["Xposition", "Yposition", "Zposition"] if positions else []) + rots


# ---- the motion ----------------------------------------------------------------------------


class Walk:
    speed = 1.1          # m/s
    cadence = 1.8        # steps per second (a stride is two steps)
    turn_rate = 0.35     # rad/s
    heading0 = 2.6       # rad: starts near 150 degrees so the heading wraps past 180
    knee_flex = math.radians(55)
    arm_swing = 0.7      # of the leg swing
    arms_down = math.radians(72)


def generate(spec):
    joints = flatten(spec["root"])
    names = [j.name for j, _ in joints]
    assert len(set(names)) == len(names), spec["file"]
    index = {j.name: i for i, (j, _) in enumerate(joints)}
    parent = [index[p.name] if p is not None else -1 for _, p in joints]
    unit = spec["unit"]  # metres per file unit
    fps = spec["fps"]
    frames = spec["frames"]
    family_rot = spec.get("family_rot", {})  # seg family -> rotation relative to root base
    root_base = spec.get("root_base", IDENTITY)
    world = spec.get("world", "y")  # y | zup_rest (rest and motion Z-up) | zup_motion | minus_y

    # Base (upright, T-pose) world rotation of every joint in the Y-up body frame.
    seg_of = []
    for j, p in joints:
        s = j.seg
        if s is None and p is not None:
            s = seg_of[index[p.name]]
        seg_of.append(s)
    base = []
    for i, (j, p) in enumerate(joints):
        fam = (seg_of[i] or "root").split("_")[0] if seg_of[i] else "root"
        side = seg_of[i].split("_")[1] if seg_of[i] and "_" in seg_of[i] else ""
        key = fam + ("_" + side if side else "")
        r = family_rot.get(key, family_rot.get(fam, IDENTITY))
        base.append(mat_mul(root_base, r))
    # A joint that only follows its parent keeps the parent's base rotation.
    for i, (j, p) in enumerate(joints):
        if j.seg is None and p is not None:
            base[i] = base[index[p.name]]

    offsets_m = [[c * unit for c in j.offset] for j, _ in joints]
    # A static dummy root (Bandai Namco's joint_Root) stays at the origin; its child moves.
    motion_root = 1 if spec.get("static_root") else 0
    root_moves = any(c.endswith("position") for c in joints[motion_root][0].channels)
    if motion_root:
        base[0] = IDENTITY

    def rest_world(rotations):
        pos = [None] * len(joints)
        wrot = [None] * len(joints)
        for i in range(len(joints)):
            if i <= motion_root:
                pos[i] = [0.0, 0.0, 0.0]
                wrot[i] = rotations[i]
            else:
                p = parent[i]
                off = mat_vec(wrot[p], offsets_m[i])
                pos[i] = [pos[p][a] + off[a] for a in range(3)]
                wrot[i] = rotations[i]
        return pos

    upright = rest_world(base)
    foot_i = next(i for i, s in enumerate(seg_of) if s == "ankle_l" and joints[i][0].seg == "ankle_l")
    hip_i = next(i for i, s in enumerate(seg_of) if s == "hip_l" and joints[i][0].seg == "hip_l")
    leg = upright[hip_i][1] - upright[foot_i][1]
    assert leg > 0.3, (spec["file"], leg)
    # Lowest point of the upright figure (end sites included): the root height above the floor.
    lowest = min(p[1] for p in upright)
    for i, (j, _) in enumerate(joints):
        if j.end is not None:
            e = mat_vec(base[i], [c * unit for c in j.end])
            lowest = min(lowest, upright[i][1] + e[1])
    root_height = -lowest + 0.01

    w = Walk()
    stride_freq = w.cadence / 2
    omega = 2 * math.pi * stride_freq
    amplitude = w.speed / (leg * omega)  # stance foot speed matches the root: feet nearly planted

    conv = {"y": IDENTITY, "zup_rest": rot("X", math.pi / 2), "zup_motion": rot("X", math.pi / 2),
            "minus_y": rot("X", math.pi)}[world]
    conv_t = transpose(conv)

    rows = []
    x = spec.get("start", [0.3, 0.0, -0.2])[0]
    z = spec.get("start", [0.3, 0.0, -0.2])[2]
    for f in range(frames):
        t = f / fps
        phase = omega * t
        heading = w.heading0 + w.turn_rate * t
        if f > 0 and root_moves:
            x += math.sin(heading) * w.speed / fps
            z += math.cos(heading) * w.speed / fps
        y = root_height + 0.02 * math.cos(2 * phase) + spec.get("y_shift", 0.0)
        swing = {"l": amplitude * math.sin(phase), "r": amplitude * math.sin(phase + math.pi)}
        flex = {"l": w.knee_flex * max(0.0, math.cos(phase)) ** 1.5,
                "r": w.knee_flex * max(0.0, math.cos(phase + math.pi)) ** 1.5}
        delta = []
        for i in range(len(joints)):
            s = joints[i][0].seg
            d = IDENTITY
            if s == "root":
                d = mat_mul(rot("Y", heading), mat_mul(rot("X", 0.06), rot("Z", 0.04 * math.sin(phase))))
            elif s in ("hip_l", "hip_r"):
                d = rot("X", -swing[s[-1]])
            elif s in ("knee_l", "knee_r"):
                d = rot("X", flex[s[-1]])
            elif s in ("ankle_l", "ankle_r"):
                d = rot("X", -0.35 * flex[s[-1]])
            elif s == "arm_l":
                down = 0.0 if spec.get("arms_down") else -w.arms_down
                d = mat_mul(rot("X", w.arm_swing * swing["r"]), rot("Z", down))
            elif s == "arm_r":
                down = 0.0 if spec.get("arms_down") else w.arms_down
                d = mat_mul(rot("X", w.arm_swing * swing["l"]), rot("Z", down))
            elif s in ("elbow_l", "elbow_r"):
                d = rot("X", -0.25 - 0.1 * math.sin(phase))
            elif s == "spine":
                d = rot("Y", 0.08 * math.sin(phase))
            elif s == "head":
                d = rot("X", 0.04 * math.sin(2 * phase))
            delta.append(d)
        values = []
        for i, (j, p) in enumerate(joints):
            if i < motion_root:
                local = IDENTITY
                position = [0.0, 0.0, 0.0]
            elif i == motion_root:
                local = mat_mul(delta[i], base[i])
                position = [x, y, z]
                if world in ("zup_rest",):
                    local = mat_mul(conv, mat_mul(local, conv_t))
                    position = mat_vec(conv, position)
                elif world in ("zup_motion", "minus_y"):
                    local = mat_mul(conv, local)
                    position = mat_vec(conv, position)
            else:
                local = mat_mul(transpose(base[parent[i]]), mat_mul(delta[i], base[i]))
                if world == "zup_rest":
                    local = mat_mul(conv, mat_mul(local, conv_t))
                position = None
            order = rotation_channels_order(j.channels)
            if len(order) == 3:
                angles = euler_from_matrix(order, local)
                assert close(matrix_from_euler(order, angles), local, 1e-9)
            else:
                # Fewer than three rotation channels: only what this joint's channels can say.
                angles = [0.0] * len(order)
            k = 0
            for c in j.channels:
                if c.endswith("position"):
                    a = AXIS[c[0]]
                    if i <= motion_root:
                        v = position[a] / unit + spec.get("root_offset_in_channels", [0, 0, 0])[a]
                    else:
                        v = j.offset[a] + spec.get("position_noise", 0.0) * (1 + a)
                    values.append(v)
                else:
                    values.append(math.degrees(angles[k]))
                    k += 1
        rows.append(values)
    return joints, rows


# ---- writing -------------------------------------------------------------------------------


def write(spec, joints, rows, out_dir):
    fmt = spec.get("number", lambda v: "%.6f" % v)
    nl = spec.get("newline", "\n")
    indent_unit = spec.get("indent", "\t")
    lines = ["HIERARCHY"]
    world = spec.get("world", "y")
    conv = rot("X", math.pi / 2) if world == "zup_rest" else IDENTITY

    def offset_text(values):
        values = mat_vec(conv, values) if world == "zup_rest" else values
        return spec.get("offset_sep", " ").join(spec.get("offset_number", fmt)(v) for v in values)

    level = spec.get("indent_depth", lambda d: d)

    def emit(j, depth):
        ind = indent_unit * level(depth)
        keyword = "ROOT" if depth == 0 else "JOINT"
        lines.append("%s%s %s" % (ind, keyword, j.name))
        lines.append(ind + "{")
        inner = indent_unit * level(depth + 1)
        off = j.raw_lines.get("offset_indent", inner)
        lines.append("%sOFFSET%s%s" % (off, spec.get("offset_lead", " "), offset_text(j.offset)))
        chan_indent = j.raw_lines.get("channels_indent", inner)
        trailing = spec.get("root_channels_trailing" if depth == 0 else "channels_trailing", "")
        chan = "%sCHANNELS %d %s%s" % (chan_indent, len(j.channels), " ".join(j.channels), trailing)
        lines.append(chan)
        for c in j.children:
            emit(c, depth + 1)
        if j.end is not None:
            end_ind = indent_unit * level(depth + 1)
            lines.append(end_ind + spec.get("end_site", "End Site"))
            lines.append(end_ind + "{")
            lines.append("%s%sOFFSET %s" % (end_ind, spec.get("end_offset_indent", indent_unit),
                                            offset_text(j.end)))
            lines.append(end_ind + "}")
        lines.append(ind + "}")

    emit(spec["root"], 0)
    lines.append("MOTION")
    declared = len(rows) - spec.get("extra_frame_lines", 0)
    lines.append(spec.get("frames_line", "Frames: %d") % declared)
    lines.append(spec.get("frame_time_line", "Frame Time: %s") % spec.get("frame_time", "%.6f" % (1 / spec["fps"])))
    sep = spec.get("value_sep", " ")
    for r in rows:
        lines.append(sep.join(fmt(v) for v in r) + spec.get("motion_trailing", ""))
    text = nl.join(lines) + nl + spec.get("tail", "")
    path = os.path.join(out_dir, spec["file"])
    with open(path, "w", newline="") as f:
        f.write(text)
    return path, len(text)


# ---- the fixtures --------------------------------------------------------------------------


def g6(v):
    """'%g' with six significant digits: 1.87007e-05 style, as Bandai Namco's files."""
    s = "%g" % v
    return "0" if s in ("-0", "0") else s


def upper_e(v):
    """Long decimals with an upper-case exponent for tiny values, as Poser/DAZ exports."""
    if v != 0 and abs(v) < 1e-4:
        return ("%.5E" % v).replace("E-0", "E-")
    return ("%.12f" % v).rstrip("0").rstrip(".") if v != 0 else "0"


def cmu_cgspeed():
    zyx = ch("ZYX")
    J_ = lambda n, o, s=None, c=(), e=None: J(n, o, zyx, c, e, s)
    hand = lambda side, sgn: J_(
        side + "Hand", [3.48 * sgn, 0, 0], None,
        [J_(side + "FingerBase", [0, 0, 0], None, [J_(("L" if sgn > 0 else "R") + "Fingers", [0.71 * sgn, 0, 0], None, (), [0.57 * sgn, 0, 0])]),
         J_(("L" if sgn > 0 else "R") + "Thumb", [0, 0, 0], None, (), [0.58 * sgn, 0, 0.58])])
    arm = lambda side, sgn: J_(side + "Shoulder", [0, 0, 0], None, [J_(
        side + "Arm", [3.3 * sgn, 1.25, -0.35], "arm_" + side[0].lower(),
        [J_(side + "ForeArm", [5.1 * sgn, 0, 0], "elbow_" + side[0].lower(), [hand(side, sgn)])])])
    leg = lambda side, sgn: J_(("L" if sgn > 0 else "R") + "HipJoint", [0, 0, 0], None, [J_(
        side + "UpLeg", [1.33 * sgn, -1.79, 0.84], "hip_" + side[0].lower(),
        [J_(side + "Leg", [2.5 * sgn, -6.86, 0], "knee_" + side[0].lower(),
            [J_(side + "Foot", [2.56 * sgn, -7.05, 0], "ankle_" + side[0].lower(),
                [J_(side + "ToeBase", [0.16 * sgn, -0.44, 2.34], None, (), [0, 0, 1.2])])])])])
    root = J("Hips", [0, 0, 0], ch("ZYX", True), [
        leg("Left", 1), leg("Right", -1),
        J_("LowerBack", [0, 0, 0], "spine", [J_("Spine", [0.03, 2.04, -0.19], None, [J_(
            "Spine1", [0.06, 2.05, -0.04], None,
            [J_("Neck", [0, 0, 0], None, [J_("Neck1", [-0.05, 1.75, 0.17], None,
                                              [J_("Head", [0.1, 1.76, -0.12], "head", (), [0.04, 1.77, -0.06])])]),
             arm("Left", 1), arm("Right", -1)])])])], seg="root")
    # The legs of this rig slope outwards in the rest pose (LeftLeg offset 2.5, -6.86): fine.
    return dict(file="cmu_cgspeed.bvh", root=root, unit=0.056444, fps=120, frames=100,
                frame_time=".0083333", root_channels_trailing=" ", number=lambda v: "%.4f" % v,
                offset_number=lambda v: "%.5f" % v if v else "0")


def cmu_3dsmax():
    zyx, zxy = ch("ZYX"), ch("ZXY")
    raw = {"offset_indent": "", "channels_indent": ""}
    hand = lambda side, sgn, l: J(("lhand" if sgn > 0 else "rhand"), [0, 0, 0], zxy, [
        J(side[0] + "Fingers", [0, -0.64, 0], zxy, (), [0, -0.52, 0], raw_lines=raw),
        J(side[0] + "Thumb", [0, 0, 0], zxy, (), [0, -0.52, 0.52], raw_lines=raw)], raw_lines={"channels_indent": ""})
    arm = lambda side, sgn: J(side + "Collar", [0, 0, 0], zyx, [J(
        side + "Shoulder", [2.95 * sgn, 1.4, -0.1], zxy,
        [J(side + "Elbow", [0, -4.35, 0], zxy,
           [J(side + "Wrist", [0, -3.35, 0], zxy, [hand(side, sgn, 0)], raw_lines=raw)], seg="elbow_" + side[0].lower(), raw_lines=raw)],
        seg="arm_" + side[0].lower(), raw_lines={"channels_indent": ""})])
    leg = lambda side, sgn: J(side[0] + "HipJoint", [0, 0, 0], zyx, [J(
        side + "Hip", [1.22 * sgn, -1.64, 0.72], zyx,
        [J(side + "Knee", [2.48 * sgn, -6.81, 0], zyx,
           [J(side + "Ankle", [2.37 * sgn, -6.53, 0], zyx,
              [J(side + "Toe", [0.16 * sgn, -0.44, 2.1], zyx, (), [0, 0, 1.1])], seg="ankle_" + side[0].lower())],
           seg="knee_" + side[0].lower())], seg="hip_" + side[0].lower())])
    root = J("Hips", [0, 0, 0], ch("ZYX", True), [
        leg("Left", 1), leg("Right", -1),
        J("lowerback", [0, 0, 0], zyx, [J("Chest", [-0.02, 1.99, 0], zyx, [J(
            "Chest2", [-0.01, 1.99, -0.01], zyx,
            [J("lowerneck", [0, 0, 0], zyx, [J("Neck", [0, 1.61, 0.11], zyx,
                                               [J("Head", [-0.01, 1.6, 0.01], zyx, (), [0, 1.63, -0.01], seg="head")])]),
             arm("Left", 1), arm("Right", -1)])])], seg="spine")], seg="root")
    return dict(file="cmu_3dsmax.bvh", root=root, unit=0.056444, fps=120, frames=100, arms_down=True,
                frame_time=".0083333", number=lambda v: "%.4f" % v)


def cmu_scaled_metres():
    spec = cmu_3dsmax()
    spec = dict(spec)
    spec.update(file="cmu_scaled_metres.bvh", unit=1.0, frame_time="0.008333")

    def scale(j):
        j.offset = [v * 0.056444 for v in j.offset]
        if j.end is not None:
            j.end = [v * 0.056444 for v in j.end]
        j.raw_lines = {}
        for c in j.children:
            scale(c)

    scale(spec["root"])
    spec["number"] = lambda v: "%.5f" % v
    return spec


def mixamo(file="mixamo.bvh", prefix="mixamorig:", frames=60, extra_frame_lines=0, frames_line="Frames: %d"):
    zyx = ch("ZYX")
    P = prefix

    def finger(side, sgn, name, o1, o2, o3, end):
        return J(P + side + "Hand" + name + "1", o1, zyx, [J(P + side + "Hand" + name + "2", o2, zyx, [
            J(P + side + "Hand" + name + "3", o3, zyx, (), end)])])

    def arm(side, sgn):
        fingers = [finger(side, sgn, "Middle", [12.66 * sgn, -1.4, 0.95], [3.61 * sgn, -0.17, 0.08], [3.4 * sgn, -0.63, 0.11], [3.62 * sgn, -0.65, 0.12]),
                   finger(side, sgn, "Thumb", [3.33 * sgn, -2.05, 3.58], [3.49 * sgn, -1.48, 2.85], [3.41 * sgn, -1.77, 2.11], [2.72 * sgn, -1.16, 1.79]),
                   finger(side, sgn, "Index", [11.97 * sgn, -1.11, 3.73], [3.84 * sgn, -0.64, -0.03], [3.33 * sgn, -0.74, -0.01], [2.97 * sgn, -0.8, 0]),
                   finger(side, sgn, "Ring", [12.17 * sgn, -1.68, -1.28], [3.59 * sgn, -0.24, -0.08], [3.29 * sgn, -0.33, -0.06], [3.54 * sgn, -0.92, -0.02]),
                   finger(side, sgn, "Pinky", [11.05 * sgn, -2.19, -3.8], [4.12 * sgn, -0.3, 0.12], [2.58 * sgn, -0.26, 0.08], [2.9 * sgn, -0.34, 0.1])]
        return J(P + side + "Shoulder", [6.11 * sgn, 9.11, 0.71], zyx, [J(
            P + side + "Arm", [12.65 * sgn, -0.34, -2.6], zyx,
            [J(P + side + "ForeArm", [27.35 * sgn, -0.96, -1.4], zyx,
               [J(P + side + "Hand", [27.56 * sgn, -0.71, 1.55], zyx, fingers)], seg="elbow_" + side[0].lower())],
            seg="arm_" + side[0].lower())])

    def leg(side, sgn):
        return J(P + side + "UpLeg", [9.12 * sgn, -6.66, -0.06], zyx, [J(
            P + side + "Leg", [0, -40.56, -1.77], zyx,
            [J(P + side + "Foot", [0.5 * -sgn, -41.96, -3.35], zyx,
               [J(P + side + "ToeBase", [0.37 * sgn, -10.49, 12.64], zyx, (), [0, 0, 9.99])], seg="ankle_" + side[0].lower())],
            seg="knee_" + side[0].lower())], seg="hip_" + side[0].lower())

    head = J(P + "Head", [0, 10.32, 3.14], zyx, [
        J(P + "HeadTop_End", [0, 18.47, 6.64], zyx, (), [0, 0, 0]),
        J(P + "LeftEye", [2.95, 7.68, 9.12], zyx, (), [0, 0, 0]),
        J(P + "RightEye", [-2.94, 7.68, 9.12], zyx, (), [0, 0, 0])], seg="head")
    root = J(P + "Hips", [0, 0, 0], ch("ZYX", True), [
        J(P + "Spine", [0, 9.92, -1.23], zyx, [J(P + "Spine1", [0, 11.65, -1.42], zyx, [J(
            P + "Spine2", [0, 13.36, -1.63], zyx,
            [J(P + "Neck", [0, 15.03, 0.79], zyx, [head]), arm("Left", 1), arm("Right", -1)])])], seg="spine"),
        leg("Right", -1), leg("Left", 1)], seg="root")
    return dict(file=file, root=root, unit=0.01, fps=30, frames=frames, frame_time="0.0333333",
                number=lambda v: "%.4f" % v, offset_lead="\t", offset_sep="\t",
                extra_frame_lines=extra_frame_lines, frames_line=frames_line)


def rokoko():
    # Rokoko Studio's "Mixamo" export preset: Mixamo joint names without the namespace, and one
    # frame line more than 'Frames:' declares.
    spec = mixamo(file="rokoko_extra_frame.bvh", prefix="", frames=61, extra_frame_lines=1)
    spec["number"] = lambda v: "%.3f" % v
    return spec


def bandai_namco():
    zxy6 = ch("ZXY", True)
    # Rest pose with every bone along the parent's X axis; the base rotations stand it up.
    # Right-side bones point along -X (their offsets are negative), so the right chain keeps the
    # root's base where the left one turns by 180 degrees.
    fam = {"root": IDENTITY, "spine": IDENTITY, "head": IDENTITY,
           "hip_l": rot("Z", math.pi), "knee_l": rot("Z", math.pi), "ankle_l": rot("Y", -math.pi / 2),
           "hip_r": IDENTITY, "knee_r": IDENTITY, "ankle_r": rot("Y", math.pi / 2),
           "collar": rot("Z", -math.pi / 2), "arm": rot("Z", -math.pi / 2), "elbow": rot("Z", -math.pi / 2)}
    # Root base: X -> up, Y -> right (-X of the body), Z -> forward.
    root_base = rot("Z", math.pi / 2)

    def arm(s, sgn):
        return J("Shoulder_" + s, [12.99, -4.98 * sgn, -0.24], zxy6, [J(
            "UpperArm_" + s, [5.35 * sgn, 0, 0], zxy6,
            [J("LowerArm_" + s, [24.33 * sgn, 1.87007e-05, 0], zxy6,
               [J("Hand_" + s, [22.29 * sgn, 0, 0], zxy6, (), [0, 0, 0])], seg="elbow_" + s.lower())],
            seg="arm_" + s.lower())], seg="collar_" + s.lower())

    def leg(s, sgn):
        return J("UpperLeg_" + s, [-2.19, -6.47 * sgn, 0], zxy6, [J(
            "LowerLeg_" + s, [39.08 * sgn, 0, -1.23785e-05], zxy6,
            [J("Foot_" + s, [40.99 * sgn, 0, -1.26872e-05], zxy6,
               [J("Toes_" + s, [11.75 * sgn, 0, 0], zxy6, (), [0, 0, 0])], seg="ankle_" + s.lower())],
            seg="knee_" + s.lower())], seg="hip_" + s.lower())

    hips = J("Hips", [0.847027, 93.984, -452.225], zxy6, [
        J("Spine", [15.74, 0, 0], zxy6, [J("Chest", [8.98, -0.41, 0], zxy6, [
            J("Neck", [16.38, 0, 0], zxy6, [J("Head", [6.46, 0, 0], zxy6, (), [0, 0, 0], seg="head")]),
            arm("L", 1), arm("R", -1)])], seg="spine"),
        leg("L", 1), leg("R", -1)], seg="root")
    root = J("joint_Root", [0, 0, 0], zxy6, [hips])
    return dict(file="bandai_namco.bvh", root=root, unit=0.01, fps=30, frames=90, family_rot=fam,
                root_base=root_base, number=g6, offset_number=g6, indent="  ",
                frames_line="Frames:\t%d", frame_time_line="Frame Time:\t%s", frame_time="0.0333333",
                position_noise=5.1072e-06, motion_trailing=" ", static_root=True)


def lafan1():
    zyx = ch("ZYX")
    # Rest pose with bones along X (LeftUpLeg sideways along Z); root base X -> up, Y -> forward,
    # Z -> left (the body's +X).
    root_base = mat_mul(rot("Z", math.pi / 2), rot("X", math.pi / 2))
    leg_rot = rot("Z", math.pi)
    fam = {"hip": leg_rot, "knee": leg_rot, "ankle": rot("Z", math.pi / 2),
           "collar_l": rot("Y", -math.pi / 2), "arm_l": rot("Y", -math.pi / 2), "elbow_l": rot("Y", -math.pi / 2),
           "collar_r": rot("Y", math.pi / 2), "arm_r": rot("Y", math.pi / 2), "elbow_r": rot("Y", math.pi / 2)}

    def leg(s, sgn):
        return J(s + "UpLeg", [0.10, 1.86, 10.55 * sgn], zyx, [J(
            s + "Leg", [43.5, 0, 0], zyx,
            [J(s + "Foot", [42.37, 0, 0], zyx, [J(s + "Toe", [17.3, 0, 0], zyx, (), [5, 0, 0])],
               seg="ankle_" + s[0].lower())], seg="knee_" + s[0].lower())], seg="hip_" + s[0].lower())

    def arm(s, sgn):
        return J(s + "Shoulder", [11.6, -0.27, 3.47 * sgn], zyx, [J(
            s + "Arm", [15.18, 0, 0], zyx,
            [J(s + "ForeArm", [26.2, 0, 0], zyx, [J(s + "Hand", [25.82, 0, 0], zyx, (), [8, 0, 0])],
               seg="elbow_" + s[0].lower())], seg="arm_" + s[0].lower())], seg="collar_" + s[0].lower())

    root = J("Hips", [-42.2, 91.61, -40.07], ch("ZYX", True), [
        leg("Left", 1), leg("Right", -1),
        J("Spine", [6.9, -2.6, 0], zyx, [J("Spine1", [12.59, 0, 0], zyx, [J("Spine2", [12.34, 0, 0], zyx, [
            J("Neck", [25.83, 0, 0], zyx, [J("Head", [11.77, 0, 0], zyx, (), [10, 0, 0], seg="head")]),
            arm("Left", 1), arm("Right", -1)])])], seg="spine")], seg="root")
    return dict(file="lafan1.bvh", root=root, unit=0.01, fps=30, frames=120, family_rot=fam,
                root_base=root_base, frame_time="0.033333", number=lambda v: "%.6f" % v)


def poser_daz():
    zyx = ["Zrotation", "Yrotation", "Xrotation"]

    def arm(s, sgn):
        return J(s + "collar", [2.68 * sgn, 19.26, -4.88], zyx, [J(
            s + "shldr", [8.78 * sgn, -1.95, 1.46], zyx,
            [J(s + "forearm", [28.17 * sgn, -1.71, 0.49], zyx,
               [J(s + "hand", [22.59 * sgn, 0.77, 7.07], zyx, (), [11.25 * sgn, 1.18, 3.41])],
               seg="elbow_" + s)], seg="arm_" + s)])

    def leg(s, sgn):
        return J(s + "buttock", [8.78 * sgn, 4.35, 1.22], zyx, [J(
            s + "thigh", [0, -1.71, -2.19], zyx,
            [J(s + "shin", [0, -36.82, 0.73], zyx,
               [J(s + "foot", [0.73 * sgn, -45.11, -5.12], zyx, (), [-1.12 * sgn, -3.7, 12.1], seg="ankle_" + s)],
               seg="knee_" + s)], seg="hip_" + s)])

    root = J("hip", [0, 0, 0], zyx, [
        J("abdomen", [0, 20.69, -0.73], zyx, [J("chest", [0, 11.7, -0.49], zyx, [
            J("neck", [0, 22.19, -2.19], zyx, (), [0, 10, 0], seg="head"),
            arm("r", -1), arm("l", 1)])], seg="spine"),
        leg("r", -1), leg("l", 1)], seg="root",
        )
    # The root block and the root's children start in column 0 (one level less than the depth).
    return dict(file="poser_daz.bvh", root=root, unit=0.01, fps=120, frames=100, number=upper_e,
                frame_time="0.00833333", channels_trailing=" ", root_channels_trailing=" ",
                indent_depth=lambda d: max(0, d - 1))


def mocapnet_daz():
    zxy = ch("ZXY")

    def hand(s, sgn):
        def f(n, o1, o2, end):
            return J(s + n + "1", o1, zxy, [J(s + n + "2", o2, zxy, (), end)])
        return J(s + "Hand", [22.59 * sgn, 0.77, 7.07], zxy, [
            f("Thumb", [1.22 * sgn, -0.49, 3.41], [3.37 * sgn, -0.52, 3.41], [1.78 * sgn, -1.18, 1.43]),
            f("Index", [7.76 * sgn, 0.94, 5.61], [2.54 * sgn, -0.88, 1.57], [1.63 * sgn, -0.23, 1.17]),
            f("Mid", [8.25 * sgn, 1.18, 3.41], [3.1 * sgn, -0.59, 1.06], [2.49 * sgn, -0.33, 0.84]),
            f("Ring", [8.83 * sgn, 0.55, 1.52], [2.61 * sgn, -0.82, -0.02], [2.34 * sgn, -0.29, 0.17]),
            f("Pinky", [8.27 * sgn, -0.05, -0.46], [1.83 * sgn, -0.65, -0.7], [1.69 * sgn, -0.52, -0.61])])

    def arm(s, sgn):
        return J(s + "Collar", [2.68 * sgn, 19.26, -4.88], zxy, [J(
            s + "Shldr", [8.78 * sgn, -1.95, 1.46], zxy,
            [J(s + "ForeArm", [28.17 * sgn, -1.71, 0.49], zxy, [hand(s, sgn)], seg="elbow_" + s)],
            seg="arm_" + s)])

    def leg(s, sgn):
        return J(s + "Buttock", [8.78 * sgn, 4.35, 1.22], zxy, [J(
            s + "Thigh", [0, -1.71, -2.19], zxy,
            [J(s + "Shin", [0, -36.82, 0.73], zxy,
               [J(s + "Foot", [0.73 * sgn, -45.11, -5.12], zxy, (), [-1.12 * sgn, -3.7, 12.1], seg="ankle_" + s)],
               seg="knee_" + s)], seg="hip_" + s)])

    head = J("head", [-0.24, 7.07, 1.22], zxy, [
        J("leftEye", [4.15, 8.05, 8.05], zxy, (), [1, 0, 0]),
        J("rightEye", [-3.66, 8.05, 8.05], zxy, (), [1, 0, 0])], seg="head")
    root = J("hip", [0, 0, 0], ch("ZYX", True), [
        J("abdomen", [0, 20.69, -0.73], zxy, [J("chest", [0, 11.7, -0.49], zxy, [
            J("neck", [0, 22.19, -2.19], zxy, [head]), arm("r", -1), arm("l", 1)])], seg="spine"),
        leg("r", -1), leg("l", 1)], seg="root")
    return dict(file="mocapnet_daz.bvh", root=root, unit=0.01, fps=25, frames=1, indent="  ",
                frames_line="Frames: %d ", frame_time="0.04", number=lambda v: "%.4f" % v,
                motion_trailing=" ", start=[-0.37, 0, -1.1], y_shift=-1.0)


def mocapbank():
    zxy = ch("ZXY")

    def arm(s, sgn):
        return J(s + "Collar", [-0.07, 16.88, 0.3], zxy, [J(
            s + "Shoulder", [16.0 * sgn, -3.08, 2.05], zxy,
            [J(s + "Elbow", [2.62 * sgn, -25.42, 1.72], zxy,
               [J(s + "Wrist", [2.36 * sgn, -22.47, 1.05], zxy, (), [1.49 * sgn, -13.99, 1.15])],
               seg="elbow_" + s[0].lower())], seg="arm_" + s[0].lower())])

    def leg(s, sgn, x):
        return J(s + "Hip", [x, -0.04, 3.54], zxy, [J(
            s + "Knee", [-0.54 * sgn, -48.84, 0.31], zxy,
            [J(s + "Ankle", [0.2 * sgn, -38.49, -4.29], zxy, (), [1.19 * sgn, -7.45, 17.81], seg="ankle_" + s[0].lower())],
            seg="knee_" + s[0].lower())], seg="hip_" + s[0].lower())

    root = J("Hips", [0, 0, 0], ch("ZXY", True), [
        J("Chest", [-0.17, 10.29, 0.13], zxy, [J("Chest2", [0.32, 15.82, -2.64], zxy, [
            arm("Left", 1), arm("Right", -1),
            J("Neck", [-0.07, 16.88, 0.3], zxy, [J("Head", [0.13, 11.41, 4.71], zxy, (), [0.05, 18.04, 0.34], seg="head")])])],
          seg="spine"),
        leg("Left", 1, 9.32), leg("Right", -1, -10.07)], seg="root")
    return dict(file="mocapbank.bvh", root=root, unit=0.01, fps=30, frames=100, indent="  ",
                arms_down=True, end_offset_indent="    ", frames_line="Frames:\t%d",
                frame_time_line="Frame Time:\t%s", frame_time="0.033333", number=lambda v: "%.2f" % v,
                offset_number=lambda v: "%.4f" % v, motion_trailing=" ")


def pymo_inches():
    xyz = ch("XYZ")

    def hand(s, sgn):
        return J(s + "Hand", [8.5 * sgn, 0, 0], xyz, [
            J(s + "HandThumb1", [0, 0, 0], xyz, (), [0, 0, 3.94]),
            J(s + "Hand_End", [3.94 * sgn, 0, 0], xyz, (), [0, 0, 0])])

    def arm(s, sgn):
        return J(s + "Shoulder", [0, 9.96, 0], xyz, [J(
            s + "Arm", [7.31 * sgn, 0, 0], xyz,
            [J(s + "ForeArm", [10.71 * sgn, 0, 0], xyz, [hand(s, sgn)], seg="elbow_" + s[0].lower())],
            seg="arm_" + s[0].lower())])

    def leg(s, sgn):
        return J(s + "UpLeg", [4.03 * sgn, 0, 0], xyz, [J(
            s + "Leg", [0, -16.79, 0], xyz,
            [J(s + "Foot", [0, -15.49, 0], xyz, [J(s + "ToeBase", [0, -1.45, 5.42], xyz, (), [0, 0, 2.95])],
               seg="ankle_" + s[0].lower())], seg="knee_" + s[0].lower())], seg="hip_" + s[0].lower())

    root = J("Hips", [11.2666, 35.419, -54.3259], ch("XYZ", True), [
        J("Spine", [0, 8.47, 0], xyz, [J("Head", [0, 13.82, 0], xyz, (), [0, 4.53, 0], seg="head"),
                                       arm("Left", 1), arm("Right", -1)], seg="spine"),
        leg("Left", 1), leg("Right", -1)], seg="root")
    return dict(file="pymo_inches.bvh", root=root, unit=0.0254, fps=120, frames=100,
                frame_time="0.008333", number=lambda v: "%.4f" % v, motion_trailing=" ")


def perception_neuron():
    yxz6 = ch("YXZ", True)

    def finger(s, sgn, n, base, count=3):
        chain = None
        for k in range(count, 0, -1):
            chain = J(s + "Hand" + n + str(k), [2.2 * sgn, 0, 0], yxz6, [chain] if chain else (),
                      None if chain else [1.8 * sgn, 0, 0])
        return J(s + "InHand" + n, base, yxz6, [chain]) if n != "Thumb" else chain

    def arm(s, sgn):
        hand = J(s + "Hand", [25.8 * sgn, 0, 0], yxz6, [
            finger(s, sgn, "Thumb", None),
            finger(s, sgn, "Index", [3.5 * sgn, 0, 2.0]), finger(s, sgn, "Middle", [3.6 * sgn, 0, 0.6]),
            finger(s, sgn, "Ring", [3.5 * sgn, 0, -0.7]), finger(s, sgn, "Pinky", [3.2 * sgn, 0, -2.0])])
        hand.children[0].offset = [2.7 * sgn, 0, 3.0]
        return J(s + "Shoulder", [3.2 * sgn, 11.9, 0], yxz6, [J(
            s + "Arm", [13.0 * sgn, 0, 0], yxz6,
            [J(s + "ForeArm", [27.0 * sgn, 0, 0], yxz6, [hand], seg="elbow_" + s[0].lower())],
            seg="arm_" + s[0].lower())])

    def leg(s, sgn):
        return J(s + "UpLeg", [9.5 * sgn, 0, 0], yxz6, [J(
            s + "Leg", [0, -43.0, 0], yxz6,
            [J(s + "Foot", [0, -41.5, 0], yxz6, (), [0, -7.0, 14.0], seg="ankle_" + s[0].lower())],
            seg="knee_" + s[0].lower())], seg="hip_" + s[0].lower())

    root = J("Hips", [0, 97.0, 0], yxz6, [
        leg("Right", -1), leg("Left", 1),
        J("Spine", [0, 10.5, 0], yxz6, [J("Spine1", [0, 11.0, 0], yxz6, [J("Spine2", [0, 11.5, 0], yxz6, [
            J("Neck", [0, 16.0, 0], yxz6, [J("Neck1", [0, 4.5, 0], yxz6, [J("Head", [0, 4.5, 0], yxz6, (), [0, 17.5, 0], seg="head")])]),
            arm("Right", -1), arm("Left", 1)])])], seg="spine")], seg="root")
    return dict(file="perception_neuron.bvh", root=root, unit=0.01, fps=60, frames=40,
                frame_time="0.016667", number=lambda v: "%.2f" % v, offset_number=lambda v: "%.2f" % v,
                newline="\r\n")


def blender_zup():
    xyz = ch("XYZ")

    def arm(s, sgn):
        return J("shoulder." + s, [0.02 * sgn, 0.15, 0.03], xyz, [J(
            "upper_arm." + s, [0.17 * sgn, 0.02, -0.03], xyz,
            [J("forearm." + s, [0.27 * sgn, 0, 0], xyz,
               [J("hand." + s, [0.25 * sgn, 0, 0], xyz, (), [0.08 * sgn, 0, 0])], seg="elbow_" + s.lower())],
            seg="arm_" + s.lower())])

    def leg(s, sgn):
        return J("thigh." + s, [0.1 * sgn, -0.03, 0.01], xyz, [J(
            "shin." + s, [0, -0.44, 0.01], xyz,
            [J("foot." + s, [0, -0.43, -0.03], xyz, [J("toe." + s, [0, -0.07, 0.13], xyz, (), [0, 0, 0.06])],
               seg="ankle_" + s.lower())], seg="knee_" + s.lower())], seg="hip_" + s.lower())

    root = J("hips", [0, 0, 0], ch("XYZ", True), [
        J("spine", [0, 0.1, -0.01], xyz, [J("spine.001", [0, 0.12, 0], xyz, [J("chest", [0, 0.13, 0.01], xyz, [
            J("neck", [0, 0.15, 0.01], xyz, [J("head", [0, 0.1, 0.02], xyz, (), [0, 0.2, 0], seg="head")]),
            arm("L", 1), arm("R", -1)])])], seg="spine"),
        leg("L", 1), leg("R", -1)], seg="root")
    return dict(file="blender_zup.bvh", root=root, unit=1.0, fps=24, frames=72, world="zup_rest",
                frame_time="0.041667", number=lambda v: "%.6f" % v)


def smpl2bvh_zup():
    zyx = ch("ZYX")
    # smpl2bvh: SMPL joint names, zyx order, metres, the rest pose Y-up but the global orient
    # (AMASS) Z-up, so the motion stands along +Z.

    def leg(s, sgn):
        return J(s + "_hip", [0.06 * sgn, -0.09, -0.01], zyx, [J(
            s + "_knee", [0.04 * sgn, -0.38, 0], zyx,
            [J(s + "_ankle", [-0.01 * sgn, -0.4, -0.04], zyx,
               [J(s + "_foot", [0.04 * sgn, -0.06, 0.12], zyx, (), [0, 0, 0])], seg="ankle_" + s[0])],
            seg="knee_" + s[0])], seg="hip_" + s[0])

    def arm(s, sgn):
        return J(s + "_collar", [0.08 * sgn, 0.11, -0.03], zyx, [J(
            s + "_shoulder", [0.12 * sgn, 0.05, -0.01], zyx,
            [J(s + "_elbow", [0.26 * sgn, -0.01, -0.02], zyx,
               [J(s + "_wrist", [0.25 * sgn, 0.01, 0], zyx, [J(s + "_palm", [0.08 * sgn, -0.01, -0.01], zyx, (), [0, 0, 0])])],
               seg="elbow_" + s[0])], seg="arm_" + s[0])])

    root = J("pelvis", [0, 0, 0], ch("ZYX", True), [
        leg("left", 1), leg("right", -1),
        J("spine1", [0, 0.11, -0.02], zyx, [J("spine2", [0, 0.14, 0.01], zyx, [J("spine3", [0, 0.05, 0], zyx, [
            J("neck", [0, 0.21, -0.03], zyx, [J("head", [0, 0.09, 0.05], zyx, (), [0, 0, 0], seg="head")]),
            arm("left", 1), arm("right", -1)])])], seg="spine")], seg="root")
    return dict(file="smpl2bvh_zup.bvh", root=root, unit=1.0, fps=30, frames=90, world="zup_motion",
                frame_time="0.03333333333333333", number=lambda v: "%.6f" % v, indent="  ")


FIXTURES = [cmu_cgspeed, cmu_3dsmax, cmu_scaled_metres, mixamo, rokoko, bandai_namco, lafan1,
            poser_daz, mocapnet_daz, mocapbank, pymo_inches, perception_neuron, blender_zup,
            smpl2bvh_zup]


def main():
    out_dir = sys.argv[1] if len(sys.argv) > 1 else os.path.dirname(os.path.abspath(__file__))
    for make in FIXTURES:
        spec = make()
        joints, rows = generate(spec)
        path, size = write(spec, joints, rows, out_dir)
        assert size < 100_000, (path, size)
        print("%-28s %3d joints %4d frames %6d bytes" % (os.path.basename(path), len(joints), len(rows), size))


if __name__ == "__main__":
    main()
