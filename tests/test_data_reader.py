"""OGM-Turtlebot2 layout: reader cleaning, errors that name files, windows and the Dataset."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from forte_gym.data import DatasetFormatError, DatasetWriter, read_split
from forte_gym.data.dataset import OGMWindowDataset, collate_windows, window_starts
from forte_gym.data.synthetic import synthetic_episode
from forte_gym.geometry import se2_relative, transform_points
from forte_gym.mapping import (
    align_scans,
    bayesian_static_map,
    forte_prediction_frame,
    scope_prediction_frames,
)
from forte_gym.mapping.ogm import points_to_ogm, scan_to_points


def _write_published_layout(root, n=30, layout="published"):
    """A fixture like the published dataset: no episode file, dirty values (NaN, inf, the raw
    no-return value 30), one list per modality folder (``layout="published"``, as TempleRAIL's
    reader opens it) or this project's former single list (``"legacy-split"``: <split>/<split>.txt,
    ``"legacy-root"``: <root>/<split>.txt)."""
    rng = np.random.default_rng(0)
    scans, poses, vels = synthetic_episode(rng, n)
    d = root / "train"
    for sub in ("scans", "positions", "velocities"):
        (d / sub).mkdir(parents=True)
    scans = scans.astype(np.float64)
    scans[0, 10], scans[1, 20], scans[2, 30], scans[3, 40] = np.nan, np.inf, 30.0, -np.inf
    scans[8, :5] = 30.0
    poses[4, 1], vels[5, 0], vels[6, 1] = np.nan, np.inf, -np.inf
    names = [f"{k:07d}.npy" for k in range(n)]
    for k, nm in enumerate(names):
        np.save(d / "scans" / nm, scans[k])
        np.save(d / "positions" / nm, poses[k])
        np.save(d / "velocities" / nm, vels[k])
    text = "\n".join(names) + "\n"
    if layout == "published":
        for sub in ("scans", "positions", "velocities"):
            (d / sub / "train.txt").write_text(text)
    else:
        ((d / "train.txt") if layout == "legacy-split" else (root / "train.txt")).write_text(text)
    return scans, poses, vels


def _published_cleaning(scans, poses, vels):
    """TempleRAIL's VaeTestDataset.__getitem__ cleaning, then its float32 tensors."""
    scans, poses, vels = (np.array(a, dtype=np.float64) for a in (scans, poses, vels))
    scans[np.isnan(scans)] = 20.0
    scans[np.isinf(scans)] = 20.0
    scans[scans == 30] = 20.0
    poses[np.isnan(poses)] = 0.0
    poses[np.isinf(poses)] = 0.0
    vels[np.isnan(vels)] = 0.0
    vels[np.isinf(vels)] = 0.0
    return scans.astype(np.float32), poses.astype(np.float32), vels.astype(np.float32)


@pytest.mark.parametrize("layout", ["published", "legacy-split", "legacy-root"])
def test_reader_cleans_like_the_published_dataset(tmp_path, layout):
    scans, poses, vels = _write_published_layout(tmp_path, layout=layout)
    sp = read_split(tmp_path, "train")
    assert sp.scans.dtype == np.float32 and sp.scans.shape == (30, 1080)
    assert sp.scans[0, 10] == 20.0 and sp.scans[1, 20] == 20.0 and sp.scans[2, 30] == 20.0 and sp.scans[3, 40] == 20.0
    assert sp.positions[4, 1] == 0.0 and sp.velocities[5, 0] == 0.0 and sp.velocities[6, 1] == 0.0
    ref_scans, ref_poses, ref_vels = _published_cleaning(scans, poses, vels)
    np.testing.assert_array_equal(sp.scans, ref_scans)
    np.testing.assert_array_equal(sp.positions.astype(np.float32), ref_poses)
    np.testing.assert_array_equal(sp.velocities.astype(np.float32), ref_vels)
    assert not sp.has_boundaries and sp.episodes.tolist() == [[0, 30]]


