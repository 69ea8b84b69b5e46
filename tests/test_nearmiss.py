"""RQ1's near-miss generator: deviations land where the category says, labels are the simulator's, the windows
write to the demo format and read back with their categories."""

from __future__ import annotations

import numpy as np
import pytest

from irr_jax.benchmarks.nearmiss import (
    CATEGORIES,
    CUBE_HALF,
    WALL_OUTER,
    WALL_TOP,
    NearMissConfig,
    generate,
    read_dataset,
    summarize,
    write_dataset,
)
from irr_jax.envs import TerminationCause

CFG = NearMissConfig(per_category=3, categories=("beside", "held_above"), image_size=16, batch=8)


@pytest.fixture(scope="module")
def windows():
    return generate(CFG)


def test_beside_and_held_above_miss_as_intended(windows):
    b, h = windows["beside"], windows["held_above"]
    for w in (b, h):
        assert w["images"].shape == (3, 3, 16, 16, 3) and w["images"].dtype == np.uint8
        assert not w["success"].any()  # the simulator's verdict: no window of either is a success
    # beside: released outside, the cube's face 1-10 cm (+ the expert's few mm) beyond the outer wall
    gap = b["cube_offset_m"] - WALL_OUTER - CUBE_HALF
    assert np.all(gap > 0.005) and np.all(gap < 0.11), gap
    assert np.all(b["cause"] == TerminationCause.FAILURE)
    requested = np.max(np.abs(b["offset_m"]), axis=1) - WALL_OUTER - CUBE_HALF
    assert np.all((requested >= CFG.beside_gap_m[0]) & (requested <= CFG.beside_gap_m[1]))
    np.testing.assert_allclose(gap, requested, atol=0.012)  # lands where it was sent
    # held above: never released (the deadline ends it), the cube over the container, above the rim
    assert np.all(h["cause"] == TerminationCause.TIMEOUT)
    assert np.all(h["cube_offset_m"] < 0.02)
    bottom_above_rim = h["cube_height_m"] - WALL_TOP
    np.testing.assert_allclose(bottom_above_rim, h["hold_height_m"], atol=0.012)
    assert len(set(np.round(h["hold_height_m"], 4))) == 3  # drawn per episode
    s = summarize(windows)
    assert s["beside"]["windows"] == 3 and s["held_above"]["causes"] == {"timeout": 3}


def test_a_shift_changes_what_the_camera_sees_not_what_happened(windows):
    """RQ4: the same executions under a camera shift: causes, labels and cube offsets identical, the frames not."""
    import dataclasses

    shifted = generate(dataclasses.replace(CFG, categories=("beside",), shift="camera"))["beside"]
    for key in ("success", "cause"):
        np.testing.assert_array_equal(shifted[key], windows["beside"][key])
    np.testing.assert_allclose(shifted["cube_offset_m"], windows["beside"]["cube_offset_m"], atol=1e-6)
    assert np.abs(shifted["images"].astype(int) - windows["beside"]["images"]).mean() > 3.0
    with pytest.raises(ValueError, match="unknown shift 'fog'; choose from none, light, camera, colour"):
        NearMissConfig(shift="fog").validate()


def test_windows_write_to_the_demo_format_with_their_categories(windows, tmp_path):
    from irr_jax.data import DemoDataset

    write_dataset(windows, CFG, tmp_path / "nm")
    ds = DemoDataset(tmp_path / "nm")
    assert len(ds.episodes) == 6
    cats = [r["category"] for r in ds.episodes]
    assert cats == ["beside"] * 3 + ["held_above"] * 3
    assert [r["session"] for r in ds.episodes] == [CATEGORIES.index(c) for c in cats]
    assert not any(r["success"] for r in ds.episodes)
    frames = ds.window_frames(0)
    assert frames.shape == (3, 16, 16, 3)
    assert np.abs(frames.astype(int) - windows["beside"]["images"][0].astype(int)).mean() < 12  # lossy video
    back = read_dataset(tmp_path / "nm")  # what `irr-jax nearmiss --from` scores
    assert list(back) == ["beside", "held_above"]
    for c in back:
        for key in ("success", "cause", "task_id", "inside_frames"):
            np.testing.assert_array_equal(back[c][key], windows[c][key])
        assert back[c]["images"].shape == windows[c]["images"].shape
        np.testing.assert_allclose(back[c]["proprio"], windows[c]["proprio"], rtol=0, atol=1e-6)
    assert list(read_dataset(tmp_path / "nm", ["held_above"])) == ["held_above"]
    with pytest.raises(ValueError, match="no windows of categories"):
        read_dataset(tmp_path / "nm", ["rim"])


