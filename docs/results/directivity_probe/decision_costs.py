import gymnasium as gym, numpy as np, forte_gym, sys
from policies import make_policy
from forte_gym.geometry import transform_points
env_id = sys.argv[1]
stats = []
for seed in range(10):
    env = gym.make(env_id); obs, _ = env.reset(seed=seed)
    rec_side = float(np.sign(env.unwrapped.crowd.pos[1, 1]))
    pol = make_policy("forte-dwa", predictor="oracle", tau=20, dwa={"n_steps": 30}, tsr={"d_g": 5.0}); pol.attach_env(env)
    for t in range(200):
        a, _ = pol.predict(obs); obs, *_ = env.step(a)
        r = pol.last_records[0]
        if r.guidance.status == "reuse": continue
        lanes = {}
        for c in r.guidance.representatives:
            xy = transform_points(r.pose, c.path); ins = (xy[:, 0] > 3.2) & (xy[:, 0] < 8.0)
            if ins.any():
                s = "rec" if np.sign(np.median(xy[ins, 1])) == rec_side else "onc"
                lanes.setdefault(s, (c.J_arr, c.J_dir))
        if len(lanes) == 2:
            stats.append((lanes["onc"][0], lanes["rec"][0], lanes["onc"][1], lanes["rec"][1]))
a = np.array(stats)
print(env_id, "decision cycles with both lanes:", len(a))
print(" J_arr onc > rec: %.2f, equal: %.2f; J_dir nonzero onc %.2f rec %.2f; J_dir onc > rec %.2f" % (np.mean(a[:,0] > a[:,1]), np.mean(a[:,0] == a[:,1]), np.mean(a[:,2] != 0), np.mean(a[:,3] != 0), np.mean(a[:,2] > a[:,3])))
print(" median J_arr onc/rec", np.median(a[:,0]), np.median(a[:,1]), " mean J_dir onc/rec", a[:,2].mean().round(3), a[:,3].mean().round(3))