def test_published_layout_lists_per_modality(tmp_path):
    """Each modality's list names the files of its own folder, frame k on line k of each."""
    scans, poses, _ = _write_published_layout(tmp_path)
    d = tmp_path / "train"
    (d / "positions" / "0000003.npy").rename(d / "positions" / "pose_three.npy")
    text = (d / "positions" / "train.txt").read_text().replace("0000003.npy", "pose_three.npy")
    (d / "positions" / "train.txt").write_text("header line\n" + text)
    sp = read_split(tmp_path, "train")
    np.testing.assert_allclose(sp.positions[3], poses[3])
    assert sp.lists["positions"][3] == "pose_three.npy" and sp.names[3] == "0000003.npy"


def test_published_layout_with_a_missing_or_short_list_is_named(tmp_path):
    _write_published_layout(tmp_path)
    lst = tmp_path / "train" / "velocities" / "train.txt"
    lst.write_text("\n".join(lst.read_text().splitlines()[:-1]) + "\n")
    with pytest.raises(DatasetFormatError, match=r"differ in length: .*velocities/train\.txt 29"):
        read_split(tmp_path, "train")
    lst.unlink()
    with pytest.raises(DatasetFormatError, match=r"not .*velocities/train\.txt: the published layout"):
        read_split(tmp_path, "train")


def test_missing_file_error_names_the_file(tmp_path):
    _write_published_layout(tmp_path)
    (tmp_path / "train" / "velocities" / "0000012.npy").unlink()
    with pytest.raises(DatasetFormatError, match=r"velocities/0000012\.npy"):
        read_split(tmp_path, "train")


def test_list_naming_an_absent_file_names_it(tmp_path):
    _write_published_layout(tmp_path)
    for sub in ("scans", "positions", "velocities"):
        with open(tmp_path / "train" / sub / "train.txt", "a") as f:
            f.write("0009999.npy\n")
    with pytest.raises(FileNotFoundError, match=r"scans/0009999\.npy"):
        read_split(tmp_path, "train")


def test_missing_list_file_names_it(tmp_path):
    (tmp_path / "val").mkdir()
    with pytest.raises(DatasetFormatError, match=r"published layout .*val/\{scans,positions,velocities\}/val\.txt"):
        read_split(tmp_path, "val")


def test_wrong_size_file_is_reported(tmp_path):
    _write_published_layout(tmp_path)
    np.save(tmp_path / "train" / "positions" / "0000003.npy", np.zeros(2))
    with pytest.raises(DatasetFormatError, match=r"positions/0000003\.npy"):
        read_split(tmp_path, "train")


def test_first_scan_of_wrong_length_is_named(tmp_path):
    _write_published_layout(tmp_path)
    np.save(tmp_path / "train" / "scans" / "0000000.npy", np.full(1079, 5.0))
    with pytest.raises(DatasetFormatError, match=r"scans/0000000\.npy: expected 1080 values.*found 1079"):
        read_split(tmp_path, "train")


def _rewrite_scans(root, n_beams):
    for f in sorted((root / "train" / "scans").glob("*.npy")):
        np.save(f, np.full(n_beams, 5.0))


def test_scans_of_another_beam_count_are_refused(tmp_path):
    """A dataset whose scans all hold 720 values is not 1080-beam data (the default sensor)."""
    _write_published_layout(tmp_path)
    _rewrite_scans(tmp_path, 720)
    with pytest.raises(DatasetFormatError, match=r"scans/0000000\.npy: expected 1080 values \(the sensor's 1080"):
        read_split(tmp_path, "train")


def test_declared_sensor_sets_the_beam_count(tmp_path):
    import json

    _write_published_layout(tmp_path)
    _rewrite_scans(tmp_path, 720)
    (tmp_path / "meta.json").write_text(json.dumps({"sensor": {"n_beams": 720, "fov_deg": 180.0}}))
    sp = read_split(tmp_path, "train")
    assert sp.scans.shape == (30, 720) and sp.sensor.n_beams == 720 and sp.sensor.fov_deg == 180.0
    ds = OGMWindowDataset(tmp_path, "train", progress=False)
    assert ds.sensor == sp.sensor and ds.history(0).sensor == sp.sensor
    # the window's OGMs use the declared beam angles: a 5 m return straight ahead at 180 deg fov
    assert ds[0]["past_ogm"].sum() > 0
    (tmp_path / "meta.json").write_text(json.dumps({"sensor": {"n_beams": 1080}}))
    with pytest.raises(DatasetFormatError, match=r"scans/0000000\.npy.*1080"):
        read_split(tmp_path, "train")
    (tmp_path / "meta.json").write_text(json.dumps({"sensor": {"n_beams": 720, "fov": 180}}))
    with pytest.raises(DatasetFormatError, match=r"meta\.json.*sensor"):
        read_split(tmp_path, "train")
    (tmp_path / "meta.json").write_text("{not json")
    with pytest.raises(DatasetFormatError, match=r"meta\.json"):
        read_split(tmp_path, "train")