def test_transient_windows_enter_and_leave():
    """The transient kick: the cube rests inside on every frame before the kicked one and on none from it on, so
    each window the expert finished is a failure by the simulator's verdict that was a success for a moment."""
    from irr_jax.benchmarks.window_kick import WindowKick
    from irr_jax.envs import make

    cfg = NearMissConfig(per_category=2, sizes=(("transient", 4),), categories=("transient",), image_size=16, batch=8)
    w = generate(cfg)["transient"]
    assert len(w["success"]) == 4  # the category's own size
    finished = w["cause"] != TerminationCause.ABORT_SINGULARITY  # the expert's own rare abort has no window
    assert finished.sum() >= 3, w["cause"]
    assert not w["success"].any()
    assert np.all((w["kick_frame"] >= 1) & (w["kick_frame"] <= 2))  # m = 3: after the first frame, by the last
    np.testing.assert_array_equal(w["inside_frames"][finished], w["kick_frame"][finished])
    assert summarize({"transient": w})["transient"]["entered_and_left"] == int(finished.sum())
    with pytest.raises(ValueError, match="window_steps >= 2"):
        WindowKick(make("cube_to_container", window_steps=1), lambda priv: (None, None))


def test_bad_config_is_refused():
    with pytest.raises(ValueError, match="categories"):
        NearMissConfig(categories=("beside", "flying")).validate()
    with pytest.raises(ValueError, match="low <= high"):
        NearMissConfig(beside_gap_m=(0.1, 0.01)).validate()
    with pytest.raises(ValueError, match="sizes must name categories"):
        NearMissConfig(categories=("beside",), sizes=(("rim", 5),)).validate()
    with pytest.raises(ValueError, match="sizes must name categories"):
        NearMissConfig(categories=("beside",), sizes=(("beside", 0),)).validate()
    assert NearMissConfig(categories=("beside", "rim"), sizes=(("rim", 7),)).size("beside") == 100
    with pytest.raises(ValueError, match="transient_lift_mps"):
        NearMissConfig(transient_lift_mps=(1.4, 1.0)).validate()


class _StubPhi:
    """A stand-in encoder for 16 px windows: a coarse grid of colours, L2-normalized (eq. 1)."""

    def embed(self, images, pooling):
        import jax.numpy as jnp

        x = images.astype(jnp.float32)[..., ::4, ::4, :].reshape(images.shape[0], -1)
        return x / jnp.linalg.norm(x, axis=-1, keepdims=True)

    def embedding_spec(self, pooling):
        from irr_jax.encoders import EmbeddingSpec

        return EmbeddingSpec("stub", "0" * 8, pooling, "none", 16, 1e-6, 48)


def test_irr_scores_every_category_with_each_bank(windows):
    """score_irr: one bank made of the held-above windows' last frames, eta between the categories' scores: those
    windows are accepted (false positives: none is a success), the beside ones are not."""
    import jax.numpy as jnp

    from irr_jax.benchmarks.nearmiss import score_irr
    from irr_jax.rewards import ReferenceBank

    phi = _StubPhi()
    ends = windows["held_above"]["images"][:, -1]
    z = np.asarray(phi.embed(jnp.asarray(ends), "mean"))
    bank = ReferenceBank.from_endpoints(z, np.zeros(3, int), ["a", "b", "c"], ["0"] * 3, phi.embedding_spec("mean"), 1)
    bank = bank.with_tau([0.05]).with_eta([0.5])
    out = score_irr(windows, phi, {"toy": bank}, k=1)
    held, beside = out["categories"]["held_above"]["toy"], out["categories"]["beside"]["toy"]
    assert held["r_T_median"] > beside["r_T_median"]
    assert held["fpr"] == held["accepted"] / 3 and beside["fpr"] == beside["accepted"] / 3
    assert held["sensitivity"] is None and out["toy_auc"] is None  # no verified success among these windows


