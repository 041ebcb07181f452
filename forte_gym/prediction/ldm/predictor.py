"""``LDMPredictor``: FORTE's latent diffusion OGM predictor behind the Predictor interface.

``forecast(history)``: scans -> ``prepare_forte_inputs`` (past scans aligned to the one-step
ahead frame F^_{t+1}, Bayesian static map) -> c_t -> DDIM over all tau future latents for
N_s samples in one batch -> decode -> per-cell aggregate over the samples (``aggregate``: the
mean by default, the paper's; FORTE's policy asks for the max). All tau steps are expressed in
F^_{t+1}, so ``Forecast.frames`` repeats that pose.
"""
from __future__ import annotations

import platform
import time
from pathlib import Path

import numpy as np
import torch

from forte_gym.mapping.grid import DEFAULT_GRID, GridSpec
from forte_gym.prediction.base import Forecast, History
from forte_gym.threads import predictor_threads, torch_threads

from .checkpoint import ASSETS_DIR, DEFAULT_WEIGHTS, LDMWeightsError, load_model, read_config
from .model import LatentDiffusionOGM

SAMPLE_PARALLEL = False  # LDMPredictor(sample_parallel=) default (docs/timings.md: measured choice)


class LDMPredictor:
    """FORTE's LDM predictor (Sec. IV-B). Loads ``forte_gym/assets/ldm_ogm.safetensors`` by default.

    weights: a .safetensors file with its .json config beside it (None: the shipped weights)
    num_steps: DDIM steps (None: the config's ``sample_steps``)
    eta: DDIM eta (None: the config's, 0 = deterministic given the initial noise)
    dtype: "float32" or "bfloat16" (the network only; bf16 is faster on CPUs with AMX)
    keep_samples: also return the N_s individual sample forecasts
    aggregate: how the N_s samples become ``Forecast.probs``: "mean" (the paper), "max" (per-cell
        maximum over the samples), "q<percent>" (per-cell quantile, e.g. "q75") or "fraction" (the
        per-cell fraction of samples at or above 0.5: the collision probability DWA's chance
        constraint reads off the samples, as one grid)
    threads: torch CPU threads of the network, whatever ``torch.get_num_threads()`` says
        (None: ``forte_gym.threads.predictor_threads()`` at each forecast, 1 unless the program
        called ``forte_gym.threads.set_torch_threads``); see :mod:`forte_gym.threads`
    sample_parallel: how the network uses its ``threads`` (n > 1): True splits the N_s samples
        into n groups denoised and decoded in parallel, each op on one thread (the shared
        condition still runs on n threads); False splits every op over n threads (torch's
        intra-op parallelism). The forecast is the same either way (``LatentDiffusionOGM.sample``)
    grid: the grid the inputs are built on and the forecast is made on (None: the paper's
        forward ``DEFAULT_GRID``, the one the weights were trained on). The network is fully
        convolutional, so another grid whose sides are multiples of 8 (``WIDE_GRID``, 96 x 96)
        runs the same weights on it (our extension; ``ForteConfig.forecast_grid="wide"``); the
        cost grows with the cells (2.25x for the wide grid)
    compile: ``torch.compile`` (inductor) the networks the forecast runs (denoiser, autoencoder,
        conditioner), in place on ``self.model``, so a forecast runs generated C++ kernels
        instead of eager ops (docs/timings.md measures it). Off by default: the first forecast
        (and the first of each new batch shape, e.g. another ``n_samples``) compiles, about a
        minute on a 2-core CPU, and it needs a C++ compiler. The forecast is the eager one to
        float32 rounding. Only with the intra-op layout (``sample_parallel=False``)
    static_threshold: the static map's binary threshold, for the m_t mask of the inputs and of
        the residual base (None: 0.5, what the weights were trained with; the network reads m_t's
        probabilities, which the threshold leaves alone). ``RECEDING_THRESHOLD`` (0.85) keeps
        walkers that walk away from the sensor out of the mask, so cv-track's base moves them
        (:mod:`forte_gym.mapping.static_map`; our extension, off by default)

    The weights are loaded and checked (shape, finiteness) here, so bad weights fail at
    construction, never at the first forecast.
    """

    name = "ldm"

    def __init__(
        self,
        weights: str | Path | None = None,
        device: str = "cpu",
        num_steps: int | None = None,
        eta: float | None = None,
        dtype: str = "float32",
        keep_samples: bool = False,
        model: LatentDiffusionOGM | None = None,
        aggregate: str = "mean",
        threads: int | None = None,
        grid: GridSpec | None = None,
        sample_parallel: bool = SAMPLE_PARALLEL,
        compile: bool = False,
        static_threshold: float | None = None,
    ) -> None:
        self.weights = Path(weights) if weights is not None else DEFAULT_WEIGHTS
        if model is None:
            model, self.meta = load_model(self.weights, device)
        else:
            self.meta = {}
        if dtype not in ("float32", "bfloat16"):
            raise ValueError(f"dtype must be 'float32' or 'bfloat16', got {dtype!r}")
        self.model = model.to(device=device, dtype=getattr(torch, dtype)).eval()
        self.device = torch.device(device)
        self.num_steps = num_steps
        self.eta = eta
        self.keep_samples = keep_samples
        self.aggregate = aggregate
        self._quantile = parse_aggregate(aggregate)
        if threads is not None and (isinstance(threads, bool) or not isinstance(threads, int) or threads < 1):
            raise ValueError(f"threads must be a positive int or None, got {threads!r}")
        self.threads = threads
        self.sample_parallel = bool(sample_parallel)
        self.grid = DEFAULT_GRID if grid is None else grid
        self.model.latent_shape_for(self.grid.size, self.grid.size)  # a grid the network cannot take fails here
        from forte_gym.mapping.static_map import static_params

        # the static map's binary threshold: for the inputs' m_t mask and the residual base's
        self.static_map = static_params(static_threshold)
        if compile and self.sample_parallel:
            raise ValueError("compile: the compiled networks run in the intra-op layout only (sample_parallel=False)")
        self.compiled = bool(compile)
        if self.compiled:
            compile_networks(self.model)

    @property
    def tau(self) -> int:
        """Forecast layers (the model's horizon)."""
        return self.model.cfg.tau

    @property
    def history_length(self) -> int:
        """Past scans the model reads (as many as it forecasts, the paper's T = tau)."""
        return self.model.cfg.tau

    @torch.no_grad()
    def forecast_from_inputs(
        self,
        past_ogm: np.ndarray | torch.Tensor,
        static_map: np.ndarray | torch.Tensor,
        n_samples: int = 8,
        generator: torch.Generator | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Aligned (tau, H, W) past OGMs + (H, W) static map -> (aggregate (tau, H, W), samples
        (N_s, tau, H, W))."""
        threads = self.threads or predictor_threads()
        workers = threads if self.sample_parallel and self.device.type == "cpu" else 1
        self.model.static_threshold = self.static_map.threshold  # a model shared by two predictors serves each its own
        with torch_threads(threads):  # every torch op of the forecast
            past = torch.as_tensor(np.asarray(past_ogm, dtype=np.float32))[None].to(self.device)
            static = torch.as_tensor(np.asarray(static_map, dtype=np.float32))[None].to(self.device)
            samples = self.model.sample(past, static, n_samples, self.num_steps, generator, self.eta, workers)[0]
            return self._aggregate(samples).cpu().numpy(), samples.cpu().numpy()

    def _aggregate(self, samples: torch.Tensor) -> torch.Tensor:
        """(N_s, tau, H, W) sample forecasts -> (tau, H, W) per ``aggregate`` (mean, max or quantile)."""
        return pool_samples(samples, self._quantile, 0)

    def forecast(
        self, history: History, n_samples: int = 8, generator: torch.Generator | None = None
    ) -> Forecast:
        from forte_gym.mapping.pipeline import prepare_forte_inputs

        t0 = time.perf_counter()
        inputs = prepare_forte_inputs(history, self.grid, self.static_map)
        t1 = time.perf_counter()
        probs, samples = self.forecast_from_inputs(inputs.past_ogm, inputs.static_prob, n_samples, generator)
        t2 = time.perf_counter()
        frames = np.repeat(np.asarray(inputs.frame, dtype=np.float64)[None], self.tau, axis=0)
        return Forecast(
            probs=probs.astype(np.float32),
            frames=frames,
            n_samples=n_samples,
            samples=samples.astype(np.float32) if self.keep_samples else None,
            info={
                "time_inputs_s": t1 - t0,
                "time_model_s": t2 - t1,
                "num_steps": self.num_steps or self.model.cfg.diffusion.sample_steps,
            },
        )


# inductor's vector width on x86 (bits): its 512-bit (AVX-512) kernels of the denoiser's fused graph
# return NaN on an AVX-512 AMD EPYC (torch 2.13, gcc 12; every network alone and each of the
# denoiser's blocks alone are correct), its 256-bit (AVX2) kernels the eager forecast
COMPILE_SIMDLEN_X86 = 256


def compile_networks(model: LatentDiffusionOGM) -> None:
    """``torch.compile`` (inductor, static shapes) every network a forecast runs, in place
    (``nn.Module.compile``: parameters and state-dict keys unchanged). Compilation happens at
    each network's first call. On x86 the generated kernels use 256-bit vectors
    (:data:`COMPILE_SIMDLEN_X86`), also where the CPU has AVX-512."""
    options = {"cpp.simdlen": COMPILE_SIMDLEN_X86} if platform.machine().lower() in ("x86_64", "amd64") else None
    for net in (model.denoiser, model.autoencoder.encoder, model.autoencoder.decoder, model.conditioner):
        net.compile(dynamic=False, options=options)


def pool_samples(samples: torch.Tensor, quantile: float | None, dim: int = 0) -> torch.Tensor:
    """Pool sample forecasts over ``dim`` by :func:`parse_aggregate`'s value: None the mean, 0.0 the
    fraction at or above 0.5, 1.0 the max, else that quantile."""
    if quantile is None:
        return samples.mean(dim)
    if quantile == 0.0:  # "fraction"
        return (samples >= 0.5).to(samples.dtype).mean(dim)
    if quantile >= 1.0:
        return samples.amax(dim)
    return torch.quantile(samples, quantile, dim=dim)


def parse_aggregate(aggregate: str) -> float | None:
    """"mean" -> None, "max" -> 1.0, "q75" -> 0.75, "fraction" -> 0.0 (no quantile: the fraction of
    samples at or above 0.5); anything else is a ValueError."""
    if aggregate == "mean":
        return None
    if aggregate == "fraction":
        return 0.0
    if aggregate == "max":
        return 1.0
    if aggregate.startswith("q"):
        try:
            q = float(aggregate[1:]) / 100.0
        except ValueError:
            q = -1.0
        if 0.0 < q <= 1.0:
            return q
    raise ValueError(f"aggregate must be 'mean', 'max', 'fraction' or 'q<percent>' (e.g. 'q75'), got {aggregate!r}")


def make_ldm_predictor(**kwargs) -> LDMPredictor:
    """Registry factory (``make_predictor("ldm", ...)``)."""
    return LDMPredictor(**kwargs)


ONE_STEP_WEIGHTS = ASSETS_DIR / "ldm_ogm_1step.safetensors"
ONE_STEP_HINT = (
    "distil them from the shipped two-step weights with `forte-gym train-ldm --data data/ogm_pedsim_visible "
    "--distill-from forte_gym/assets/ldm_ogm.safetensors --distill-rounds 1 --distill-minutes 60 --out runs/ldm/distill1` "
    f"and copy runs/ldm/distill1/ldm_ogm.safetensors and its .json to {ONE_STEP_WEIGHTS}"
)


def _shipped_variant(weights: str | Path | None, default: Path, what: str, hint: str, **kwargs) -> LDMPredictor:
    """An ``LDMPredictor`` on ``weights`` (default: the shipped file ``default``); a missing file
    raises ``LDMWeightsError`` naming ``what`` and how to make it (``hint``)."""
    path = Path(weights) if weights is not None else default
    if kwargs.get("model") is None and not path.is_file():
        raise LDMWeightsError(f"{what} weights not found: {path}; {hint}")
    return LDMPredictor(weights=path, **kwargs)


def make_ldm_1step_predictor(weights: str | Path | None = None, **kwargs) -> LDMPredictor:
    """Registry factory of "ldm-1step": the shipped LDM with its two DDIM steps distilled into
    one (progressive distillation, ``distill.py``; docs/timings.md has its cost and what it
    forecasts). Every argument is ``LDMPredictor``'s."""
    return _shipped_variant(weights, ONE_STEP_WEIGHTS, "one-step LDM", ONE_STEP_HINT, **kwargs)


OCCUPANCY_WEIGHTS = ASSETS_DIR / "ldm_ogm_occ.safetensors"
OCCUPANCY_HINT = (
    "fine-tune the shipped denoiser with the decoded-x0 occupancy term: `forte-gym train-ldm --data "
    "data/ogm_pedsim_visible --out runs/ldm/occ --resume-from forte_gym/assets/train_state/ldm_ogm "
    "--ldm-minutes 90 --occupancy-weight 4 --occupancy-new-weight 5 --occupancy-frames 4 --window-stride 2 "
    f"--val-every 600 --seed 1`, copy runs/ldm/occ/ldm_ogm.safetensors and its .json to {OCCUPANCY_WEIGHTS} and "
    "set config.diffusion.sample_steps to 2 in that .json (the continued state carries 4; the shipped LDM samples in 2)"
)


def make_ldm_occ_predictor(weights: str | Path | None = None, **kwargs) -> LDMPredictor:
    """Registry factory of "ldm-occ": the shipped LDM's denoiser fine-tuned on the paper's crowd
    setting (pedsim walkers that see the robot, the varied crowds of ``collect``) with the
    decoded-x0 occupancy term beside the v-MSE (``OccupancyLoss``), so that its samples keep the
    walkers cv-track moves (docs/prediction.md has the recipe, its control run and what it
    forecasts). Same network, latent space and sampler; every argument is ``LDMPredictor``'s."""
    return _shipped_variant(weights, OCCUPANCY_WEIGHTS, "occupancy-fine-tuned LDM", OCCUPANCY_HINT, **kwargs)


VDT_WEIGHTS = ASSETS_DIR / "vdt_ogm.safetensors"
VDT_TRAIN_HINT = (
    "train them with `forte-gym train-ldm --denoiser vdt --init-autoencoder forte_gym/assets/ldm_ogm.safetensors "
    "--data data/ogm --out runs/vdt` and pass runs/vdt/ldm_ogm.safetensors as `weights=` (or copy it and its "
    f".json to {VDT_WEIGHTS})"
)


class VDTPredictor(LDMPredictor):
    """The VDT baseline (Lu et al., ICLR 2024): the LDM predictor with the VDT diffusion
    transformer as its denoiser (``vdt.py``), same latent space, inputs and sampler. Loads
    ``forte_gym/assets/vdt_ogm.safetensors`` by default; the weights must hold a VDT denoiser.
    Every argument is ``LDMPredictor``'s."""

    name = "vdt"

    def __init__(self, weights: str | Path | None = None, **kwargs) -> None:
        path = Path(weights) if weights is not None else VDT_WEIGHTS
        if kwargs.get("model") is None:
            if not path.is_file():
                raise LDMWeightsError(f"VDT weights file not found: {path}; {VDT_TRAIN_HINT}")
            cfg, _ = read_config(path)
            if cfg.denoiser != "vdt":
                raise LDMWeightsError(f"{path} holds a {cfg.denoiser!r} denoiser, not VDT; {VDT_TRAIN_HINT}")
        elif kwargs["model"].cfg.denoiser != "vdt":
            raise ValueError(f"model has a {kwargs['model'].cfg.denoiser!r} denoiser, not VDT")
        super().__init__(weights=path, **kwargs)


def make_vdt_predictor(**kwargs) -> VDTPredictor:
    """Registry factory (``make_predictor("vdt", ...)``)."""
    return VDTPredictor(**kwargs)