def test_non_numeric_file_is_named(tmp_path):
    _write_published_layout(tmp_path)
    np.save(tmp_path / "train" / "scans" / "0000004.npy", np.array(["5.0"] * 1080))
    with pytest.raises(DatasetFormatError, match=r"scans/0000004\.npy: expected numbers"):
        read_split(tmp_path, "train")


def _write_episodes(root, rows):
    text = "episode,start,length,scenario,seed,variant\n" + "".join(f"{i},{s},{n},x,0,\n" for i, (s, n) in enumerate(rows))
    (root / "train" / "episodes.csv").write_text(text)


@pytest.mark.parametrize("rows, what", [
    ([(0, 20), (15, 15)], r"rows 0 .* and 1 .* overlap"),
    ([(10, 20), (0, 11)], r"rows 1 .* and 0 .* overlap"),
    ([(0, 0), (0, 30)], r"row 0 .*length 0"),
    ([(-1, 10)], r"row 0 .*start -1"),
    ([(0, 31)], r"row 0 .*length 31.* within the 30 listed frames"),
])
def test_bad_episode_file_is_named(tmp_path, rows, what):
    _write_published_layout(tmp_path)
    _write_episodes(tmp_path, rows)
    with pytest.raises(DatasetFormatError, match=r"episodes\.csv: episode " + what):
        read_split(tmp_path, "train")


def test_malformed_episode_file_is_named(tmp_path):
    _write_published_layout(tmp_path)
    (tmp_path / "train" / "episodes.csv").write_text("episode,start,length\n0,zero,30\n")
    with pytest.raises(DatasetFormatError, match=r"episodes\.csv: malformed"):
        read_split(tmp_path, "train")


def test_file_names_with_spaces(tmp_path):
    scans, _, _ = _write_published_layout(tmp_path)
    d = tmp_path / "train"
    for sub in ("scans", "positions", "velocities"):
        (d / sub / "0000002.npy").rename(d / sub / "frame 2.npy")
    for sub in ("scans", "positions", "velocities"):
        names = (d / sub / "train.txt").read_text().replace("0000002.npy", "frame 2.npy")
        (d / sub / "train.txt").write_text(names)
    sp = read_split(tmp_path, "train")
    assert sp.names[2] == "frame 2.npy" and len(sp.names) == 30
    assert sp.scans[2, 30] == 20.0 and sp.scans[2, 31] == np.float32(scans[2, 31])


def test_writer_declares_its_sensor_and_checks_scans(tmp_path):
    import json

    from forte_gym.spec import SensorSpec

    w = DatasetWriter(tmp_path, sensor=SensorSpec(n_beams=720))
    with pytest.raises(ValueError, match="720"):
        w.add_episode("train", np.ones((20, 1080)), np.zeros((20, 3)), np.zeros((20, 2)))
    w.add_episode("train", np.ones((20, 720)), np.zeros((20, 3)), np.zeros((20, 2)))
    w.close()
    assert json.loads((tmp_path / "meta.json").read_text())["sensor"]["n_beams"] == 720
    assert read_split(tmp_path, "train").sensor == SensorSpec(n_beams=720)


def test_window_starts_never_straddle_episodes():
    st = window_starts(np.array([[0, 25], [25, 19], [44, 20]]), 20)
    assert st.tolist() == list(range(0, 6)) + [44]


@pytest.fixture(scope="module")
def ours(tmp_path_factory):
    root = tmp_path_factory.mktemp("ours")
    rng = np.random.default_rng(5)
    w = DatasetWriter(root, overwrite=True)
    eps = {"train": [40, 33], "val": [25], "test": [30, 19]}
    for split, lens in eps.items():
        for n in lens:
            w.add_episode(split, *synthetic_episode(rng, n), scenario="synthetic", seed=n)
    w.close({"note": "test"})
    return root


