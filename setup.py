"""forte-gym: FORTE (Forecasting Occupancy for Spatiotemporal Risk-Aware Planning) as a
Python product: pymunk crowd environments with a Gymnasium API, the FORTE policy, the
SCOPE-family and HEIGHT-style baselines, and the paper's evaluations."""
from setuptools import find_packages, setup

setup(
    name="forte-gym",
    version="0.3.0",
    description="FORTE crowd navigation: LiDAR OGM forecasting with latent diffusion and "
    "topology-driven spatiotemporal risk-aware planning, on pymunk Gymnasium environments",
    long_description=open("README.md", encoding="utf-8").read(),
    long_description_content_type="text/markdown",
    python_requires=">=3.10",
    packages=find_packages(include=["forte_gym*", "envs*", "policies*", "baselines*"]),
    package_data={"forte_gym": ["assets/*.safetensors", "assets/*.json"],
                  "baselines": ["assets/*.safetensors", "assets/*.json", "*/assets/*.zip"]},
    install_requires=[
        # torch first in the Makefile (pinned there to the CPU build on disk); any 2.x works.
        "torch>=2.1",
        "gymnasium>=1.0",
        "pymunk>=6.6",
        "numpy>=1.24",
        "scipy>=1.12",  # 1.12: scipy.optimize.isotonic_regression (forecast calibration)
        "numba>=0.59",  # the lattice search's compiled inner loops (forte_gym.planning.lattice_kernels)
        "stable-baselines3>=2.3",
        "sb3-contrib>=2.9",  # RecurrentPPO: the recurrent HEIGHT-style agent
        "scikit-image>=0.22",
        "safetensors>=0.4",
        "tqdm>=4.60",
        "matplotlib>=3.7",  # plots: predict-bench, eval-nav --plots (path pictures)
        "imageio>=2.31",  # GIFs: demo, eval-nav --clips
        "pillow>=10",
    ],
    extras_require={
        "test": ["pytest>=7.4", "ruff>=0.5", "moviepy>=1.0"],
        "profile": ["pyinstrument>=4.6"],
        # eval-nav --backend ray (Ray core: tasks on a local instance or a cluster); tested
        # with 2.61; the task API it uses (remote, wait, cancel) is stable since 2.x
        "ray": ["ray>=2.9"],
    },
    entry_points={
        "console_scripts": ["forte-gym=forte_gym.cli:main"],
        # the baselines register themselves (policies.make_policy / prediction.make_predictor)
        "forte_gym.methods": ["baselines = baselines.nav_methods:NAV_METHODS"],
        "forte_gym.predictors": ["baselines = baselines.nav_methods:PREDICTORS"],
        # ... and hand the CLI their training and import functions (forte_gym.commands.hooks)
        "forte_gym.commands": ["baselines = baselines.nav_methods:COMMAND_HOOKS"],
    },
)
