"""Training NAR and NIAR: a short run lowers the loss, weights round-trip bit for bit, resume is exact.

Runs on a small synthetic crowd (no dataset needed), a few seconds in all.
"""

from __future__ import annotations

import dataclasses
import math
import re

import numpy as np
import pytest
import torch

from planner.models import common, data, evaluate, train
from planner.models.nar import NAR, NARConfig
from planner.models.niar import NIAR, NIARConfig


def _crowd() -> data.Windows:
    """Six walkers, 40 steps: straight lines of different speeds and headings, two of them curving,
    in pairs close enough to be each other's neighbours. About 6 x 21 windows."""
    F = 40
    t = np.arange(F, dtype=float)
    xy = np.zeros((F, 6, 2))
    for p in range(6):
        speed = 0.3 + 0.1 * p
        heading = p * math.pi / 3
        turn = 0.03 if p % 3 == 0 else 0.0
        ang = heading + turn * t
        xy[:, p] = np.cumsum(speed * np.stack([np.cos(ang), np.sin(ang)], -1), 0) + [(p // 2) * 20.0, (p % 2) * 1.5]
    seq = data.Sequence("crowd", xy, np.ones((F, 6), dtype=bool), np.arange(6))
    return data.make_windows([seq])


@pytest.fixture(scope="module")
def crowd() -> data.Windows:
    return _crowd()


def _at(path) -> str:
    """`path` as a regular expression that matches it literally."""
    return re.escape(str(path))


def _cfg(model: str, steps: int = 30, **kw) -> train.TrainConfig:
    return train.TrainConfig(model=model, steps=steps, batch=32, warmup_steps=5, eval_every=10, lr=3e-3, **kw)


@pytest.mark.parametrize("model", ["nar", "niar"])
def test_short_run_lowers_the_validation_loss(model, crowd, tmp_path):
    torch.set_num_threads(1)
    cfg = _cfg(model)
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(cfg.seed)
        fresh = train.new_model(cfg)  # the same initial weights train() starts from
    before = train.validation_nll(fresh, cfg, train._training_tensors(crowd, cfg))
    result = train.train(cfg, crowd, crowd, tmp_path / "w.pt", tmp_path / "c.ckpt")
    assert result.step == 30 and [h["step"] for h in result.history] == [10, 20, 30]
    assert result.best_val_nll < before - 0.2, (before, result.history)
    loaded = (NAR if model == "nar" else NIAR).load(tmp_path / "w.pt")
    assert loaded.meta["step"] == 30 and loaded.meta["train"]["model"] == model
    # the written weights are the best-validation ones
    assert train.validation_nll(loaded, cfg, train._training_tensors(crowd, cfg)) == pytest.approx(
        result.best_val_nll, abs=1e-5
    )


class _Stop(Exception):
    pass


@pytest.mark.parametrize("model", ["nar", "niar"])
def test_resume_equals_an_uninterrupted_run(model, crowd, tmp_path):
    torch.set_num_threads(1)
    cfg = _cfg(model, steps=20)
    whole = train.train(cfg, crowd, crowd, tmp_path / "whole.pt", tmp_path / "whole.ckpt")

    def stop_at_12(step, terms):  # the checkpoint of step 10 is on disk; steps 11, 12 are lost
        if step == 12:
            raise _Stop

    with pytest.raises(_Stop):
        train.train(cfg, crowd, crowd, tmp_path / "part.pt", tmp_path / "part.ckpt", progress=stop_at_12)
    assert not (tmp_path / "part.pt").exists()
    resumed = train.train(
        cfg, crowd, crowd, tmp_path / "part.pt", tmp_path / "part.ckpt", resume=tmp_path / "part.ckpt"
    )
    assert resumed.history == whole.history
    a = torch.load(tmp_path / "whole.ckpt", weights_only=True)
    b = torch.load(tmp_path / "part.ckpt", weights_only=True)
    for key in ("model", "best_model"):
        for name, value in a[key].items():
            assert torch.equal(value, b[key][name]), (key, name)
    wa = torch.load(tmp_path / "whole.pt", weights_only=True)["state_dict"]
    wb = torch.load(tmp_path / "part.pt", weights_only=True)["state_dict"]
    assert all(torch.equal(wa[k], wb[k]) for k in wa)


def test_resume_with_other_settings_is_refused(crowd, tmp_path):
    cfg = _cfg("nar", steps=10)
    train.train(cfg, crowd, crowd, tmp_path / "w.pt", tmp_path / "c.ckpt")
    other = dataclasses.replace(cfg, lr=1e-4)
    with pytest.raises(ValueError, match="other settings"):
        train.train(other, crowd, crowd, tmp_path / "w.pt", tmp_path / "c.ckpt", resume=tmp_path / "c.ckpt")


def test_resume_refuses_files_that_are_not_its_checkpoint(crowd, tmp_path):
    cfg = _cfg("nar", steps=10)
    train.train(cfg, crowd, crowd, tmp_path / "w.pt", tmp_path / "c.ckpt")
    assert train.read_checkpoint(tmp_path / "c.ckpt", cfg)["kind"] == train.CHECKPOINT_KIND
    # the weights the run wrote (the shipped nar.pt has the same layout), and a damaged checkpoint
    with pytest.raises(ValueError, match=f"^{_at(tmp_path / 'w.pt')}: not a training checkpoint.*'nar' weights"):
        train.train(cfg, crowd, crowd, tmp_path / "w2.pt", tmp_path / "c2.ckpt", resume=tmp_path / "w.pt")
    ckpt = (tmp_path / "c.ckpt").read_bytes()
    (tmp_path / "half.ckpt").write_bytes(ckpt[: len(ckpt) // 2])
    with pytest.raises(ValueError, match=f"^{_at(tmp_path / 'half.ckpt')}: not a readable training checkpoint"):
        train.read_checkpoint(tmp_path / "half.ckpt")
    # the same settings on other windows (another data directory or --max-windows)
    fewer = crowd.subset(np.arange(len(crowd) - 5))
    with pytest.raises(ValueError, match=f"^{_at(tmp_path / 'c.ckpt')}: was written on other training data"):
        train.train(cfg, fewer, crowd, tmp_path / "w3.pt", tmp_path / "c3.ckpt", resume=tmp_path / "c.ckpt")
    assert not any((tmp_path / n).exists() for n in ("w2.pt", "c2.ckpt", "w3.pt", "c3.ckpt"))


def test_output_paths_are_checked_before_training(crowd, tmp_path):
    cfg = _cfg("nar", steps=10)
    (tmp_path / "file").write_text("x")
    seen = []
    with pytest.raises(ValueError, match=f"^out {_at(tmp_path / 'file' / 'w.pt')}: cannot create its folder"):
        train.train(cfg, crowd, crowd, tmp_path / "file" / "w.pt", tmp_path / "c.ckpt", progress=seen.append)
    with pytest.raises(ValueError, match="^checkpoint .*is a directory"):
        train.train(cfg, crowd, crowd, tmp_path / "w.pt", tmp_path, progress=seen.append)
    with pytest.raises(ValueError, match="same file"):
        train.train(cfg, crowd, crowd, tmp_path / "w.pt", tmp_path / "." / "w.pt", progress=seen.append)
    assert seen == [] and sorted(p.name for p in tmp_path.iterdir()) == ["file"]


def _scene_inputs():
    g = torch.Generator().manual_seed(3)
    hist = torch.cumsum(0.4 * torch.randn((4, 8, 2), generator=g), 1)
    valid = torch.ones((4, 8), dtype=torch.bool)
    valid[0, :3] = False
    return hist, valid


def test_save_load_round_trips_bit_for_bit(tmp_path):
    hist, valid = _scene_inputs()
    torch.manual_seed(1)
    nar, niar = NAR(), NIAR()
    with torch.no_grad():
        for p in list(nar.parameters()) + list(niar.parameters()):
            p.add_(0.1 * torch.randn_like(p))  # not the initial values
    nar.eval()
    niar.eval()
    nar.save(tmp_path / "nar.pt", {"note": "x"})
    niar.save(tmp_path / "niar.pt")
    nar2, niar2 = NAR.load(tmp_path / "nar.pt"), NIAR.load(tmp_path / "niar.pt")
    assert nar2.meta == {"note": "x"}
    goals = hist[:, -1] + 3.0
    noise = torch.randn((5, 12, 4, 2), generator=torch.Generator().manual_seed(0))
    with torch.no_grad():
        a = nar.rollout(nar.encode_scene(hist, valid), goals, 5, 12, noise=noise)
        b = nar2.rollout(nar2.encode_scene(hist, valid), goals, 5, 12, noise=noise)
        c = niar.sample_scene(niar.encode_scene(hist, valid), goals, noise)
        d = niar2.sample_scene(niar2.encode_scene(hist, valid), goals, noise)
    for x, y in zip(a + c, b + d):
        assert torch.equal(x, y)
    assert not list(tmp_path.glob(".*.tmp"))  # atomic writes leave no temporaries


def test_loading_checks_kind_version_and_shapes(tmp_path):
    NAR().save(tmp_path / "nar.pt")
    with pytest.raises(ValueError, match="holds a 'nar' model, expected 'niar'"):
        NIAR.load(tmp_path / "nar.pt")
    payload = torch.load(tmp_path / "nar.pt", weights_only=True)
    payload["version"] = 99
    torch.save(payload, tmp_path / "v99.pt")
    with pytest.raises(ValueError, match="format version 99.*retrain with `twin train nar --out "):
        NAR.load(tmp_path / "v99.pt")
    # a config of the default width with weights of another width: names the parameter and its shape
    other = NAR(NARConfig(hidden=NARConfig().hidden * 2))
    payload = {
        "kind": "nar",
        "version": 1,
        "config": dataclasses.asdict(NARConfig()),
        "state_dict": other.state_dict(),
        "meta": {},
    }
    torch.save(payload, tmp_path / "shape.pt")
    with pytest.raises(ValueError, match="do not fit the model: .*wrong shape"):
        NAR.load(tmp_path / "shape.pt")
    with pytest.raises(FileNotFoundError, match="twin train niar"):
        NIAR.load(tmp_path / "missing.pt")
    # not torch files, or damaged ones: a ValueError naming the file, never torch's own error
    whole = (tmp_path / "nar.pt").read_bytes()
    for name, content in (
        ("junk.pt", b"not a checkpoint"),
        ("empty.pt", b""),
        ("half.pt", whole[: len(whole) // 2]),
        ("head.pt", whole[:10]),
    ):
        (tmp_path / name).write_bytes(content)
        with pytest.raises(ValueError, match=f"^{_at(tmp_path / name)}: not a readable planner.models checkpoint"):
            NIAR.load(tmp_path / name)
    torch.save(
        {"kind": "nar", "version": 1, "config": {"no_such_field": 1}, "state_dict": {}, "meta": {}},
        tmp_path / "config.pt",
    )
    with pytest.raises(ValueError, match=f"^{_at(tmp_path / 'config.pt')}: its config does not fit NARConfig"):
        NAR.load(tmp_path / "config.pt")


def test_covariances_are_positive_definite_and_finite():
    hist, valid = _scene_inputs()
    torch.manual_seed(0)
    niar = NIAR(NIARConfig())
    scene = niar.encode_scene(hist, valid)
    mu, (l11, l21, l22) = niar.decode(niar.conditioning(scene.context, None), 3.0 * torch.randn(4, 12, 2))
    L = torch.stack([torch.stack([l11, torch.zeros_like(l11)], -1), torch.stack([l21, l22], -1)], -2)
    sigma = L @ L.transpose(-1, -2)
    assert torch.isfinite(mu).all() and (torch.linalg.eigvalsh(sigma) > 0).all()
    assert (l11 >= common.MIN_STD_M).all() and (l22 >= common.MIN_STD_M).all()


def test_run_transformer_is_the_module_bit_for_bit():
    # the fused inference path of common.run_transformer against the module, with a padding mask
    # (a mostly padded row too), with a causal mask and with none; and the module path when training
    torch.manual_seed(0)
    stack = common.transformer(32, 2, 2).eval()
    x = torch.randn(7, 8, 32)
    pad = torch.zeros(7, 8, dtype=torch.bool)
    pad[0, :3] = True
    pad[3, :7] = True
    causal = torch.triu(torch.full((8, 8), float("-inf")), diagonal=1)
    with torch.no_grad():
        for kw in ({"padding": pad}, {"causal": causal}, {}):
            want = stack(x, mask=kw.get("causal"), src_key_padding_mask=kw.get("padding"), is_causal="causal" in kw)
            assert torch.equal(common.run_transformer(stack, x, **kw), want)
        # a stack with a final norm is not what the fused path computes: the module runs it
        normed = torch.nn.TransformerEncoder(
            stack.layers[0], 1, norm=torch.nn.LayerNorm(32), enable_nested_tensor=False
        ).eval()
        assert torch.equal(common.run_transformer(normed, x, padding=pad), normed(x, src_key_padding_mask=pad))
    # with gradients the module runs (and gives gradients)
    out = common.run_transformer(stack.train(), x.requires_grad_(), causal=causal)
    out.sum().backward()
    assert x.grad is not None and torch.isfinite(x.grad).all()


def _phase_crowd() -> data.Windows:
    """`_crowd`'s walkers on a 0.1 s grid, windows at every phase (their tracked velocities vary
    along the curving tracks)."""
    F = 160
    t = np.arange(F, dtype=float) / 4.0
    xy = np.zeros((F, 6, 2))
    for p in range(6):
        speed = 0.3 + 0.1 * p
        ang = p * math.pi / 3 + (0.03 if p % 3 == 0 else 0.0) * t
        xy[:, p] = np.cumsum(speed / 4.0 * np.stack([np.cos(ang), np.sin(ang)], -1), 0) + [
            (p // 2) * 20.0,
            (p % 2) * 1.5,
        ]
    seq = data.Sequence("crowd", xy, np.ones((F, 6), dtype=bool), np.arange(6), data.PHASE_GRID_S)
    return data.make_windows([seq], frame_stride=3)


def test_tracked_velocity_niar_trains_and_its_scene_encoding_is_the_windows(tmp_path):
    torch.set_num_threads(1)
    windows = _phase_crowd()
    cfg = _cfg("niar", tracked_velocity=True)
    assert cfg.windows_grid_s == data.PHASE_GRID_S
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(cfg.seed)
        fresh = train.new_model(cfg)
    before = train.validation_nll(fresh, cfg, train._training_tensors(windows, cfg))
    result = train.train(cfg, windows, windows, tmp_path / "w.pt", tmp_path / "c.ckpt")
    model = NIAR.load(tmp_path / "w.pt")
    assert model.config.velocity_input and result.best_val_nll < before - 0.2, (before, result.history)
    batch = {k: v[:40] for k, v in windows.tensors().items()}
    with torch.no_grad():
        from_windows = model.window_context(batch)
        # the same windows as one world scene (each in its own frame: heading 0, origin 0)
        hist, valid, group, ego, vel = evaluate.scene_agents(batch)
        scene = model.encode_scene(hist, valid, group, velocity=vel)
        torch.testing.assert_close(scene.context[ego], from_windows, atol=1e-5, rtol=1e-5)
        with pytest.raises(ValueError, match="reads the tracked velocity"):
            model.encode_scene(hist, valid, group)
        # the velocity is read: another one gives another context
        other = model.encode_scene(hist, valid, group, velocity=vel.flip(-1))
        assert not torch.allclose(other.context[ego], from_windows, atol=1e-3)


def test_tracked_velocity_is_a_niar_input_only():
    with pytest.raises(ValueError, match="tracked_velocity is a NIAR input"):
        _cfg("nar", tracked_velocity=True)
