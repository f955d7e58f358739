#!/usr/bin/env python3
"""Writes the bad-input corpus of this folder (see README.md).

Cut from ../cmu_12_01_walk.bvh (MIT / CMU terms) or written by hand. Run it
from anywhere; it rewrites the files beside it. The largest inputs (10,000-deep
nesting, a 1 MB name, a 1 GB file) are made by the tests themselves.
"""
import os
import random

HERE = os.path.dirname(os.path.abspath(__file__))
SRC = os.path.join(HERE, "..", "cmu_12_01_walk.bvh")

text = open(SRC, encoding="utf-8").read().replace("\r\n", "\n").replace("\r", "\n")
head, motion = text.split("MOTION\n", 1)
mlines = motion.split("\n")
frames = mlines[2:7]  # five frame lines
def bvh(head=head, frames=frames, count=None, time=".0083333"):
    n = len(frames) if count is None else count
    return head + "MOTION\n" + f"Frames: {n}\nFrame Time: {time}\n" + "\n".join(frames) + "\n"

out = {}
base = bvh()
out["good_walk_5_frames.bvh"] = base
out["empty.bvh"] = ""
hl = head.split("\n")
out["truncated_hierarchy.bvh"] = "\n".join(hl[: len(hl) * 2 // 5]) + "\n"
cut = bvh()
out["truncated_mid_frame.bvh"] = cut[: len(cut) - len(frames[-1]) // 2 - 1]
vals = frames[2].split()
out["too_few_values.bvh"] = bvh(frames=frames[:2] + [" ".join(vals[:-3])] + frames[3:])
out["too_many_values.bvh"] = bvh(frames=frames[:2] + [" ".join(vals + ["0", "0", "0"])] + frames[3:])
out["frames_larger_than_data.bvh"] = bvh(count=50)
out["frames_smaller_than_data.bvh"] = bvh(count=2)
out["frames_negative.bvh"] = bvh().replace("Frames: 5", "Frames: -5")
out["frames_absurd.bvh"] = bvh().replace("Frames: 5", "Frames: 99999999999999999999999")
out["frame_time_zero.bvh"] = bvh(time="0")
out["frame_time_negative.bvh"] = bvh(time="-0.0083333")
out["frame_time_absurd.bvh"] = bvh(time="1e300")
def with_value(v):
    f = frames[1].split()
    f[7] = v
    return bvh(frames=[frames[0], " ".join(f)] + frames[2:])
out["nan_value.bvh"] = with_value("nan")
out["inf_value.bvh"] = with_value("inf")
out["huge_value.bvh"] = with_value("1e400")
out["unknown_channel.bvh"] = bvh(head=head.replace("Zrotation Yrotation Xrotation\n\t\tJOINT LeftUpLeg", "Zrotation Yrotation Wrotation\n\t\tJOINT LeftUpLeg", 1))
# The hierarchy's last `}` removed / one `}` too many.
i = head.rstrip().rfind("}")
out["unbalanced_braces_open.bvh"] = bvh(head=head[:i] + head[i + 1 :])
out["unbalanced_braces_close.bvh"] = bvh(head=head.rstrip() + "\n}\n")
out["nine_channels.bvh"] = bvh(head=head.replace(
    "CHANNELS 3 Zrotation Yrotation Xrotation\n\t\tJOINT LeftUpLeg",
    "CHANNELS 9 Xposition Yposition Zposition Zrotation Yrotation Xrotation Xscale Yscale Zscale\n\t\tJOINT LeftUpLeg", 1))
out["duplicate_joint_names.bvh"] = bvh(head=head.replace("JOINT RightUpLeg", "JOINT LeftUpLeg", 1))
random.seed(7)
out["binary_garbage.bvh"] = bytes(random.randrange(256) for _ in range(4096))
out["utf16.bvh"] = "\ufeff".encode("utf-16-le") + base.encode("utf-16-le")
out["latin1_name.bvh"] = bvh(head=head.replace("JOINT LeftUpLeg", "JOINT LeftUpLeg\xe9", 1)).encode("latin-1")
out["no_motion_section.bvh"] = head

# Odd and non-humanoid skeletons, written by hand.
def skel(body, channels_per_joint, nframes=3):
    n = channels_per_joint
    line = " ".join(["0"] * n)
    return body + f"MOTION\nFrames: {nframes}\nFrame Time: 0.033333\n" + "\n".join([line] * nframes) + "\n"

def chain(names, offset, indent=1):
    """Nested JOINTs along `offset`, ending in an End Site."""
    s = ""
    for k, n in enumerate(names):
        t = "\t" * (indent + k)
        s += f"{t}JOINT {n}\n{t}{{\n{t}\tOFFSET {offset}\n{t}\tCHANNELS 3 Zrotation Xrotation Yrotation\n"
    t = "\t" * (indent + len(names))
    s += f"{t}End Site\n{t}{{\n{t}\tOFFSET {offset}\n{t}}}\n"
    for k in reversed(range(len(names))):
        s += "\t" * (indent + k) + "}\n"
    return s

def root(children, name="Root", offset="0 0 0"):
    return f"HIERARCHY\nROOT {name}\n{{\n\tOFFSET {offset}\n\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n" + children + "}\n"

def joints(body):
    return body.count("JOINT ")

quad = root(
    chain(["FL_upper", "FL_lower", "FL_paw"], "0 -10 0") +
    chain(["FR_upper", "FR_lower", "FR_paw"], "0 -10 0") +
    chain(["Spine1", "Spine2", "Spine3", "Neck", "Head"], "0 0 8") +
    chain(["Tail1", "Tail2", "Tail3", "Tail4"], "0 0 -8") +
    chain(["BL_upper", "BL_lower", "BL_paw"], "0 -10 0") +
    chain(["BR_upper", "BR_lower", "BR_paw"], "0 -10 0"), "Pelvis")
out["nonhuman_quadruped.bvh"] = skel(quad, 6 + 3 * joints(quad))
hand = root("".join(chain([f"{f}{k}" for k in range(1, 4)], "0 3 0") for f in ["Thumb", "Index", "Middle", "Ring", "Pinky"]), "Wrist")
out["nonhuman_hand_only.bvh"] = skel(hand, 6 + 3 * joints(hand))
headonly = root(chain(["LeftEye"], "3 2 4") + chain(["RightEye"], "-3 2 4") + chain(["Jaw", "Chin"], "0 -3 3") + chain(["HeadTop"], "0 10 0"), "Head")
out["nonhuman_head_only.bvh"] = skel(headonly, 6 + 3 * joints(headonly))
single = root(chain(["A", "B", "C", "D", "E", "F"], "0 5 0"))
out["nonhuman_single_chain.bvh"] = skel(single, 6 + 3 * joints(single))
nohub = root(chain(["Up1", "Up2", "Up3"], "0 5 0") + chain(["Down1", "Down2", "Down3"], "0 -5 0"))
out["nonhuman_no_hub.bvh"] = skel(nohub, 6 + 3 * joints(nohub))
# The walk's own hierarchy with every OFFSET zeroed.
import re
zero = re.sub(r"OFFSET[^\n]*", "OFFSET 0 0 0", head)
out["odd_all_zero_offsets.bvh"] = bvh(head=zero)

for name, data in out.items():
    mode = "wb" if isinstance(data, bytes) else "w"
    with open(os.path.join(HERE, name), mode, **({} if mode == "wb" else {"encoding": "utf-8", "newline": "\n"})) as f:
        f.write(data)
print(f"wrote {len(out)} files")