def test_irr_decisions_use_each_windows_own_task_eta(windows):
    """A bank of two tasks with different eta (task 0's, and task 2's of the two-container cell): each window is
    decided against its own task's eta (the reward has no single eta for such a bank)."""
    import jax.numpy as jnp

    from irr_jax.benchmarks.nearmiss import score_irr
    from irr_jax.rewards import ReferenceBank

    phi = _StubPhi()
    ends = windows["held_above"]["images"][:, -1]
    z = np.asarray(phi.embed(jnp.asarray(ends), "mean"))
    z2 = np.concatenate([z, z + 0.01])  # task 2's endpoints a little off: its r_T just below 1
    bank = ReferenceBank.from_endpoints(z2, np.array([0, 0, 0, 2, 2, 2]), list("abcdef"), ["0"] * 6,
                                        phi.embedding_spec("mean"), 3)
    two = {"task0": windows["held_above"], "task2": {**windows["held_above"], "task_id": np.full(3, 2)}}
    r = score_irr(two, phi, {"b": bank.with_tau([0.05, 0.05, 0.05]).with_eta([0.0, 0.3, 1.0])}, k=1)
    assert r["categories"]["task0"]["b"]["accepted"] == 3 and r["categories"]["task0"]["b"]["eta"] == 0.0
    assert r["categories"]["task2"]["b"]["accepted"] == 0 and r["categories"]["task2"]["b"]["eta"] == 1.0
    assert r["categories"]["task2"]["b"]["r_T_median"] > 0.3  # task 1's eta would have accepted them


def test_ablation_inputs_pair_each_pooling_with_its_bank_of_successful_endpoints(windows):
    """ablation_inputs: windows of task 0 only, successes labelled -1, failures by category, the bank the
    successful endpoints outside the held-out sessions (embedded as the windows are); refused without any."""
    import jax.numpy as jnp

    from irr_jax.benchmarks.ablation_inputs import ablation_inputs

    phi = _StubPhi()
    ends = windows["held_above"]["images"]

    class Demos:  # three successful demos (sessions 0, 1 and the held-out 4) and a failure
        root = "<demos>"
        episodes = [{"episode_index": i, "success": i != 3, "session": [0, 1, 4, 0][i], "env_task_id": 0}
                    for i in range(4)]

        def window_frames(self, i):
            return ends[i % 3]

    extra = {**windows, "other_task": {**windows["beside"], "task_id": np.full(3, 2)}}
    arrays = ablation_inputs(extra, phi, Demos(), poolings=("mean", "grid2x2"), holdout_sessions=(4,), batch=4)
    assert list(arrays["category_names"]) == ["beside", "held_above"]
    np.testing.assert_array_equal(arrays["labels"], np.zeros(6))
    np.testing.assert_array_equal(arrays["categories"], [0, 0, 0, 1, 1, 1])
    assert arrays["mean/windows"].shape == (6, 3, 48) and arrays["grid2x2/bank"].shape == (2, 48)
    want = np.asarray(phi.embed(jnp.asarray(ends[[0, 1], -1]), "mean"))
    np.testing.assert_allclose(arrays["mean/bank"], want, rtol=1e-6)
    np.testing.assert_allclose(arrays["mean/windows"][3], np.asarray(phi.embed(jnp.asarray(ends[0]), "mean")),
                               rtol=1e-6)
    with pytest.raises(ValueError, match="no successful task-0 endpoint"):
        ablation_inputs(windows, phi, Demos(), holdout_sessions=(0, 1, 4))