def test_writer_round_trip_with_boundaries(ours):
    for sub in ("scans", "positions", "velocities"):  # the published layout
        assert (ours / "train" / sub / "train.txt").read_text().splitlines()[:2] == ["0000000.npy", "0000001.npy"]
    assert not (ours / "train" / "train.txt").exists()
    sp = read_split(ours, "train")
    assert len(sp.scans) == 73 and sp.has_boundaries
    assert sp.episodes.tolist() == [[0, 40], [40, 33]]
    assert sp.names[0] == "0000000.npy" and sp.names[-1] == "0000072.npy"


def test_dataset_items_are_the_ground_truth(ours):
    ds = OGMWindowDataset(ours, "train", progress=False)
    assert len(ds) == (40 - 19) + (33 - 19)
    assert ds.window_start(21) == 40  # the second episode starts a fresh window
    sp = read_split(ours, "train")
    for i in (0, 7, 21, len(ds) - 1):
        it = ds[i]
        s = ds.window_start(i)
        assert it["past_ogm"].shape == (10, 64, 64) and it["future_ogm"].shape == (10, 64, 64)
        assert it["scans"].shape == (20, 1080) and it["poses"].shape == (20, 3) and it["velocities"].shape == (20, 2)
        assert all(v.dtype == torch.float32 for v in it.values())
        sc, po, ve = sp.scans[s : s + 20], sp.positions[s : s + 20], sp.velocities[s : s + 20]
        frame = forte_prediction_frame(po[:10], ve[:10])
        np.testing.assert_allclose(it["frame"].numpy(), frame, atol=1e-5)
        np.testing.assert_array_equal(it["past_ogm"].numpy(), align_scans(sc[:10], po[:10], frame))
        # ground truth: future scans with their TRUE poses, expressed in F^_{t+1}
        np.testing.assert_array_equal(it["future_ogm"].numpy(), align_scans(sc[10:], po[10:], frame))
        prob, _ = bayesian_static_map(sc[:10], po[:10], frame)
        np.testing.assert_allclose(it["static_map"].numpy(), prob, atol=1 / 510 + 1e-6)
        np.testing.assert_array_equal(it["scans"].numpy(), sc)


def test_cache_is_reused_and_batches_match_items(ours):
    ds = OGMWindowDataset(ours, "test", progress=False)
    ds2 = OGMWindowDataset(ours, "test", progress=False)
    assert ds.cache == ds2.cache and len(ds) == 11
    b = ds.get_batch([3, 0, 3])
    for k, v in ds[3].items():
        torch.testing.assert_close(b[k][0], v)
        torch.testing.assert_close(b[k][2], v)
    loader = torch.utils.data.DataLoader(ds, batch_size=4, shuffle=False, collate_fn=collate_windows)
    first = next(iter(loader))
    assert first["past_ogm"].shape == (4, 10, 64, 64)
    torch.testing.assert_close(first["future_ogm"][1], ds[1]["future_ogm"])
    default = next(iter(torch.utils.data.DataLoader(ds, batch_size=4)))
    torch.testing.assert_close(default["static_map"], first["static_map"])
    import pickle

    clone = pickle.loads(pickle.dumps(ds))
    assert len(pickle.dumps(ds)) < 10_000  # memory maps are not pickled
    torch.testing.assert_close(clone[5]["past_ogm"], ds[5]["past_ogm"])


def test_scope_mode_adds_per_step_frames(ours):
    ds = OGMWindowDataset(ours, "val", mode="scope", progress=False)
    it = ds[2]
    assert it["frames"].shape == (10, 3) and it["past_ogm_scope"].shape == (10, 10, 64, 64)
    assert it["future_ogm_scope"].shape == (10, 64, 64)
    sp = read_split(ours, "val")
    s = ds.window_start(2)
    po, ve, sc = sp.positions[s : s + 20], sp.velocities[s : s + 20], sp.scans[s : s + 20]
    fr = scope_prediction_frames(po[:10], ve[:10])
    np.testing.assert_allclose(it["frames"].numpy(), fr, atol=1e-5)
    k = 6
    rel = se2_relative(fr[k], po[10 + k][None])
    gt = points_to_ogm(transform_points(rel, scan_to_points(sc[10 + k][None])))[0]
    np.testing.assert_array_equal(it["future_ogm_scope"][k].numpy(), gt)
    np.testing.assert_array_equal(it["past_ogm_scope"][k].numpy(), align_scans(sc[:10], po[:10], fr[k]))
    # step 1 of the SCOPE view is the FORTE view up to the straight line vs the arc (mm at 0.1 s)
    assert (it["future_ogm_scope"][0] != it["future_ogm"][0]).float().mean() < 0.01
    with pytest.raises(ValueError):
        OGMWindowDataset(ours, "val", mode="sogmp")


