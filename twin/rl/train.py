"""`twin train td3|td3-bc|cql`: the paper's RL baselines, trained with well-kept libraries (the `rl` extra),
exported as `planner.models.policy` files that run with torch alone.

- **td3**: stable-baselines3's TD3, online in `LoCoBotTwin/UnivBench-v0` on the `tune` split (the
  training recordings, never the test), people intangible, the episode ended at a collision as the
  authors trained. The state is `planner.rlstate.flat` of the environment's observation (`FlatState`).
- **td3-bc**, **cql**: d3rlpy's TD3PlusBC and CQL, offline, from the recorded people's own walks
  (`twin.rl.offline`).

Every `eval_every` steps the policy so far is exported and run on the validation picks (`VAL_PICKS`:
tune windows spread over the split, the bench's pick for repetition 0, deterministic actions); the one
with the highest success so far (ties: the earlier) is the result. Those picks are training data (td3
draws from the same windows, the offline data holds those people's walks): the choice is in-sample, never
on the test. The offline data also holds all of the `scenes` split's recordings (ETH, HOTEL, ZARA), so a
td3-bc or cql row there is in-sample too. The checkpoint folder holds `last.pt`
and `best.pt` (policies), the library's own state (`library.zip` for stable-baselines3, `library.d3` for
d3rlpy: the networks and optimisers) and `eval.jsonl` (one line per validation). Settings that are not
the libraries' defaults are `DEFAULTS`' (the authors' TD3.py and CQL.py in GitHub
Mirorrn/Navigating-the-Human-Maze where they give one); planner/weights/README.md ("RL policies") says
what differs from theirs and what each run cost.

- td3 bootstraps through the timeout (stable-baselines3's `handle_timeout_termination`: a time limit the
  state does not show is no terminal state); the authors' d3rlpy loop marks it done.
- `--init` (the authors' recipe: TD3.py starts TD3 from their TD3+BC) copies the td3-bc run's actor and
  critics, then learns from the first batch on; stable-baselines3 acts at random for those first
  `batch` steps, where the authors collected 40 000 steps with the pretrained policy before updating.
- The checkpoints are for `--init`, inspection and running the policy of any validation; a run cannot
  be resumed (the replay buffer is not kept: 80 000 states of 148 floats, twice).
"""

from __future__ import annotations

import dataclasses
import json
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np
import torch

from planner import atomic, rlstate
from planner.models.policy import ALGORITHMS, PolicyConfig, PolicyNet
from twin import gym as twin_gym
from twin.bench import episodes

VAL_PICKS = 24  # validation episodes per evaluation: tune windows spread evenly over the split (RLConfig)


@dataclass(frozen=True)
class RLConfig:
    """One training run's settings (`for_algorithm` holds each algorithm's defaults)."""

    algorithm: str
    steps: int
    seed: int = 0
    eval_every: int = 10_000
    hidden: tuple[int, ...] = (256, 256)
    batch: int = 256
    gamma: float = 0.95  # the authors' TD3 and TD3+BC (TD3.py); their CQL kept d3rlpy's 0.99, here 0.95 too
    learning_starts: int = 5_000  # td3: random-action steps before learning
    exploration_std: float = 0.2  # td3: Gaussian action noise (normalised units)
    alpha: float = 1.5  # td3-bc: the authors' BC weight
    conservative_weight: float = 5.0  # cql: d3rlpy's default; the authors' 0.1 trained 100 steps
    mirror: bool = True  # offline: every transition also reflected (twin.rl.offline)
    val_picks: int = VAL_PICKS

    def __post_init__(self) -> None:
        if self.algorithm not in ALGORITHMS:
            raise ValueError(f"algorithm {self.algorithm!r}: one of {', '.join(ALGORITHMS)}")
        if self.steps < 1 or self.eval_every < 1 or self.batch < 1 or self.val_picks < 1:
            raise ValueError("--steps, --eval-every, --batch and the validation picks must be >= 1")

    @classmethod
    def for_algorithm(cls, algorithm: str, **given: Any) -> RLConfig:
        """The algorithm's defaults (`DEFAULTS`) with the `given` values that are not None over them."""
        if algorithm not in DEFAULTS:
            raise ValueError(f"algorithm {algorithm!r}: one of {', '.join(DEFAULTS)}")
        values = {**DEFAULTS[algorithm], **{k: v for k, v in given.items() if v is not None}}
        return cls(algorithm=algorithm, **values)


