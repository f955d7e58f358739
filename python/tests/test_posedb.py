"""posedb's Python package against the Rust library's command line and an
independent forward-kinematics oracle, on the repository's shipped files."""

import json
import math
import os
import subprocess
import threading
from pathlib import Path

import numpy as np
import pytest

import posedb

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT / "tests" / "data"
CGSPEED = DATA / "cmu_01_01_cgspeed.bvh"
MAX = DATA / "cmu_01_01_3dsmax.bvh"
WALK = DATA / "cmu_12_01_walk.bvh"
DAB = DATA / "fair_dab_zup.bvh"


def cli():
    """The command line of the same repository (built by cargo)."""
    target = Path(os.environ.get("CARGO_TARGET_DIR", ROOT / "target"))
    exe = target / "release" / "posedb"
    if not exe.exists():
        subprocess.run(["cargo", "build", "--release", "--quiet"], cwd=ROOT, check=True)
    return str(exe)


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    path = tmp_path_factory.mktemp("db") / "s.redb"
    db = posedb.open(path)
    report = db.ingest([MAX, WALK, DAB])
    assert report["added"] == 3, report
    return path, db


def test_read_gives_the_skeleton_and_the_groups():
    c = posedb.read(CGSPEED)
    assert c.frame_count == 361
    assert len(c.joint_names) == len(c.parents) == 31
    assert c.parents[0] == -1 and c.joint_names[0] == "Hips"
    assert c.up_axis == "+Y"
    assert "LeftUpLeg" in c.groups["left_leg"]
    assert "RightForeArm" in c.groups["right_arm"]
    assert "Head" in c.groups["head"]
    assert abs(c.fps - 120.0) < 0.01
    clouds = c.clouds()
    assert clouds.shape == (361, 16, 3) and clouds.dtype == np.float32
    norms = np.linalg.norm(clouds, axis=2)
    assert np.all((np.abs(norms - 1.0) < 1e-4) | (norms == 0.0))


def parse_bvh(path):
    """A small independent BVH reader: nodes (name, parent, offset,
    channels) and frames."""
    toks = Path(path).read_text().split()
    nodes, stack, i = [], [], 0
    while toks[i] != "MOTION":
        t = toks[i]
        if t in ("ROOT", "JOINT"):
            nodes.append({"name": toks[i + 1], "parent": stack[-1] if stack else None,
                          "end": False, "channels": []})
            i += 2
        elif t == "End":
            nodes.append({"name": None, "parent": stack[-1], "end": True, "channels": []})
            i += 2
        elif t == "{":
            stack.append(len(nodes) - 1)
            i += 1
        elif t == "}":
            stack.pop()
            i += 1
        elif t == "OFFSET":
            nodes[-1]["offset"] = np.array([float(x) for x in toks[i + 1:i + 4]])
            i += 4
        elif t == "CHANNELS":
            n = int(toks[i + 1])
            nodes[-1]["channels"] = toks[i + 2:i + 2 + n]
            i += 2 + n
        else:
            i += 1
    frames_at = toks.index("Frames:")
    nframes = int(toks[frames_at + 1])
    values = np.array([float(x) for x in toks[frames_at + 5:]])
    return nodes, values.reshape(nframes, -1)


def rot(axis, deg):
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    if axis == "X":
        return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    if axis == "Y":
        return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def fk(nodes, frame):
    """Global positions of the joints by matrix products (the BVH
    convention: channels in file order, R = R_A R_B R_C)."""
    out, world, k = [], {}, 0
    for idx, n in enumerate(nodes):
        t = n["offset"].copy()
        r = np.eye(3)
        for ch in n["channels"]:
            v = frame[k]
            k += 1
            if ch.endswith("position"):
                t["XYZ".index(ch[0])] = v
            else:
                r = r @ rot(ch[0], v)
        if n["parent"] is None:
            world[idx] = (r, t)
        else:
            pr, pt = world[n["parent"]]
            world[idx] = (pr @ r, pt + pr @ t)
        if not n["end"]:
            out.append(world[idx][1])
    return np.array(out)


def test_positions_equal_an_independent_forward_kinematics():
    for path in (CGSPEED, DAB):
        c = posedb.read(path)
        p = c.positions()
        nodes, frames = parse_bvh(path)
        assert p.shape == (frames.shape[0], len(c.joint_names), 3)
        assert [n["name"] for n in nodes if not n["end"]] == c.joint_names
        for f in (0, 7, frames.shape[0] - 1):
            want = fk(nodes, frames[f])
            scale = np.abs(want).max()
            assert np.abs(p[f] - want).max() < 1e-4 * scale, (path, f)


