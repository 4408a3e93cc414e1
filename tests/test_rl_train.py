"""The RL trainers with their libraries (the `rl` extra; `make test-rl` runs these in .venv-rl): the exported
policies are the libraries' own, a td3 started from a td3-bc run starts from its networks, short runs of
`twin train` write what they promise, and a seed gives the same weights."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
import torch

pytest.importorskip("stable_baselines3")
pytest.importorskip("d3rlpy")

from planner.models.policy import PolicyNet  # noqa: E402
from tests.helpers import require_data_dir  # noqa: E402
from twin.rl import train  # noqa: E402


@pytest.fixture(scope="module")
def data():
    return require_data_dir()


def _cfg(algorithm, **kw):
    base = {"steps": 40, "eval_every": 20, "val_picks": 2, "learning_starts": 20, "batch": 16}
    return train.RLConfig.for_algorithm(algorithm, **{**base, **kw})


def _run(cfg, data, tmp_path, name, init=None):
    out, folder = tmp_path / f"{name}.pt", tmp_path / name
    result = train.run(cfg, data, out, folder, False, {"command": f"twin train {cfg.algorithm} (test)"}, init=init)
    return result, out, folder


def test_a_short_td3_bc_run_writes_policies_checkpoints_and_log(data, tmp_path):
    result, out, folder = _run(_cfg("td3-bc"), data, tmp_path, "bc")
    assert sorted(p.name for p in folder.iterdir()) == ["best.pt", "eval.jsonl", "last.pt", "library.d3"]
    log = [json.loads(line) for line in (folder / "eval.jsonl").read_text().splitlines()]
    assert [r["step"] for r in log] == [20, 40] and all(r["episodes"] == 2 for r in log)
    net = PolicyNet.load(out)
    assert net.config.algorithm == "td3-bc" and net.meta["step"] == result["best_step"]
    assert net.meta["data"]["transitions"] > 10_000 and net.meta["config"]["steps"] == 40
    assert not list(tmp_path.rglob("*.tmp"))


def test_the_same_seed_gives_the_same_weights(data, tmp_path):
    for algorithm in ("td3-bc", "cql", "td3"):
        # td3: 5 random steps, then 15 updates (the same weights after training, not only at the start)
        cfg = _cfg(algorithm, steps=20, eval_every=20, val_picks=1, learning_starts=5, batch=4)
        a = PolicyNet.load(_run(cfg, data, tmp_path, f"{algorithm}-a")[1]).state_dict()
        b = PolicyNet.load(_run(cfg, data, tmp_path, f"{algorithm}-b")[1]).state_dict()
        assert all(torch.equal(a[k], b[k]) for k in a), algorithm
        c = PolicyNet.load(_run(dataclasses.replace(cfg, seed=1), data, tmp_path, f"{algorithm}-c")[1]).state_dict()
        assert not all(torch.equal(a[k], c[k]) for k in a), algorithm


def test_exports_equal_the_libraries_predictions(data):
    import d3rlpy
    from stable_baselines3 import TD3

    env = train.make_env(data)
    cfg = _cfg("td3")
    pcfg = train.policy_config(cfg, env)
    states = np.random.default_rng(0).normal(size=(64, pcfg.inputs)).astype(np.float32)
    model = TD3("MlpPolicy", env, policy_kwargs={"net_arch": list(cfg.hidden)}, seed=0, device="cpu")
    net = train.export_sb3(model, pcfg)
    assert train.check_export(net, lambda x: model.predict(x, deterministic=True)[0], states) <= 1e-5
    dataset = d3rlpy.dataset.MDPDataset(
        states, np.tanh(states[:, :2]), np.zeros(64, np.float32), np.eye(64, dtype=np.float32)[-1]
    )
    for config in (d3rlpy.algos.TD3PlusBCConfig, d3rlpy.algos.CQLConfig):
        algo = config(
            actor_encoder_factory=d3rlpy.models.VectorEncoderFactory(list(cfg.hidden)),
            critic_encoder_factory=d3rlpy.models.VectorEncoderFactory(list(cfg.hidden)),
        ).create(device="cpu")
        algo.build_with_dataset(dataset)
        assert train.check_export(train.export_d3rlpy(algo, pcfg), algo.predict, states) <= 1e-5
    # an export that is not the policy is refused
    with torch.no_grad():
        net.linears()[0].bias.add_(1.0)
    with pytest.raises(train.ExportError, match="differs"):
        train.check_export(net, lambda x: model.predict(x, deterministic=True)[0], states)


def test_td3_starts_from_the_td3_bc_runs_actor_and_critics(data, tmp_path):
    import d3rlpy
    from stable_baselines3 import TD3

    _, bc_out, bc_folder = _run(_cfg("td3-bc"), data, tmp_path, "bc")
    env = train.make_env(data)
    model = TD3("MlpPolicy", env, policy_kwargs={"net_arch": [256, 256]}, seed=0, device="cpu")
    train.init_from_td3_bc(model, bc_folder / "library.d3")
    bc = d3rlpy.load_learnable(str(bc_folder / "library.d3"), device="cpu")
    x = torch.from_numpy(np.random.default_rng(1).normal(size=(8, 148)).astype(np.float32))
    a = torch.from_numpy(np.random.default_rng(2).uniform(-1, 1, size=(8, 2)).astype(np.float32))
    with torch.no_grad():
        np.testing.assert_allclose(model.actor(x).numpy(), bc.predict(x.numpy()), atol=1e-6)
        ours = model.critic(x, a)
        theirs = [q(x, a).q_value for q in bc.impl._modules.q_funcs]
        for o, t in zip(ours, theirs):
            np.testing.assert_allclose(o.numpy(), t.numpy(), atol=1e-5)
        targets = [q(x, a).q_value for q in bc.impl._modules.targ_q_funcs]  # trail the critics (soft updates)
        for o, t in zip(model.critic_target(x, a), targets):
            np.testing.assert_allclose(o.numpy(), t.numpy(), atol=1e-5)
        np.testing.assert_allclose(
            model.actor_target(x).numpy(), bc.impl._modules.targ_policy(x).squashed_mu, atol=1e-6
        )
    # a td3 run started there trains and validates as any
    result, out, _ = _run(_cfg("td3", steps=20, eval_every=20, val_picks=1), data, tmp_path, "td3i", init=bc_folder)
    assert PolicyNet.load(out).meta["step"] == 20


def test_the_cli_trains_and_refuses_bad_options(data, tmp_path, capsys):
    from twin.cli import main

    folder, out = tmp_path / "cql", tmp_path / "cql.pt"
    rc = main(["train", "cql", "--steps", "4", "--eval-every", "4", "--no-progress", "--out", str(out),
               "--checkpoint", str(folder), "--data-dir", str(data)])  # fmt: skip
    assert rc == 0 and out.is_file() and (folder / "library.d3").is_file()
    assert PolicyNet.load(out).meta["command"].startswith("twin train cql --steps 4")
    assert main(["train", "td3", "--goal-noise", "1", "--data-dir", str(data)]) == 2
    assert "--goal-noise: options of nar and niar" in capsys.readouterr().err
    assert main(["train", "cql", "--init", str(folder), "--data-dir", str(data)]) == 2
    assert "--init is for td3" in capsys.readouterr().err
    assert main(["train", "td3", "--init", str(tmp_path), "--data-dir", str(data)]) == 2
    assert "no library.d3" in capsys.readouterr().err
    assert main(["train", "td3", "--init", str(folder), "--data-dir", str(data)]) == 2  # a cql run
    assert "a CQL run, td3 starts from a td3-bc one" in capsys.readouterr().err
    _, _, bc = _run(_cfg("td3-bc", steps=2, eval_every=2, val_picks=1), data, tmp_path, "bc")
    assert main(["train", "td3", "--init", str(bc), "--checkpoint", str(bc), "--data-dir", str(data)]) == 2
    assert "is the --init run's folder" in capsys.readouterr().err
    assert main(["train", "cql", "--checkpoint", str(bc), "--out", str(bc / "best.pt"), "--data-dir", str(data)]) == 2
    assert "the checkpoint folder's own best.pt" in capsys.readouterr().err


def test_without_the_extra_the_cli_says_how_to_install_it(data, monkeypatch, capsys):
    import importlib.util

    from twin.cli import main

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "d3rlpy" else real(name, *a))
    assert main(["train", "td3-bc", "--data-dir", str(data)]) == 2
    assert "trains with the rl extra (no d3rlpy): pip install -e '.[rl]'" in capsys.readouterr().err


def test_the_cli_trains_the_policies_the_planners_read():
    from planner.settings import POLICY_ALGORITHMS
    from twin.cli import RL_MODELS

    assert RL_MODELS == POLICY_ALGORITHMS
