"""LDM predictor: tiny training runs, checkpoint round trip, weights errors, the Predictor."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from forte_gym.prediction.ldm import (
    LatentDiffusionOGM,
    LDMPredictor,
    LDMWeightsError,
    load_model,
    save_model,
)
from forte_gym.prediction.ldm.config import (
    AutoencoderConfig,
    ConditionConfig,
    DiffusionConfig,
    LDMConfig,
    UNetConfig,
)
from forte_gym.prediction.ldm.data import mirror_batch, synthetic_windows
from forte_gym.prediction.ldm.train import TrainConfig, Trainer, distillation_loss

TINY = LDMConfig(
    autoencoder=AutoencoderConfig(enc_channels=16, enc_blocks=1, dec_channels=16, dec_blocks=1),
    condition=ConditionConfig(stem_channels=8, hidden_channels=8, static_channels=8),
    unet=UNetConfig(channels=(16, 32), emb_dim=32),
    diffusion=DiffusionConfig(sample_steps=2),
)


def test_tiny_autoencoder_training_lowers_loss():
    torch.manual_seed(0)
    data = synthetic_windows(16, seed=0)
    x = data.future_ogm.reshape(-1, 1, 64, 64)[:64]
    m = LatentDiffusionOGM(TINY)
    opt = torch.optim.Adam(m.autoencoder.parameters(), 3e-3)
    g = torch.Generator().manual_seed(0)
    losses = []
    for _ in range(30):
        loss, _ = m.autoencoder.loss(x, g)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(float(loss.detach()))
    assert np.mean(losses[-5:]) < 0.5 * np.mean(losses[:5])


def test_tiny_denoiser_training_lowers_loss():
    torch.manual_seed(0)
    data = synthetic_windows(8, seed=0)
    m = LatentDiffusionOGM(TINY)
    params = list(m.conditioner.parameters()) + list(m.unet.parameters())
    opt = torch.optim.Adam(params, 2e-3)
    with torch.no_grad():
        z0 = m.encode_latents(data.future_ogm)

    def eval_loss() -> float:  # fixed noise and timesteps, so the comparison is fair
        with torch.no_grad():
            return float(np.mean([float(m.diffusion_loss(data.past_ogm, data.static_map, generator=torch.Generator().manual_seed(k), z0=z0)) for k in range(4)]))

    before = eval_loss()
    g = torch.Generator().manual_seed(1)
    for _ in range(40):
        loss = m.diffusion_loss(data.past_ogm, data.static_map, generator=g, z0=z0)
        opt.zero_grad()
        loss.backward()
        opt.step()
    assert eval_loss() < 0.8 * before


def test_distillation_loss_trains_the_student_only():
    """The loss is finite and positive for an untrained teacher, and its gradient reaches the
    student's parameters and none of the teacher's (the exact-teacher known answer is
    test_distillation_target_of_an_exact_teacher_is_its_own_prediction)."""
    import copy

    torch.manual_seed(0)
    data = synthetic_windows(2, seed=3)
    teacher = LatentDiffusionOGM(TINY).eval()
    student = copy.deepcopy(teacher).train()
    with torch.no_grad():
        z0 = teacher.encode_latents(data.future_ogm)
    loss = distillation_loss(teacher, student, data.past_ogm, data.static_map, z0, 4,
                             torch.Generator().manual_seed(0))
    assert torch.isfinite(loss) and float(loss.detach()) > 0.0
    loss.backward()
    assert any(p.grad is not None and p.grad.abs().sum() > 0 for p in student.parameters())
    assert all(p.grad is None or p.grad.abs().sum() == 0 for p in teacher.parameters())


def test_mirror_augmentation_flips_columns():
    data = synthetic_windows(2, seed=0)
    b = data.get_batch([0, 1])
    out = mirror_batch(b, torch.tensor([True, False]))
    assert torch.equal(out["past_ogm"][0], b["past_ogm"][0].flip(-1))
    assert torch.equal(out["future_ogm"][1], b["future_ogm"][1])


@pytest.fixture(scope="module")
def trained_run(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("ldm_run")
    cfg = TrainConfig(out=str(out), ae_minutes=1.0, ldm_minutes=1.0, ae_max_steps=6, ldm_max_steps=6,
                      ae_batch=16, ldm_batch=4, val_windows=4, progress=False, log_every=2, warmup_steps=2)
    Trainer(cfg, TINY, synthetic_windows(12, seed=0), synthetic_windows(4, seed=1)).run()
    return out


def test_trainer_writes_logs_checkpoints_and_resumes(trained_run):
    out = trained_run
    for name in ("ae_log.csv", "ldm_log.csv", "val_log.csv", "ldm_ogm.safetensors", "ldm_ogm.json",
                 "ae_train.safetensors", "ldm_train.safetensors", "state.json"):
        assert (out / name).is_file(), name
    state = json.loads((out / "state.json").read_text())
    assert state["stage"] == "done" and state["steps"] == {"ae": 6, "ldm": 6}
    meta = json.loads((out / "ldm_ogm.json").read_text())
    assert meta["config"]["diffusion"]["latent_scale"] > 0 and meta["meta"]["train_windows"] == 12
    # resuming the denoiser stage from its checkpoint continues at the saved step
    state["stage"] = "ldm"
    (out / "state.json").write_text(json.dumps(state))
    cfg = TrainConfig(out=str(out), ae_minutes=1.0, ldm_minutes=1.0, ldm_max_steps=8, ldm_batch=4,
                      val_windows=4, progress=False, log_every=1, warmup_steps=2)
    Trainer(cfg, TINY, synthetic_windows(12, seed=0), synthetic_windows(4, seed=1)).run()
    rows = (out / "ldm_log.csv").read_text().splitlines()
    steps = [int(r.split(",")[0]) for r in rows[1:]]
    assert steps[-1] == 8 and 7 in steps and json.loads((out / "state.json").read_text())["steps"]["ldm"] == 8


def test_continuing_on_other_data_drops_the_checkpoint_selection(trained_run, tmp_path):
    import shutil

    out = tmp_path / "run"
    shutil.copytree(trained_run, out)
    state = json.loads((out / "state.json").read_text())
    state["selected"] = {"metric": "new_f1@0.2_5", "score": 2.0, "step": 3, "iou_6_10": 0.5}  # unbeatable (F1 <= 1)
    (out / "state.json").write_text(json.dumps(state))
    cfg = TrainConfig(out=str(out), ae_minutes=1.0, ldm_minutes=1.0, ldm_max_steps=12, ldm_batch=4, val_windows=4,
                      progress=False, log_every=1, warmup_steps=2, data="other|wide")
    Trainer(cfg, TINY, synthetic_windows(12, seed=2), synthetic_windows(4, seed=3)).run()
    st = json.loads((out / "state.json").read_text())
    assert st["data"] == "other|wide" and st["steps"]["ldm"] == 12
    assert st["selected"]["step"] == 12  # validated on the new windows only


def test_trainer_fine_tunes_on_wide_grid_windows(tmp_path):
    """Fully convolutional: 96 x 96 windows train the same network; the weights sample that grid."""
    cfg = TrainConfig(out=str(tmp_path), ae_minutes=1.0, ldm_minutes=1.0, ae_max_steps=2, ldm_max_steps=2,
                      ae_batch=8, ldm_batch=2, val_windows=2, progress=False, log_every=1, warmup_steps=1)
    path = Trainer(cfg, TINY, synthetic_windows(4, size=96, seed=0), synthetic_windows(2, size=96, seed=1)).run()
    meta = json.loads(path.with_suffix(".json").read_text())["meta"]
    assert meta["steps"]["ldm"] == 2 and meta["train_grid"] is None  # TensorWindows carry no GridSpec
    model, _ = load_model(path)
    out = model.sample(torch.zeros(1, 10, 96, 96), torch.zeros(1, 96, 96), n_samples=2)
    assert out.shape == (1, 2, 10, 96, 96)


def test_train_ldm_command_takes_the_grid():
    import argparse

    from forte_gym.commands import train_ldm

    p = argparse.ArgumentParser()
    train_ldm.add_arguments(p)
    assert p.parse_args(["--data", "d"]).grid == "forward"
    assert p.parse_args(["--data", "d", "--grid", "wide"]).grid == "wide"
    with pytest.raises(SystemExit):
        p.parse_args(["--data", "d", "--grid", "round"])


def test_checkpoint_round_trip_gives_identical_forecasts(tmp_path):
    torch.manual_seed(0)
    m = LatentDiffusionOGM(TINY).eval()
    torch.nn.init.normal_(m.unet.conv_out.weight, std=0.1)  # make the denoiser non-trivial
    path = save_model(m, tmp_path / "w.safetensors", {"note": "test"})
    m2, meta = load_model(path)
    assert meta == {"note": "test"}
    data = synthetic_windows(1, seed=5)
    p1 = LDMPredictor(model=m).forecast_from_inputs(data.past_ogm[0], data.static_map[0], 4, torch.Generator().manual_seed(3))
    p2 = LDMPredictor(weights=path).forecast_from_inputs(data.past_ogm[0], data.static_map[0], 4, torch.Generator().manual_seed(3))
    assert np.array_equal(p1[0], p2[0]) and np.array_equal(p1[1], p2[1])
    assert p1[0].shape == (10, 64, 64) and p1[1].shape == (4, 10, 64, 64)


def test_missing_weights_give_clear_error(tmp_path):
    missing = tmp_path / "nope.safetensors"
    with pytest.raises(LDMWeightsError, match=r"nope\.(json|safetensors).*train-ldm"):
        LDMPredictor(weights=missing)


def test_truncated_or_corrupt_weights_give_clear_error(tmp_path):
    m = LatentDiffusionOGM(TINY)
    path = save_model(m, tmp_path / "w.safetensors")
    raw = path.read_bytes()
    path.write_bytes(raw[: len(raw) // 2])
    with pytest.raises(LDMWeightsError, match=r"w\.safetensors.*(corrupt|truncated).*train-ldm"):
        load_model(path)
    path.write_bytes(b"\x80\x04not a safetensors file")  # e.g. a pickle: refused, never unpickled
    with pytest.raises(LDMWeightsError, match="w.safetensors"):
        load_model(path)
    save_model(m, path)
    (tmp_path / "w.json").write_text("{not json")
    with pytest.raises(LDMWeightsError, match=r"w\.json"):
        load_model(path)


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -float("inf")])
def test_non_finite_weights_are_refused_at_construction(tmp_path, bad):
    """A structurally valid file holding a NaN/inf tensor fails when the predictor is built
    (not at the first forecast), naming the file and the tensor."""
    from forte_gym.prediction.base import make_predictor

    m = LatentDiffusionOGM(TINY)
    with torch.no_grad():
        m.unet.conv_out.weight[0, 0, 0, 0] = bad
    path = save_model(m, tmp_path / "diverged.safetensors")
    with pytest.raises(LDMWeightsError, match=r"diverged\.safetensors.*'unet\.conv_out\.weight'.*non-finite"):
        LDMPredictor(weights=path)
    with pytest.raises(LDMWeightsError, match=r"diverged\.safetensors"):
        make_predictor("ldm", weights=path)
    from policies import make_policy

    # the policy builds its predictor at construction, so make_policy raises, not predict()
    with pytest.raises(LDMWeightsError, match=r"diverged\.safetensors"):
        make_policy("forte-dwa", predictor="ldm", predictor_kwargs={"weights": str(path)})
    with pytest.raises(LDMWeightsError, match=r"missing\.safetensors"):
        make_policy("forte-dwa", predictor="ldm", predictor_kwargs={"weights": str(tmp_path / "missing.safetensors")})


def test_mismatched_weights_give_clear_error(tmp_path):
    path = save_model(LatentDiffusionOGM(TINY), tmp_path / "w.safetensors")
    cfg = json.loads((tmp_path / "w.json").read_text())
    cfg["config"]["unet"]["channels"] = [8, 16]
    (tmp_path / "w.json").write_text(json.dumps(cfg))
    with pytest.raises(LDMWeightsError, match="do not match"):
        load_model(path)


def test_predictor_forecast_from_history(tmp_path):
    from forte_gym.data.synthetic import synthetic_episode
    from forte_gym.prediction.base import History, Predictor

    path = save_model(LatentDiffusionOGM(TINY).eval(), tmp_path / "w.safetensors")
    pred = LDMPredictor(weights=path, keep_samples=True)
    assert isinstance(pred, Predictor) and pred.name == "ldm"
    scans, poses, vels = synthetic_episode(np.random.default_rng(0), n_frames=10)
    fc = pred.forecast(History(scans, poses, vels), n_samples=3, generator=torch.Generator().manual_seed(0))
    assert fc.probs.shape == (10, 64, 64) and fc.probs.dtype == np.float32
    assert fc.frames.shape == (10, 3) and np.all(fc.frames == fc.frames[0])
    assert fc.samples.shape == (3, 10, 64, 64) and fc.n_samples == 3
    assert np.allclose(fc.samples.mean(0), fc.probs, atol=1e-6)
    assert 0.0 <= fc.probs.min() and fc.probs.max() <= 1.0


def test_predictor_runs_on_another_grid_fully_convolutionally(tmp_path):
    from forte_gym.data.synthetic import synthetic_episode
    from forte_gym.mapping.grid import WIDE_GRID, GridSpec
    from forte_gym.prediction.base import History

    path = save_model(LatentDiffusionOGM(TINY).eval(), tmp_path / "w.safetensors")
    scans, poses, vels = synthetic_episode(np.random.default_rng(0), n_frames=10)
    fc = LDMPredictor(weights=path, grid=WIDE_GRID).forecast(History(scans, poses, vels), n_samples=2)
    assert fc.probs.shape == (10, 96, 96) and 0.0 <= fc.probs.min() and fc.probs.max() <= 1.0
    with pytest.raises(ValueError, match="multiples of 8"):
        LDMPredictor(weights=path, grid=GridSpec(size=60, x_min=0.0, y_min=-3.0))
    vdt = LatentDiffusionOGM(LDMConfig(**{**TINY.__dict__, "denoiser": "vdt"}))
    with pytest.raises(ValueError, match="only its 64 x 64 grid"):
        vdt.latent_shape_for(96, 96)


def test_registry_builds_ldm(tmp_path):
    from forte_gym.prediction.base import make_predictor

    path = save_model(LatentDiffusionOGM(TINY).eval(), tmp_path / "w.safetensors")
    assert make_predictor("ldm", weights=path).name == "ldm"


class _OracleUNet:
    """Returns the exact v of a known clean latent x0: v = (alpha z - x0) / sigma."""

    def __init__(self, x0: torch.Tensor, tau: int) -> None:
        self.x0, self.tau = x0, tau

    def prepare_condition(self, cond):
        return cond

    def __call__(self, z, t, cond):
        from forte_gym.prediction.ldm.schedule import alpha_sigma

        a, s = alpha_sigma(t.repeat_interleave(self.tau), 1000)
        return (a.view(-1, 1, 1, 1) * z - self.x0) / s.view(-1, 1, 1, 1)


class _OracleModel:
    def __init__(self, x0: torch.Tensor) -> None:
        self.cfg = LDMConfig()
        self.denoiser = _OracleUNet(x0, self.cfg.tau)

    def condition(self, past, static):
        return None


def test_distillation_target_of_an_exact_teacher_is_its_own_prediction():
    """Known answer: for a teacher that predicts the true x0, two teacher DDIM steps stay on the
    trajectory, so the distillation target is the true v and an exact student has zero loss."""
    g = torch.Generator().manual_seed(0)
    x0 = torch.randn(3 * 10, 4, 16, 16, generator=g)
    oracle = _OracleModel(x0)
    past, static = torch.zeros(3, 10, 64, 64), torch.zeros(3, 64, 64)
    for n_teacher in (8, 4, 2):
        loss = distillation_loss(oracle, oracle, past, static, x0, n_teacher, g)
        assert float(loss) < 1e-6, (n_teacher, float(loss))


def test_train_ldm_command_parses():
    import argparse

    from forte_gym.commands import train_ldm

    p = argparse.ArgumentParser()
    train_ldm.add_arguments(p)
    args = p.parse_args(["--data", "d", "--out", "o", "--ldm-minutes", "3", "--bf16"])
    assert args.ldm_minutes == 3.0 and args.bf16 and args.ae_minutes == TrainConfig().ae_minutes


def test_concat_windows_serves_each_source_in_index_order():
    from forte_gym.data.windows import ConcatWindows

    a, b = synthetic_windows(3, seed=0), synthetic_windows(2, seed=1)
    cat = ConcatWindows([a, b])
    assert len(cat) == 5
    got = cat.get_batch([4, 0, 3, 2])
    ref = {k: torch.stack([b.get_batch([1])[k][0], a.get_batch([0])[k][0], b.get_batch([0])[k][0],
                           a.get_batch([2])[k][0]]) for k in got}
    for k in ref:
        assert torch.equal(got[k], ref[k]), k
    with pytest.raises(IndexError):
        cat.get_batch([5])


def test_distilling_finished_weights_halves_the_steps_and_brings_one_step_to_the_teacher(trained_run, tmp_path):
    """``TrainConfig.distill_from``: a new run starts at the distillation stage with the finished
    weights as teacher (their own 2 DDIM steps), ships a 1-step student whose meta counts the
    teacher's training time, and the student's one step lands nearer the teacher's two steps (on
    the same initial noise) than the teacher's own one step does."""
    teacher_path = trained_run / "ldm_ogm.safetensors"
    teacher, teacher_meta = load_model(teacher_path)
    assert teacher.cfg.diffusion.sample_steps == 2
    data = synthetic_windows(12, seed=0)
    past, static = data.past_ogm[:4], data.static_map[:4]

    def latents(model, steps):
        with torch.no_grad():
            return model.eval().sample_latents(past, static, n_samples=2, num_steps=steps,
                                               generator=torch.Generator().manual_seed(7))

    target = latents(teacher, 2)
    gap_before = float(((latents(teacher, 1) - target) ** 2).mean())
    cfg = TrainConfig(out=str(tmp_path / "distil"), distill_from=str(teacher_path), teacher_steps=0, distill_rounds=1,
                      distill_minutes=5.0, distill_max_steps=150, distill_lr=3e-3, ldm_batch=4, val_windows=4,
                      progress=False, log_every=5, warmup_steps=2, ema_decay=0.0)
    path = Trainer(cfg, TINY, data, synthetic_windows(4, seed=1)).run()
    student, meta = load_model(path)
    state = json.loads((tmp_path / "distil" / "state.json").read_text())
    assert state["stage"] == "done" and state["steps"]["distill0"] == 150
    assert student.cfg.diffusion.sample_steps == 1
    assert meta["distilled_from"]["teacher_steps"] == 2
    assert meta["total_train_s"] >= teacher_meta["total_train_s"] + meta["wall_s"]["distill0"] - 1e-6
    gap_after = float(((latents(student, 1) - target) ** 2).mean())
    assert gap_after < 0.5 * gap_before