def test_compare_a_pair_and_a_scan():
    pair = posedb.compare(CGSPEED, MAX, frame_a=200, frame_b=199)
    assert pair.distance < 0.05 and pair.similarity > 0.99
    assert set(pair.groups) == {"left_leg", "right_leg", "left_arm", "right_arm", "spine", "head"}
    scan = posedb.compare(posedb.read(CGSPEED), MAX, frame_a=200, k=5)
    assert len(scan) == 5 and abs(scan[0].frame - 199) <= 2
    assert scan[0].distance == min(m.distance for m in scan)
    out = subprocess.run([cli(), "compare", str(CGSPEED), str(MAX), "--frame-a", "200",
                          "--frame-b", "199", "--json"], capture_output=True, check=True)
    v = json.loads(out.stdout)
    assert abs(v["distance"] - pair.distance) < 1e-6


def test_query_answers_equal_the_command_line(store):
    path, db = store
    for frame, kwargs, flags in [
        (200, {}, []),
        (40, {"exact": True}, ["--exact"]),
        (120, {"per_clip": 1}, ["--per-clip", "1"]),
        (300, {"clips": ["cmu_*"], "min_similarity": 0.5}, ["--clips", "cmu_*", "--min-similarity", "0.5"]),
    ]:
        got = db.query(CGSPEED, frame=frame, k=6, **kwargs)
        out = subprocess.run([cli(), "query", str(CGSPEED), "--frame", str(frame), "--k", "6",
                              "--db", str(path), "--json", *flags], capture_output=True, check=True)
        want = json.loads(out.stdout)["matches"]
        assert [(m.clip, m.frame) for m in got] == [(m["clip"], m["frame"]) for m in want]
        for m, w in zip(got, want):
            assert abs(m.distance - w["distance"]) < 1e-6


def test_a_keypoint_array_of_a_stored_frame_finds_that_frame(store):
    _, db = store
    c = posedb.read(MAX)
    p = c.positions()
    for f in (30, 150, 300):
        found = db.query_positions(p[f].astype(np.float64), c.parents, names=c.joint_names, k=3)
        assert (found[0].clip, found[0].frame) == ("cmu_01_01_3dsmax.bvh", f)
        assert found[0].distance < 0.02
    # Another rig's keypoints (cgspeed frame f is 3dsMax frame f - 1), names left out.
    g = posedb.read(CGSPEED)
    found = db.query_positions(g.positions()[201], g.parents, k=1)
    assert found[0].clip == "cmu_01_01_3dsmax.bvh" and abs(found[0].frame - 200) <= 2


def test_store_methods(store, tmp_path):
    path, db = store
    info = db.info()
    assert info["clips"] == 3 and info["frames"] > 0
    names = [c["clip"] for c in db.list()]
    assert "cmu_12_01_walk.bvh" in names
    first = db.export("cmu_12_01_walk.bvh", tmp_path / "w.bvh", frame=10, before=0.05, after=0.05)
    assert first <= 10 and (tmp_path / "w.bvh").exists()
    assert posedb.read(tmp_path / "w.bvh").frame_count >= 2
    own = db.query_stored("cmu_12_01_walk.bvh", frame=10, k=1)
    assert (own[0].clip, own[0].frame, own[0].distance) == ("cmu_12_01_walk.bvh", 10, 0.0)
    other = posedb.open(tmp_path / "o.redb")
    other.ingest([DAB])
    assert other.remove("fair_dab_zup.bvh") is True
    assert other.remove("fair_dab_zup.bvh") is False


def test_errors_are_exceptions_with_the_command_lines_message(tmp_path):
    with pytest.raises(posedb.ReadError) as e:
        posedb.read(tmp_path / "missing.bvh")
    assert "missing.bvh" in str(e.value)
    with pytest.raises(posedb.AnalysisError):
        posedb.read(DATA / "rotation_first_root.bvh")
    bad = tmp_path / "bad.bvh"
    bad.write_text("HIERARCHY\nROOT a\n{\n OFFSET 0 0\n")
    with pytest.raises(posedb.ReadError) as e:
        posedb.read(bad)
    out = subprocess.run([cli(), "skeleton", str(bad)], capture_output=True)
    assert out.stderr.decode().strip() == "posedb: " + str(e.value)
    db = posedb.open(tmp_path / "s.redb")
    with pytest.raises(posedb.RequestError):
        db.query_stored("nothing.bvh")
    with pytest.raises(posedb.RequestError):
        db.query(CGSPEED, k=0)
    assert issubclass(posedb.StoreError, posedb.Error)
    (tmp_path / "junk.redb").write_bytes(b"not a store at all" * 100)
    with pytest.raises(posedb.StoreError):
        posedb.open(tmp_path / "junk.redb")


def test_queries_from_threads_agree(store):
    _, db = store
    want = [(m.clip, m.frame) for m in db.query(CGSPEED, frame=100, k=5)]
    got, errors = [], []

    def run():
        try:
            got.append([(m.clip, m.frame) for m in db.query(CGSPEED, frame=100, k=5)])
        except Exception as e:  # noqa: BLE001 - reported below
            errors.append(e)

    threads = [threading.Thread(target=run) for _ in range(6)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors and got == [want] * 6
