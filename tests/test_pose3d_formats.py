"""body-3d and hand-3d readers: strict parsing with file/path/expectation problems, and round trips."""

import json

import numpy as np

from evaluator.pose3d.formats import (
    HandSequence,
    read_body3d,
    read_hand3d,
    write_body3d,
    write_hand3d,
)

CAMERA = {"fx": 1000.0, "fy": 1000.0, "cx": 320.0, "cy": 240.0}


def _write(path, doc):
    path.write_text(json.dumps(doc))
    return path


def test_body_reader_collects_every_problem_with_its_json_path(tmp_path):
    doc = {"skeleton": "h36m17", "camera": {"fx": -1, "fy": 1000, "cx": 0, "cy": 0}, "frames": [
        {"frame_id": 0, "people": [{"track_id": 1, "joints_3d": [[0, 0, 0]] * 16},
                                   {"track_id": 2, "joints_3d": [[0, 0, "x"]] * 17}]},
        {"frame_id": 1, "people": [{"track_id": 1, "joints_3d": [[0, 0, 0]] * 17},
                                   {"track_id": 1, "joints_3d": [[0, 0, 0]] * 17}]},
        {"frame_id": 2, "people": [{"track_id": 3}]},
    ]}
    path = tmp_path / "seq.json"
    path.write_text(json.dumps(doc))
    sequences, report = read_body3d(path)
    assert sequences == {}
    where = {p.path for p in report.errors}
    assert where == {"camera.fx", "frames[0].people[0].joints_3d", "frames[0].people[1].joints_3d",
                     "frames[1].people[1].track_id", "frames[2].people[0].joints_3d"}
    assert all(p.file == str(path) for p in report.errors)


def test_body_reader_rejects_unknown_skeletons(tmp_path):
    path = _write(tmp_path / "s.json", {"skeleton": "smpl24", "camera": CAMERA, "frames": []})
    _, report = read_body3d(path)
    [problem] = report.errors
    assert problem.path == "skeleton" and "h36m17" in problem.expected and "posetrack15" in problem.expected


def test_body_round_trip_keeps_frames_without_people(tmp_path):
    joints = np.arange(15 * 3, dtype=float).reshape(15, 3)
    path = _write(tmp_path / "s.json", {"skeleton": "posetrack15", "camera": CAMERA, "frames": [
        {"frame_id": 4, "people": []}, {"frame_id": 5, "people": [{"track_id": 7, "joints_3d": joints.tolist(),
                                                                    "joints_2d": joints[:, :2].tolist()}]}]})
    seqs, report = read_body3d(path, require=("joints_3d", "joints_2d"))
    assert report.ok
    write_body3d(seqs["s"], tmp_path / "t.json")
    again, _ = read_body3d(tmp_path / "t.json")
    seq = again["t"]
    assert seq.frame_list.tolist() == [4, 5] and seq.track_ids.tolist() == [7]
    np.testing.assert_array_equal(seq.joints_3d[0], joints)
    np.testing.assert_array_equal(seq.joints_2d[0], joints[:, :2])


def test_hand_reader_checks_sides_duplicates_and_cameras(tmp_path):
    kp = [[0.0, 0.0]] * 21
    kp3 = [[0.0, 0.0, 1.0]] * 21
    path = _write(tmp_path / "h.json", {"frames": [
        {"frame_id": 0, "camera": CAMERA, "hands": [{"side": "right", "keypoints_2d": kp, "keypoints_3d": kp3},
                                                    {"side": "right", "keypoints_2d": kp, "keypoints_3d": kp3},
                                                    {"side": "middle", "keypoints_2d": kp, "keypoints_3d": kp3}]},
        {"frame_id": 1, "hands": []},
    ]})
    _, report = read_hand3d(path)
    where = {p.path for p in report.errors}
    assert where == {"frames[0].hands[1].side", "frames[0].hands[2].side", "frames[1].camera"}


def test_hand_optional_fields_become_nan_and_are_not_written(tmp_path):
    kp25 = np.linspace(0, 1, 63).reshape(21, 3)
    path = _write(tmp_path / "h.json", {"frames": [{"frame_id": 0, "camera": CAMERA,
                                                    "hands": [{"side": "left", "keypoints_25d": kp25.tolist()}]}]})
    seqs, report = read_hand3d(path, require=("keypoints_25d",))
    seq: HandSequence = seqs["h"]
    assert report.ok and np.isnan(seq.keypoints_3d).all()
    np.testing.assert_array_equal(seq.cameras, [[1000.0, 1000.0, 320.0, 240.0]])
    write_hand3d(seq, tmp_path / "out.json")
    hand = json.loads((tmp_path / "out.json").read_text())["frames"][0]["hands"][0]
    assert set(hand) == {"side", "keypoints_25d"}