def test_wrong_object_and_occluded_windows():
    """wrong_object: the red twin goes into the container and the green cube stays on the table (every window a
    failure by the simulator's verdict); occluded: the arm does not retreat, the gripper stays over the container."""
    from irr_jax.envs.config import TABLE_HEIGHT
    from irr_jax.policies.scripted import ScriptConfig

    cfg = NearMissConfig(per_category=2, categories=("wrong_object", "occluded"), image_size=16, batch=8)
    w = generate(cfg)
    wo, oc = w["wrong_object"], w["occluded"]
    assert not wo["success"].any() and np.all(wo["cause"] == TerminationCause.FAILURE)
    assert np.all(wo["distractor_offset_m"] < 0.05 - CUBE_HALF)  # the twin inside the inner walls
    assert np.all(wo["cube_offset_m"] > 0.1)  # the green cube where the layout put it (>= 15 cm away)
    assert "distractor_offset_m" not in oc
    tcp_z = oc["proprio"][:, -1, 14] - TABLE_HEIGHT  # p_t's TCP height in the last window frame
    assert np.all(tcp_z < ScriptConfig.release_height + 0.01), tcp_z  # still at the release height: no retreat
    lo, hi = cfg.occluded_offset_m
    assert np.all((np.abs(oc["offset_m"]).max(axis=1) >= lo) & (np.abs(oc["offset_m"]).max(axis=1) <= hi))
    assert summarize(w)["wrong_object"]["distractor_offset_median_m"] < 0.05


def test_the_distractor_env_places_a_red_twin_at_the_layouts_third_slot():
    import jax

    from irr_jax.envs import make
    from irr_jax.envs.layouts import sample_layout

    plain, twin = make("cube_to_container"), make("cube_to_container", distractor=True)
    assert plain.ids.distractor_qpos == -1 and twin.mj_model.nq == plain.mj_model.nq + 7
    assert twin.ids.cube_qpos == plain.ids.cube_qpos  # added last: every other joint keeps its address
    layout = sample_layout(jax.random.PRNGKey(5), twin.config)
    assert np.linalg.norm(layout[6:8] - layout[0:2]) >= twin.config.layout.min_cube_container_distance
    assert abs(float(layout[8])) <= twin.config.layout.cube_yaw_range
    priv = twin.privileged(twin.reset_to_layout(layout))
    np.testing.assert_allclose(priv[13:16], layout[6:9], atol=1e-5)  # its pose where the other container's goes
    assert priv[16] == 0.0  # still one container
    with pytest.raises(ValueError, match="distractor=True needs task 'cube_to_container'"):
        make("cube_to_target_container", distractor=True)


def test_reward_head_detector_learns_on_one_half_and_is_judged_on_the_other():
    """Windows whose success shows as a patch in one corner, failures in the other: the head separates the held-out
    half; labels used = the training half; a task with failures only gets no head and is named."""
    from irr_jax.benchmarks.head_detector import reward_head_detector, split_windows

    rng = np.random.default_rng(0)

    def cat(success: bool, n: int, task: int = 0):
        imgs = rng.integers(0, 60, (n, 3, 16, 16, 3)).astype(np.uint8)
        if success:
            imgs[:, :, :8, :8] = 220
        else:
            imgs[:, :, 8:, 8:] = 220
        return {"images": imgs, "success": np.full(n, success), "task_id": np.full(n, task)}

    windows = {"placed": cat(True, 12), "missed": cat(False, 12), "other_task": cat(False, 6, task=2)}
    out = reward_head_detector(windows, _StubPhi(), pooling="mean", n_folds=3, steps=300)
    assert out["labels_used"] == 12 and out["tasks_without_head"] == [2]  # half of the 24 task-0 windows
    assert out["categories"]["placed"] == {"test_windows": 6, "successes": 6, "accepted": 6, "fpr": None,
                                           "fpr_wilson95": None, "sensitivity": 1.0}
    assert out["categories"]["missed"]["fpr"] == 0.0 and out["auc"] == 1.0
    assert out["categories"]["other_task"]["test_windows"] == 0  # no head: left out
    a, b = split_windows(12, 0, 1), split_windows(12, 0, 1)
    np.testing.assert_array_equal(a, b)  # seeded: the same split again
    assert a.sum() == 6 and not np.array_equal(a, split_windows(12, 0, 2))  # half, and each category its own