# sized to train within an hour on 2 cores (planner/weights/README.md, "RL policies", has the measured times)
DEFAULTS: dict[str, dict[str, Any]] = {
    "td3": {"steps": 80_000, "eval_every": 10_000, "batch": 256},
    "td3-bc": {"steps": 50_000, "eval_every": 5_000, "batch": 100},
    "cql": {"steps": 20_000, "eval_every": 2_000, "batch": 100},
}


class FlatState(gymnasium.ObservationWrapper):
    """The environment's Dict observation as the policy's vector (`planner.rlstate.flat`)."""

    def __init__(self, env: gymnasium.Env) -> None:
        super().__init__(env)
        base = env.unwrapped
        size = rlstate.flat_size(base.people, base.observation_space["people"].shape[1])
        self.observation_space = gymnasium.spaces.Box(-np.inf, np.inf, shape=(size,), dtype=np.float32)

    def observation(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        return rlstate.flat(observation)


def make_env(data_dir: Path, split: str = "tune") -> FlatState:
    """The training environment: the bench's takeovers on `split`, the paper's state, the goal reached
    within the authors' 0.5 m (the bench's paper success)."""
    env = gymnasium.make(
        "LoCoBotTwin/UnivBench-v0", split=split, data_dir=data_dir, goal_tolerance_m=episodes.GOAL_TOLERANCE_M
    )
    return FlatState(env.unwrapped)


def policy_config(cfg: RLConfig, env: FlatState) -> PolicyConfig:
    base = env.unwrapped
    return PolicyConfig(
        algorithm=cfg.algorithm,
        hidden=cfg.hidden,
        people=base.people,
        people_radius_m=base.people_radius_m,
        history_steps=base.observation_space["people"].shape[1],
        action_period_s=base.action_period_s,
        history_dt_s=base.history_dt_s,
        v_max_mps=base._limits.v_max_mps,
        w_max_radps=base._limits.w_max_radps,
    )


# ---- validation ----


def val_windows(env: FlatState, picks: int = VAL_PICKS) -> list[int]:
    """`picks` window indices spread evenly over the environment's split (fixed by the split alone)."""
    n = len(env.unwrapped._windows)
    return sorted({int(i) for i in np.linspace(0, n - 1, min(picks, n))})


def evaluate(net: PolicyNet, env: FlatState, windows: list[int]) -> dict[str, Any]:
    """Run `net`'s deterministic actions on each window's rep-0 pick; success and ends (picks that cannot
    start are left out and counted)."""
    ends: dict[str, int] = {}
    for i in windows:
        try:
            obs, _ = env.reset(options={"window": i, "rep": 0})
        except twin_gym.CannotStart:
            ends["cannot_start"] = ends.get("cannot_start", 0) + 1
            continue
        while True:
            with torch.no_grad():
                action = net(torch.from_numpy(obs)).numpy()
            obs, _, terminated, truncated, info = env.step(action)
            if terminated or truncated:
                ends[info["end"]] = ends.get(info["end"], 0) + 1
                break
    ran = sum(v for k, v in ends.items() if k != "cannot_start")
    return {"success": ends.get("goal", 0) / ran if ran else 0.0, "episodes": ran, "ends": ends}


class Tracker:
    """Exports, validates and keeps the best policy; writes the checkpoint folder's policies and log."""

    def __init__(self, cfg: RLConfig, pcfg: PolicyConfig, env: FlatState, folder: Path, meta: dict[str, Any]):
        self.cfg, self.pcfg, self.env, self.folder, self.meta = cfg, pcfg, env, folder, meta
        self.windows = val_windows(env, cfg.val_picks)
        self.best: tuple[float, int] | None = None  # (success, step)
        self.started = time.perf_counter()
        self.log = folder / "eval.jsonl"
        with atomic.writing(self.log):  # a new run's log starts empty
            pass

    def __call__(self, step: int, net: PolicyNet, save_library: Callable[[Path], None]) -> dict[str, Any]:
        result = evaluate(net, self.env, self.windows)
        record = {"step": step, "seconds": round(time.perf_counter() - self.started, 1), **result}
        net.meta = {**self.meta, "step": step, "validation": result, "train_seconds": record["seconds"]}
        net.save(self.folder / "last.pt", net.meta)
        if self.best is None or result["success"] > self.best[0]:
            self.best = (result["success"], step)
            net.save(self.folder / "best.pt", net.meta)
        save_library(self.folder)
        lines = self.log.read_text(encoding="utf-8") + json.dumps(record) + "\n"
        with atomic.writing(self.log) as f:
            f.write(lines.encode("utf-8"))
        return record


# ---- exporting the libraries' actors ----


def _fill(net: PolicyNet, linears: list[torch.nn.Linear]) -> PolicyNet:
    own = net.linears()
    if [tuple(m.weight.shape) for m in own] != [tuple(m.weight.shape) for m in linears]:
        raise ValueError(
            f"the library's actor {[tuple(m.weight.shape) for m in linears]} is not the policy's "
            f"{[tuple(m.weight.shape) for m in own]}"
        )
    with torch.no_grad():
        for a, b in zip(own, linears):
            a.weight.copy_(b.weight.detach().cpu())
            a.bias.copy_(b.bias.detach().cpu())
    return net.eval()


def export_sb3(model: Any, pcfg: PolicyConfig) -> PolicyNet:
    """stable-baselines3 TD3's actor (flatten, `mu`: Linear/ReLU..., Linear, Tanh) as a PolicyNet."""
    return _fill(PolicyNet(pcfg), [m for m in model.actor.mu if isinstance(m, torch.nn.Linear)])


def export_d3rlpy(algo: Any, pcfg: PolicyConfig) -> PolicyNet:
    """d3rlpy's TD3PlusBC deterministic policy (encoder, `_fc`) or CQL's squashed Gaussian (encoder, `_mu`;
    its deterministic action is tanh of the mean) as a PolicyNet."""
    policy = algo.impl.policy
    head = policy._fc if hasattr(policy, "_fc") else policy._mu
    encoder = [m for m in policy._encoder._layers if isinstance(m, torch.nn.Linear)]
    return _fill(PolicyNet(pcfg), [*encoder, head])


class ExportError(RuntimeError):
    """An exported policy does not act as the library's: a bug of the exporter, not bad input."""


def check_export(net: PolicyNet, predict: Callable[[np.ndarray], np.ndarray], states: np.ndarray) -> float:
    """Largest difference between the exported policy and the library's own prediction on `states`;
    ExportError above 1e-5 (an export that is not the trained policy must not be shipped)."""
    with torch.no_grad():
        ours = net(torch.from_numpy(states)).numpy()
    diff = float(np.abs(ours - predict(states)).max())
    if diff > 1e-5:
        raise ExportError(f"the exported policy differs from the library's by {diff}")
    return diff


# ---- the trainers ----


def _progress(total: int, enabled: bool, desc: str) -> Any:
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit="step", disable=not enabled, smoothing=0.05)


