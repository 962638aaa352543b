"""Pictures of the walled scenarios for the docs: each one's frame from the environment's own
renderer after a few seconds of ORCA walkers (discs, trails, goals and walls).

    python -m benchmarks.scenario_pictures [DIR]    # default docs/figures

writes ``scenario_<name>.png`` for corridor, doorway, bottleneck and intersection (seed 0).
"""

from __future__ import annotations

import sys
from pathlib import Path

SCENARIOS = ("corridor", "doorway", "bottleneck", "intersection")
SECONDS = 4.0


def picture(name: str, path: Path, seconds: float = SECONDS, seed: int = 0) -> Path:
    """Save the frame of ``name`` after ``seconds`` (simulated) of ORCA walkers at ``path``."""
    from PIL import Image

    from policies.registry import make_policy
    from recursive_crowd_env import parallel_env

    env = parallel_env(scenario=name, render_mode="rgb_array", render_size=480)
    observations, infos = env.reset(seed=seed)
    policies = {a: make_policy("orca") for a in env.possible_agents}
    for policy in policies.values():
        policy.reset(seed)
    for _ in range(int(round(seconds / env.dt))):
        if not env.agents:
            break
        actions = {a: policies[a].act(observations[a], infos[a]) for a in env.agents}
        observations, _, _, _, infos = env.step(actions)
    path.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(env.render()).save(path)
    env.close()
    return path


def main(argv: list[str] | None = None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    out = Path(argv[0]) if argv else Path("docs/figures")
    for name in SCENARIOS:
        print(picture(name, out / f"scenario_{name}.png"))


if __name__ == "__main__":
    main()