def test_layout_shift_draws_layouts_outside_the_training_region():
    import jax

    from irr_jax.benchmarks.windows import sample_layouts
    from irr_jax.envs import EnvConfig
    from irr_jax.envs.layouts import sample_layout

    cfg, key = EnvConfig(), jax.random.PRNGKey(3)
    same = sample_layouts(cfg, key, 8)  # no shift: the training sampler, unchanged
    np.testing.assert_array_equal(same, jax.vmap(lambda k: sample_layout(k, cfg))(jax.random.split(key, 8)))
    lay = np.asarray(sample_layouts(cfg, key, 16, outside_margin_m=0.06))
    lo, hi = np.asarray(cfg.layout.region_low), np.asarray(cfg.layout.region_high)
    out = lambda xy: np.any((xy < lo) | (xy > hi), axis=1)  # noqa: E731
    assert lay.shape == (16, 10) and np.all(out(lay[:, 0:2]) | out(lay[:, 3:5]))
    assert np.all((lay[:, [0, 1, 3, 4]] >= np.tile(lo - 0.06, 2)) & (lay[:, [0, 1, 3, 4]] <= np.tile(hi + 0.06, 2)))
    np.testing.assert_array_equal(lay, sample_layouts(cfg, key, 16, outside_margin_m=0.06))  # seeded
    with pytest.raises(ValueError, match="layout_shift_m must be in"):
        NearMissConfig(layout_shift_m=0.5).validate()


def test_task3_categories_run_in_the_fixture_cell_with_their_deviations():
    """misaligned: a believed nest yaw error in the configured range, either way; fixture_offset: the set-down point
    6-20 mm off the nest centre (L-inf); the four task-3 categories run in the fixture's cell."""
    import jax

    from irr_jax.benchmarks.categories import TASK3, category_env, category_params

    cfg = NearMissConfig()
    priv = jax.random.uniform(jax.random.PRNGKey(0), (64, 17), minval=-0.3, maxval=0.5)
    mis = jax.vmap(lambda p: category_params("misaligned", p, cfg))(priv)
    yaw = np.asarray(mis["yaw_error"])
    lo, hi = cfg.misaligned_yaw_rad
    assert np.all((np.abs(yaw) >= lo - 1e-6) & (np.abs(yaw) <= hi + 1e-6)) and (yaw > 0).any() and (yaw < 0).any()
    assert np.all(np.asarray(mis["offset"]) == 0.0)
    off = np.abs(np.asarray(jax.vmap(lambda p: category_params("fixture_offset", p, cfg))(priv)["offset"])).max(1)
    assert np.all((off >= cfg.fixture_offset_m[0] - 1e-6) & (off <= cfg.fixture_offset_m[1] + 1e-6))
    assert np.all(np.asarray(jax.vmap(lambda p: category_params("beside", p, cfg))(priv)["yaw_error"]) == 0.0)
    assert {category_env(c, NearMissConfig(image_size=16)).config.task for c in TASK3} == {"cube_to_fixture"}


def test_report_writes_markdown_and_figures_from_the_scores(windows, tmp_path):
    """score_irr's per-window scores feed write_report: the table counts what score_irr counted, and the three
    figures exist; without scores it refuses."""
    import jax.numpy as jnp

    from irr_jax.benchmarks.nearmiss import score_irr
    from irr_jax.benchmarks.report import write_report
    from irr_jax.rewards import ReferenceBank

    phi = _StubPhi()
    z = np.asarray(phi.embed(jnp.asarray(windows["held_above"]["images"][:, -1]), "mean"))
    bank = ReferenceBank.from_endpoints(z, np.zeros(3, int), ["a", "b", "c"], ["0"] * 3, phi.embedding_spec("mean"), 1)
    bank = bank.with_tau([0.05]).with_eta([0.5])
    scores: dict = {}
    irr = score_irr(windows, phi, {"toy": bank}, k=1, scores_out=scores)
    r, eta = scores["toy"]["held_above"]
    assert r.shape == (3,) and np.all(eta == 0.5)
    assert int((r >= eta).sum()) == irr["categories"]["held_above"]["toy"]["accepted"]
    path = write_report(windows, irr, scores, tmp_path / "rep", command="irr-jax nearmiss --test")
    text = path.read_text()
    held = irr["categories"]["held_above"]["toy"]["accepted"]
    assert f"| held above | 3 | 0 | {held}/3 (" in text and "irr-jax nearmiss --test" in text
    for png in ("fpr_bars.png", "roc.png", "grid.png"):
        assert (tmp_path / "rep" / png).stat().st_size > 1000
    with pytest.raises(ValueError, match="per-window scores"):
        write_report(windows, irr, {}, tmp_path / "rep2")