def test_published_layout_through_the_same_dataset(tmp_path):
    _write_published_layout(tmp_path, n=30)
    ds = OGMWindowDataset(tmp_path, "train", progress=False)
    assert len(ds) == 11 and np.isfinite(ds[0]["scans"].numpy()).all()
    cut = OGMWindowDataset(tmp_path, "train", max_pose_jump=0.0, progress=False)  # every step cuts
    assert len(cut) == 0


def test_cache_follows_files_edited_in_place(tmp_path):
    """A .npy rewritten in place (same name, same list file) must not be served from the old cache."""
    import os

    _write_published_layout(tmp_path)
    ds = OGMWindowDataset(tmp_path, "train", progress=False)
    f = tmp_path / "train" / "scans" / "0000000.npy"
    np.save(f, np.full(1080, 1.5))
    st = os.stat(f)
    os.utime(f, ns=(st.st_atime_ns, st.st_mtime_ns + 1_000_000))  # a later edit (coarse clocks)
    ds2 = OGMWindowDataset(tmp_path, "train", progress=False)
    assert ds2.cache != ds.cache
    assert np.all(ds2[0]["scans"][0].numpy() == 1.5) and not np.all(ds[0]["scans"][0].numpy() == 1.5)
    assert OGMWindowDataset(tmp_path, "train", progress=False).cache == ds2.cache  # and is reused


def test_dataset_windows_are_the_inference_inputs(tmp_path):
    """Training windows come from the inference functions: on a simulated episode, the FORTE and
    SCOPE views of a window equal ``prepare_*_inputs`` of the History a policy's HistoryBuffer
    holds at that time (the static map up to the cache's uint8 quantization)."""
    from forte_gym.data.collect import run_episode
    from forte_gym.data.dataset import forte_window
    from forte_gym.mapping.history import HistoryBuffer
    from forte_gym.mapping.pipeline import prepare_forte_inputs, prepare_scope_inputs

    spec = dict(env_id="ForteCrowdedCorridor-v0", variant="default", kwargs={}, seed=3)
    scans, poses, vels, _ = run_episode(spec, 32)
    w = DatasetWriter(tmp_path)
    w.add_episode("train", scans, poses, vels, scenario=spec["env_id"], seed=3)
    w.close()
    ds = OGMWindowDataset(tmp_path, "train", mode="scope", progress=False)
    assert len(ds) == len(scans) - 19
    for i in (0, len(ds) - 1):
        s = ds.window_start(i)
        buf = HistoryBuffer(tau=10)
        for k in range(s, s + 10):
            buf.push(scans[k], poses[k], vels[k])
        hist = buf.as_history()
        inp = prepare_forte_inputs(hist)
        it = ds[i]
        np.testing.assert_array_equal(it["past_ogm"].numpy(), inp.past_ogm)
        np.testing.assert_array_equal(it["frame"].numpy(), inp.frame.astype(np.float32))
        np.testing.assert_allclose(it["static_map"].numpy(), inp.static_prob, atol=1 / 510 + 1e-7)
        win = forte_window(scans[s : s + 20], poses[s : s + 20], vels[s : s + 20])
        np.testing.assert_array_equal(win["static_prob"], inp.static_prob)
        np.testing.assert_array_equal(win["static_binary"], inp.static_binary)
        past, frames = prepare_scope_inputs(hist)
        np.testing.assert_array_equal(it["past_ogm_scope"].numpy(), past)
        np.testing.assert_array_equal(it["frames"].numpy(), frames.astype(np.float32))