def _copy(ours: list[torch.nn.Linear], theirs: list[torch.nn.Linear], what: str) -> None:
    if [tuple(m.weight.shape) for m in ours] != [tuple(m.weight.shape) for m in theirs]:
        raise ValueError(f"--init: the td3-bc run's {what} is not this td3's (other --hidden or state)")
    with torch.no_grad():
        for a, b in zip(ours, theirs):
            a.weight.copy_(b.weight)
            a.bias.copy_(b.bias)


def _linears(module: torch.nn.Module) -> list[torch.nn.Linear]:
    return [m for m in module.modules() if isinstance(m, torch.nn.Linear)]


def init_from_td3_bc(model: Any, library: Path) -> None:
    """Start stable-baselines3's TD3 from a d3rlpy TD3PlusBC run (`library.d3`): its actor and its two
    critics, targets included, as the authors' TD3 started from their TD3+BC (TD3.py: copy_policy_from,
    copy_q_function_from). Both libraries build the same MLPs: the critic reads [state, action]."""
    import d3rlpy

    bc = d3rlpy.load_learnable(str(library), device="cpu")
    modules = bc.impl._modules
    for ours, theirs in ((model.actor, modules.policy), (model.actor_target, modules.targ_policy)):
        _copy(_linears(ours.mu), _linears(theirs), "actor")
    for ours, theirs in ((model.critic, modules.q_funcs), (model.critic_target, modules.targ_q_funcs)):
        for i, q in enumerate(theirs):
            _copy(_linears(ours.q_networks[i]), _linears(q), f"critic {i}")