def test_auc_within_a_task_counts_only_tasks_the_bank_knows(windows):
    """Within task 0, a bank of the held-above endpoints ranks those windows (called successes here) above the
    beside ones: AUC 1 with a bootstrap interval of (1, 1); task 1, which the bank has no references for, scores 0
    everywhere and gets no AUC of its own (it would read 0.5)."""
    import jax.numpy as jnp

    from irr_jax.benchmarks.nearmiss import score_irr
    from irr_jax.rewards import ReferenceBank

    phi = _StubPhi()
    held = windows["held_above"]
    z = np.asarray(phi.embed(jnp.asarray(held["images"][:, -1]), "mean"))
    bank = ReferenceBank.from_endpoints(z, np.zeros(3, int), list("abc"), ["0"] * 3, phi.embedding_spec("mean"), 1)
    labelled = {"pos": {**held, "success": np.ones(3, bool), "cause": np.zeros(3, np.int32)},
                "neg": windows["beside"],
                "task1": {**held, "task_id": np.ones(3, int), "success": np.array([True, False, True])}}
    out = score_irr(labelled, phi, {"toy": bank.with_tau([0.05]).with_eta([0.5])}, k=1)
    assert out["toy_auc_by_task"] == {0: pytest.approx(1.0)}
    assert out["toy_auc_by_task_ci95"] == {0: (1.0, 1.0)}
    lo, hi = out["toy_auc_ci95"]
    assert lo <= out["toy_auc"] <= hi


def test_each_bank_is_scored_on_its_own_cameras_windows_in_one_table(windows, tmp_path):
    """score_views: two views of the same episodes; each bank (its report naming its camera) is scored on its view,
    both land in one table; a bank whose view has no windows, or views that are not the same episodes, are
    refused."""
    import json

    import jax.numpy as jnp

    from irr_jax.benchmarks.nearmiss import score_views
    from irr_jax.rewards import ReferenceBank

    phi = _StubPhi()
    wrist = {c: {**w, "images": 255 - w["images"]} for c, w in windows.items()}  # another look at the same episodes
    views = {"third_person": windows, "wrist": wrist}
    paths = {}
    for name, cam, view in (("third", None, windows), ("wristbank", "observation.images.wrist", wrist)):
        z = np.asarray(phi.embed(jnp.asarray(view["held_above"]["images"][:, -1]), "mean"))
        bank = ReferenceBank.from_endpoints(z, np.zeros(3, int), ["a", "b", "c"], ["0"] * 3,
                                            phi.embedding_spec("mean"), 1).with_tau([0.05]).with_eta([0.5])
        bank.save(tmp_path / name)
        (tmp_path / f"{name}.report.json").write_text(json.dumps({"camera": cam}))
        paths[name] = str(tmp_path / name)
    banks = {n: ReferenceBank.load(p) for n, p in paths.items()}
    out = score_views(views, phi, banks, paths, k=1)
    assert out["cameras"] == {"third": "third_person", "wristbank": "wrist"}
    row = out["categories"]["held_above"]
    assert set(row) >= {"third", "wristbank", "windows"} and row["third"]["accepted"] == 3  # its own endpoints
    assert row["wristbank"]["accepted"] == 3 and out["categories"]["beside"]["wristbank"]["r_T_median"] < 0.5
    with pytest.raises(ValueError, match=r"banks of the \['wrist'\] camera have no benchmark windows"):
        score_views({"third_person": windows}, phi, banks, paths, k=1)
    short = {c: {k: v[:2] for k, v in w.items()} for c, w in wrist.items()}
    with pytest.raises(ValueError, match="not the same episodes"):
        score_views({"third_person": windows, "wrist": short}, phi, banks, paths, k=1)
