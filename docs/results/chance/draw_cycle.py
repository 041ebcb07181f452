"""python docs/results/chance/draw_cycle.py [ENV_ID SEED OUT.png]: one DWA cycle read two ways.

FORTE (DWA) with ldm-occ and dwa.chance_alpha = 0.25 drives the episode (invisible crowd; by
default ForteScenario2-v0 seed 0, an episode the chance constraint solves and the per-cell max
does not); the first cycle in which the max aggregate would block every rollout that the
chance constraint admits is drawn, in the robot frame (x forward, y left):

- left: the cells the per-cell max of the 8 samples (what the planners read by default) occupies
  at some step of DWA's 2 s rollouts (the 1 s forecast and its continuation past the horizon),
  with the rollouts that it blocks (red) and leaves free (green);
- right: in how many of the 8 samples each cell is occupied at some step, with each rollout
  coloured by its collision probability over the samples, the chance-admissible ones solid and
  the one driven thick.
"""
import sys

import gymnasium as gym
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from forte_gym.mapping.grid import DEFAULT_GRID as G  # noqa: E402
from forte_gym.planning.dwa import DWAPlanner, forecast_check, forecast_occupancy  # noqa: E402
from policies import make_policy  # noqa: E402

env_id = sys.argv[1] if len(sys.argv) > 1 else "ForteScenario2-v0"
seed = int(sys.argv[2]) if len(sys.argv) > 2 else 0
out = sys.argv[3] if len(sys.argv) > 3 else "docs/results/chance/chance_cycle.png"
MIN_REACH = 0.5  # m, the longest rollout of the drawn cycle reaches at least this far

env = gym.make(env_id)
policy = make_policy("forte-dwa", predictor="ldm-occ", dwa={"chance_alpha": 0.25}).attach_env(env)
captured = {}
orig = DWAPlanner.plan


def spy(self, o_t, forecast, path, v, omega, **kw):
    res = orig(self, o_t, forecast, path, v, omega, **kw)
    captured.update(params=self.params, forecast=forecast, samples=kw.get("forecast_samples"), res=res, path=path)
    return res


DWAPlanner.plan = spy
obs, _ = env.reset(seed=seed)
policy.reset()
found = None
for t in range(800):
    action, _ = policy.predict(obs)
    res, p = captured["res"], captured["params"]
    if res.status == "ok" and captured["samples"] is not None:
        pts = res.trajectories[:, 1:, :2]
        by_max = forecast_check(pts, captured["forecast"], p).hit
        reach = np.hypot(*pts[:, -1].T).max()  # a cycle at speed, so the rollouts reach into the crowd
        if reach >= MIN_REACH and by_max[res.admissible].all():  # the max leaves none of those the chance admits
            found = dict(captured, t=t, by_max=by_max)
            break
    obs, _, term, trunc, _ = env.step(action)
    if term or trunc:
        break
DWAPlanner.plan = orig
if found is None:
    sys.exit(f"no such cycle in {env_id} seed {seed}")

res, p = found["res"], found["params"]
# what the checks read over the 2 s rollouts: the 10 forecast layers and the 10 continued past them
agg = forecast_occupancy(found["forecast"], p)[0].any(axis=0)
count = sum(forecast_occupancy(s, p)[0].any(axis=0).astype(int) for s in found["samples"])
p_col = res.cost_terms["collision_prob"]
extent = [G.x_min, G.x_max, G.y_min, G.y_max]
fig, axes = plt.subplots(1, 2, figsize=(10, 4.6), constrained_layout=True)
for ax in axes:
    ax.set_xlim(-0.2, 3.5)
    ax.set_ylim(-1.8, 1.8)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m, forward)")
    ax.plot(*found["path"][:, :2].T, color="tab:blue", lw=1, ls="--", label="guidance path")
axes[0].imshow(agg.T.astype(float), origin="lower", extent=extent, cmap="Greys", vmin=0, vmax=1)
for i in np.flatnonzero(res.admissible | found["by_max"]):
    axes[0].plot(*res.trajectories[i, :, :2].T, lw=0.6, color="tab:red" if found["by_max"][i] else "tab:green")
axes[0].set_title("per-cell max of the 8 samples, occupied at some step of 2 s\n"
                  "rollouts: red blocked by it, green free", fontsize=10)
axes[0].set_ylabel("y (m, left)")
im = axes[1].imshow(count.T, origin="lower", extent=extent, cmap="Purples", vmin=0, vmax=8)
cmap = plt.get_cmap("RdYlGn_r")
for i in range(len(res.trajectories)):
    if res.admissible[i] or p_col[i] <= 0.5:
        axes[1].plot(*res.trajectories[i, :, :2].T, lw=0.8 if res.admissible[i] else 0.4, color=cmap(p_col[i]),
                     alpha=1.0 if res.admissible[i] else 0.35)
axes[1].plot(*res.trajectories[res.best_index, :, :2].T, lw=3, color="black", label="driven")
axes[1].set_title(f"in how many samples each cell is occupied; rollouts by P(collision)\n"
                  f"solid: admissible at alpha = {p.chance_alpha}", fontsize=10)
fig.colorbar(im, ax=axes[1], label="samples (of 8)")
axes[1].legend(loc="lower left", fontsize=8)
fig.suptitle(f"{env_id} seed {seed}, cycle {found['t']} (t = {found['t'] * 0.1:.1f} s): "
             f"driven rollout meets {int(round(p_col[res.best_index] * 8))} of 8 samples")
fig.savefig(out, dpi=110)
print(f"wrote {out}: cycle {found['t']}, {int(res.admissible.sum())} chance-admissible rollouts, "
      f"P(collision) of the driven one {p_col[res.best_index]:.3f}")