def train_td3(
    cfg: RLConfig, data_dir: Path, folder: Path, meta: dict[str, Any], progress: bool, init: Path | None = None
) -> Tracker:
    from stable_baselines3 import TD3
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.noise import NormalActionNoise

    env, val_env = make_env(data_dir), make_env(data_dir)
    env.reset(seed=cfg.seed)
    env.action_space.seed(cfg.seed)
    pcfg = policy_config(cfg, env)
    # from a td3-bc run, its critics know the task: learn from the first batch on (random actions before)
    learning_starts = cfg.batch if init is not None else cfg.learning_starts
    tracker = Tracker(cfg, pcfg, val_env, folder, {**meta, "learning_starts": learning_starts})
    model = TD3(
        "MlpPolicy",
        env,
        learning_rate=3e-4,  # the authors'
        buffer_size=cfg.steps,
        learning_starts=learning_starts,
        batch_size=cfg.batch,
        tau=0.005,
        gamma=cfg.gamma,
        action_noise=NormalActionNoise(np.zeros(2), np.full(2, cfg.exploration_std)),
        policy_delay=2,
        target_policy_noise=0.1,  # the authors' smoothing sigma and clip
        target_noise_clip=0.3,
        policy_kwargs={"net_arch": list(cfg.hidden)},
        seed=cfg.seed,
        device="cpu",
        verbose=0,
    )
    if init is not None:
        init_from_td3_bc(model, check_init(init))
    bar = _progress(cfg.steps, progress, "td3")

    def save_library(where: Path) -> None:
        with atomic.writing(where / "library.zip") as f:
            model.save(f, exclude=["replay_buffer"])

    class Every(BaseCallback):
        def _on_step(self) -> bool:
            bar.update(1)
            if self.num_timesteps % cfg.eval_every == 0 or self.num_timesteps == cfg.steps:
                net = export_sb3(model, pcfg)
                check_export(net, lambda x: model.predict(x, deterministic=True)[0], self._states())
                record = tracker(self.num_timesteps, net, save_library)
                bar.set_postfix(val_success=f"{record['success']:.2f}", best=f"{tracker.best[0]:.2f}")
            return True

        def _states(self) -> np.ndarray:
            buffer = model.replay_buffer
            return buffer.observations[: max(1, min(buffer.size(), 256)), 0].astype(np.float32)

    model.learn(total_timesteps=cfg.steps, callback=Every(), progress_bar=False)
    bar.close()
    return tracker


def offline_dataset(data_dir: Path, cfg: RLConfig, progress: bool) -> tuple[Any, Any]:
    """The recorded people's transitions as a d3rlpy MDPDataset (and the raw `Transitions`)."""
    import d3rlpy

    from twin.rl import offline

    tr = offline.human_transitions(data_dir, mirror=cfg.mirror, progress=progress)
    dataset = d3rlpy.dataset.MDPDataset(
        observations=tr.observations,
        actions=tr.actions,
        rewards=tr.rewards,
        terminals=tr.terminals.astype(np.float32),
        action_space=d3rlpy.constants.ActionSpace.CONTINUOUS,
    )
    return dataset, tr