def test_the_shipped_one_step_weights_are_the_distilled_two_step_model():
    """"ldm-1step" loads its shipped weights: the same network as the shipped LDM, sampled in one
    DDIM step, distilled from the two-step weights, its training time counting theirs."""
    from forte_gym.prediction.base import make_predictor
    from forte_gym.prediction.ldm.checkpoint import DEFAULT_WEIGHTS
    from forte_gym.prediction.ldm.predictor import ONE_STEP_WEIGHTS, make_ldm_1step_predictor

    pred = make_predictor("ldm-1step", aggregate="max")
    base, base_meta = load_model(DEFAULT_WEIGHTS)
    assert pred.weights == ONE_STEP_WEIGHTS and pred.model.cfg.diffusion.sample_steps == 1
    assert base.cfg.diffusion.sample_steps == 2
    assert dataclasses_equal_but_steps(pred.model.cfg, base.cfg)
    assert set(pred.model.state_dict()) == set(base.state_dict())
    meta = pred.meta
    assert meta["distilled_from"]["teacher_steps"] == 2
    assert meta["total_train_s"] > base_meta["total_train_s"]
    with pytest.raises(LDMWeightsError, match="distil"):
        make_ldm_1step_predictor(weights="no/such/file.safetensors")


def dataclasses_equal_but_steps(a: LDMConfig, b: LDMConfig) -> bool:
    import dataclasses

    return dataclasses.replace(a, diffusion=dataclasses.replace(a.diffusion, sample_steps=0)) == \
        dataclasses.replace(b, diffusion=dataclasses.replace(b.diffusion, sample_steps=0))