def train_offline(
    cfg: RLConfig, data_dir: Path, folder: Path, meta: dict[str, Any], progress: bool, init: Path | None = None
) -> Tracker:
    import d3rlpy

    d3rlpy.seed(cfg.seed)
    dataset, tr = offline_dataset(data_dir, cfg, progress)
    meta = {**meta, "data": {**meta.get("data", {}), "transitions": len(tr.rewards), "ends": tr.ends}}
    env = make_env(data_dir)
    pcfg = policy_config(cfg, env)
    tracker = Tracker(cfg, pcfg, env, folder, meta)
    if cfg.algorithm == "td3-bc":
        algo = d3rlpy.algos.TD3PlusBCConfig(
            batch_size=cfg.batch,
            gamma=cfg.gamma,
            alpha=cfg.alpha,
            target_smoothing_sigma=0.2,  # the authors'
            target_smoothing_clip=0.5,
            actor_encoder_factory=d3rlpy.models.VectorEncoderFactory(list(cfg.hidden)),
            critic_encoder_factory=d3rlpy.models.VectorEncoderFactory(list(cfg.hidden)),
        ).create(device="cpu")
    else:
        algo = d3rlpy.algos.CQLConfig(
            batch_size=cfg.batch,
            gamma=cfg.gamma,
            conservative_weight=cfg.conservative_weight,
            n_action_samples=10,  # the authors'
            alpha_learning_rate=1e-4,
            actor_encoder_factory=d3rlpy.models.VectorEncoderFactory(list(cfg.hidden)),
            critic_encoder_factory=d3rlpy.models.VectorEncoderFactory(list(cfg.hidden)),
        ).create(device="cpu")
    algo.build_with_dataset(dataset)
    states = tr.observations[:256]

    def save_library(where: Path) -> None:
        save_d3(algo, where / "library.d3")

    bar = _progress(cfg.steps, progress, cfg.algorithm)
    for step in range(1, cfg.steps + 1):  # d3rlpy's own fit loop, one update a step (its sampler is seeded)
        algo.update(dataset.sample_transition_batch(cfg.batch))
        bar.update(1)
        if step % cfg.eval_every == 0 or step == cfg.steps:
            net = export_d3rlpy(algo, pcfg)
            check_export(net, algo.predict, states)
            record = tracker(step, net, save_library)
            bar.set_postfix(val_success=f"{record['success']:.2f}", best=f"{tracker.best[0]:.2f}")
    bar.close()
    return tracker


def save_d3(algo: Any, path: Path) -> None:
    """d3rlpy's `save` (config, every network and optimiser), which writes only to a path: to the house's
    temporary name (`planner.atomic`), then renamed; a failed write leaves `path` as it was."""
    atomic.clean_stale_temps(path)
    tmp = atomic.temp_path(path)
    try:
        algo.save(str(tmp))
        atomic.commit(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def check_init(folder: Path) -> Path:
    """The td3-bc run `--init` names: its `library.d3`, readable and a TD3PlusBC; ValueError otherwise."""
    import d3rlpy

    library = Path(folder) / "library.d3"
    if not library.is_file():
        raise ValueError(f"--init {folder}: no library.d3 there (a `twin train td3-bc` checkpoint folder)")
    try:
        algo = d3rlpy.load_learnable(str(library), device="cpu")
    except Exception as e:  # d3rlpy raises whatever its reader meets in a bad file
        raise ValueError(f"--init {library}: not a readable d3rlpy file ({type(e).__name__}: {e})") from None
    if type(algo).__name__ != "TD3PlusBC":
        raise ValueError(f"--init {library}: a {type(algo).__name__} run, td3 starts from a td3-bc one")
    return library


def run(
    cfg: RLConfig,
    data_dir: Path,
    out: Path,
    folder: Path,
    progress: bool,
    meta: dict[str, Any],
    init: Path | None = None,
) -> dict[str, Any]:
    """Train, then write the best validated policy to `out` (its meta says which step and score); `init`:
    td3 only, a td3-bc checkpoint folder to start from (`init_from_td3_bc`)."""
    if init is not None and cfg.algorithm != "td3":
        raise ValueError("init: only td3 starts from a td3-bc run")
    torch.set_num_threads(1)  # the trainers' networks are small: threads cost more than they give
    meta = {**meta, "config": dataclasses.asdict(cfg)}
    trainer = train_td3 if cfg.algorithm == "td3" else train_offline
    tracker = trainer(cfg, Path(data_dir), folder, meta, progress, init)
    best = PolicyNet.load(folder / "best.pt")
    best.save(out, best.meta)
    seconds = time.perf_counter() - tracker.started
    return {"best_step": tracker.best[1], "best_success": tracker.best[0], "run_seconds": seconds, **best.meta}
