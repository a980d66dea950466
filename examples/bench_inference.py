"""Actions per second of the shipped diffusion policy per runtime: one CPU thread, batch 1, p50 and p99 latency.

    python examples/bench_inference.py            # the full run (~10 min on an idle core; inductor compiles)
    python examples/bench_inference.py --quick    # fewer calls, no AOTInductor compile (~2 min)

Rows (all DDIM-5, eta = 0, fp32 unless said, the shipped ``dmloco-pretrained`` weights):

* eager PyTorch, ``DiffusionPolicy.predict_action`` as the evaluation runs it (FiLM recomputed in
  every step: DPPO's arithmetic, so a finetuned policy acts bit for bit as in training), the same
  chain with the FiLM conditioning of all five steps precomputed once per action (what the export
  graphs do; it agrees to rounding only), and DDPM-100 (the DiffuseLoco sampler);
* ONNX Runtime, one intra-op thread, three designs of the exported graph: the whole chain
  unrolled in one graph in matrix form (``FlatChain``, what ``dmloco export`` writes), the whole
  chain through the network's own (B, C, 1) code (``DeterministicChain``), and the denoiser alone
  called five times from a Python loop (the classic design: one graph per denoising call);
* ONNX Runtime int8 (dynamic quantization of the weights) where its parity holds (<= 1e-3);
* the same artifact through the batched-policy wrapper the harness and the controller call;
* ``dmloco-fast``, ``dmloco`` distilled into a one-level UNet (``dmloco distill``), eager and
  through ONNX Runtime, its parity against its own eager actions (when its file is there);
* AOTInductor (``torch.export`` + ``aoti_compile_and_package``), unless ``--quick``;
* TensorRT and GPU rows when a CUDA GPU is present (skipped with the reason otherwise).

Every row's parity is its max |action - eager action| on histories recorded in a real rollout
(a reset included). Latency is wall time per call; ``cpu_ms_p50`` is the calling thread's CPU
time per call (what the call costs when the core is not shared). The machine's load is recorded
before and after (``os.getloadavg``, the busiest other processes): run it on an idle machine.
Writes ``examples/results/bench_inference.{json,md,png}``.
"""

from __future__ import annotations

import json
import os
import platform
import statistics
import subprocess
import tempfile
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from dmloco_algos.deploy.backends import OnnxRunner, backend, write_onnx
from dmloco_algos.deploy.export import export_policy, max_abs_diff, source_facts
from dmloco_algos.deploy.graph import DeterministicChain, export_graph
from dmloco_algos.deploy.probes import eager_actions, record_histories
from dmloco_algos.deploy.runtime import load_artifact
from dmloco_algos.diffusion import PRETRAINED_PATH, DiffusionPolicy, SamplerConfig
from dmloco_algos.diffusion.batch_policy import DiffusionBatchPolicy
from dmloco_algos.diffusion.experiments import parse_args
from dmloco_algos.diffusion.loading import FAST_PATH
from dmloco_algos.diffusion.sampling import sample_chain

PAPER = {
    "paper: TensorRT, RTX 4080 laptop GPU": 142.0,
    "paper: TensorRT, Jetson Orin NX": 53.0,
    "paper: PyTorch fp32, RTX 4080 laptop GPU (DDIM-5)": 1 / 0.028,
    "paper: PyTorch fp32, RTX 4080 laptop GPU (DDPM-100)": 1 / 0.53,
}
"""The paper's inference frequencies (Hz = actions/s) and its sampling-ablation times per action."""
CONTROL_HZ = 50.0
IDLE_LOAD = 0.5
"""A run counts as on an idle machine when the 1-minute load average before and after stays below this."""


@dataclass
class Args:
    quick: bool = False
    """fewer calls per row and no AOTInductor compile (the machine-check run)"""
    calls: int = 400
    """timed calls per row (--quick: 100)"""
    ddpm_calls: int = 20
    """timed calls of the DDPM-100 row (--quick: 5)"""
    probe_steps: int = 96
    """control steps of the recorded rollout whose histories check parity"""
    out: str = "examples/results/bench_inference"
    """results prefix: .json, .md, .png"""


def cpu_state() -> dict[str, Any]:
    """Load averages, cores, CPU model and the busiest processes (other jobs sharing the machine)."""
    model = next(
        (
            line.split(":", 1)[1].strip()
            for line in Path("/proc/cpuinfo").read_text().splitlines()
            if "model name" in line
        ),
        platform.processor(),
    )
    try:
        top = subprocess.run(
            ["ps", "-eo", "pcpu,comm", "--sort=-pcpu", "--no-headers"], capture_output=True, text=True, timeout=5
        ).stdout.splitlines()[:4]
    except (OSError, subprocess.SubprocessError):
        top = []
    return {
        "loadavg_1_5_15": [round(v, 2) for v in os.getloadavg()],
        "cpus": os.cpu_count(),
        "cpu_model": model,
        "busiest_processes": [line.strip() for line in top],
    }


def time_calls(call: Callable[[], Any], calls: int, warmup: int = 20) -> dict[str, float]:
    """Wall and thread-CPU time of ``calls`` calls: p50, p99 (ms) and actions/s at the p50."""
    for _ in range(warmup):
        call()
    wall, cpu = [], []
    for _ in range(calls):
        t0, c0 = time.perf_counter(), time.thread_time()
        call()
        cpu.append(time.thread_time() - c0)
        wall.append(time.perf_counter() - t0)
    p50 = statistics.median(wall)
    return {
        "actions_per_s": round(1.0 / p50, 1),
        "p50_ms": round(1e3 * p50, 3),
        "p99_ms": round(1e3 * float(np.percentile(wall, 99)), 3),
        "cpu_ms_p50": round(1e3 * statistics.median(cpu), 3),
        "calls": calls,
    }


def row(name: str, call: Callable[[], Any], calls: int, parity: float | None, **facts: Any) -> dict[str, Any]:
    result = {"row": name, **time_calls(call, calls), "parity_max_abs_diff": parity, **facts}
    print(json.dumps(result))
    return result


def precomputed_conditioning_action(policy: DiffusionPolicy, obs: dict[str, torch.Tensor]) -> torch.Tensor:
    """Deterministic DDIM with the FiLM conditioning of all five steps computed once per action."""
    network = policy.network
    grid = policy._ddim_grid
    generator = torch.Generator().manual_seed(policy.sampler.noise_seed)
    embedding = network.encode_obs(policy.normalizer.normalize_obs(obs["state"], obs["goal"]))
    films = network.conditioning(grid.timesteps, embedding)
    noise = policy.initial_noise(obs["state"].shape[0], generator, shared=True)
    denoise = lambda k, x: network.denoise_conditioned(x, films[k])  # noqa: E731
    clean = sample_chain(denoise, noise, grid).action
    return torch.clamp(policy.normalizer.action.unnormalize(clean), -1.0, 1.0)


class DenoiserStep(torch.nn.Module):
    """One UNet call as its own graph: (x (B, Ta, Da), FiLM (B, F)) -> epsilon, for the Python-loop design."""

    def __init__(self, policy: DiffusionPolicy) -> None:
        super().__init__()
        self.network = policy.network

    def forward(self, x: torch.Tensor, film: torch.Tensor) -> torch.Tensor:
        return self.network.denoise_conditioned(x, film)


class Conditioning(torch.nn.Module):
    """Encoder and the FiLM of all K steps as one graph: raw histories -> (K, B, F)."""

    def __init__(self, policy: DiffusionPolicy) -> None:
        super().__init__()
        self.policy = policy
        self.register_buffer("timesteps", policy._ddim_grid.timesteps.clone())

    def forward(self, state: torch.Tensor, goal: torch.Tensor) -> torch.Tensor:
        p = self.policy
        return p.network.conditioning(self.timesteps, p.network.encode_obs(p.normalizer.normalize_obs(state, goal)))


def python_loop_runner(policy: DiffusionPolicy, directory: Path) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
    """The denoiser-alone design: a conditioning graph, then five denoiser graph calls and the DDIM update in NumPy."""
    import onnxruntime as ort  # noqa: F401  (OnnxRunner needs it)

    state, goal = torch.zeros(1, 30, 42), torch.zeros(1, 30, 7)
    film = Conditioning(policy)(state, goal)
    x = torch.zeros(1, 1, policy.layout.action_dim)
    conditioning = OnnxRunner(write_onnx(Conditioning(policy), (state, goal), directory / "conditioning.onnx"))
    step_path = directory / "denoiser.onnx"
    with torch.no_grad():
        torch.onnx.export(
            DenoiserStep(policy),
            (x, film[0]),
            str(step_path),
            input_names=["x", "film"],
            dynamic_axes={"x": {0: "batch"}, "film": {0: "batch"}},
            dynamo=False,
            opset_version=17,
        )
    denoiser = OnnxRunner(step_path).session
    grid = policy._ddim_grid
    coefficients = [(float(grid.alpha_prod[k]), float(grid.alpha_prod_prev[k])) for k in range(grid.num_steps)]
    noise = DeterministicChain(policy).noise.numpy()
    center, spread = (t.numpy() for t in (policy.normalizer.action.center, policy.normalizer.action.spread))

    def run(s: np.ndarray, g: np.ndarray) -> np.ndarray:
        films = conditioning(s, g)
        x = np.repeat(noise, len(s), axis=0)
        for k, (a_t, a_prev) in enumerate(coefficients):
            eps = denoiser.run(None, {"x": x, "film": films[k]})[0]
            clean = np.clip((x - (1 - a_t) ** 0.5 * eps) / a_t**0.5, -1.0, 1.0)
            x = a_prev**0.5 * clean + (1 - a_prev) ** 0.5 * eps
        return np.clip(x * spread + center, -1.0, 1.0)

    return run


def onnx_rows(policy, probes, one, reference, calls, directory: Path) -> list[dict[str, Any]]:
    """ONNX Runtime: the three graph designs, int8, and the artifact through the batched-policy wrapper."""
    rows = []
    artifact = export_policy(policy, directory / "onnx", "onnx", source_facts(str(PRETRAINED_PATH), policy))
    exported = load_artifact(artifact)
    rows.append(
        row(
            "ONNX Runtime, whole chain in one graph, matrix form (dmloco export)",
            lambda: exported.actions(*one),
            calls,
            max_abs_diff(exported.actions(probes["state"], probes["goal"]), reference),
            backend="onnx",
            graph="FlatChain",
        )
    )
    generic = OnnxRunner(write_onnx(DeterministicChain(policy).eval(), _example(probes), directory / "generic.onnx"))
    rows.append(
        row(
            "ONNX Runtime, whole chain in one graph, the network's (B, C, 1) code",
            lambda: generic(*one),
            calls,
            max_abs_diff(generic(probes["state"], probes["goal"]), reference),
            backend="onnx",
            graph="DeterministicChain",
        )
    )
    loop = python_loop_runner(policy, directory)
    rows.append(
        row(
            "ONNX Runtime, denoiser alone x 5 from a Python loop",
            lambda: loop(*one),
            calls,
            max_abs_diff(loop(probes["state"], probes["goal"]), reference),
            backend="onnx",
            graph="conditioning graph + 5 denoiser calls",
        )
    )
    rows.append(int8_row(artifact, probes, one, reference, calls, directory))
    batch_policy = DiffusionBatchPolicy(exported)
    observation = {"state": one[0], "goal": one[1]}
    rows.append(
        row(
            "ONNX Runtime artifact through the batched-policy wrapper (what the controller calls)",
            lambda: batch_policy(observation),
            calls,
            None,
            backend="onnx",
        )
    )
    return rows


def int8_row(artifact: Path, probes, one, reference, calls, directory: Path) -> dict[str, Any]:
    """Dynamic int8 quantization of the exported graph's weights; parity reported, the bar is 1e-3."""
    from onnxruntime.quantization import QuantType, quantize_dynamic

    path = directory / "policy.int8.onnx"
    quantize_dynamic(str(artifact / "policy.onnx"), str(path), weight_type=QuantType.QInt8)
    runner = OnnxRunner(path)
    parity = max_abs_diff(runner(probes["state"], probes["goal"]), reference)
    return row(
        "ONNX Runtime int8 (dynamic quantization)",
        lambda: runner(*one),
        calls,
        parity,
        backend="onnx",
        precision="int8",
        parity_holds=parity <= 1e-3,
    )


def _example(probes) -> tuple[torch.Tensor, torch.Tensor]:
    return torch.as_tensor(probes["state"][:2]), torch.as_tensor(probes["goal"][:2])


def compiled_rows(policy, probes, one, reference, calls, directory: Path, quick: bool) -> list[dict[str, Any]]:
    """AOTInductor (unless quick) and TensorRT / GPU (or why they are skipped)."""
    rows: list[dict[str, Any]] = []
    for name in ("inductor", "tensorrt"):
        reason = backend(name).unavailable() or (
            "skipped by --quick (compiles for minutes)" if quick and name == "inductor" else None
        )
        if reason:
            rows.append({"row": f"{name}", "skipped": reason})
            print(json.dumps(rows[-1]))
            continue
        started = time.perf_counter()
        artifact = export_policy(policy, directory / name, name, source_facts(str(PRETRAINED_PATH), policy))
        exported = load_artifact(artifact)
        rows.append(
            row(
                f"{name} (torch.export + AOTInductor)" if name == "inductor" else "TensorRT fp32, CUDA GPU",
                lambda exported=exported: exported.actions(*one),
                calls,
                max_abs_diff(exported.actions(probes["state"], probes["goal"]), reference),
                backend=name,
                export_s=round(time.perf_counter() - started, 1),
            )
        )
    return rows


def eager_rows(policy, probes, one, reference, args: Args) -> list[dict[str, Any]]:
    obs = {"state": torch.as_tensor(one[0]), "goal": torch.as_tensor(one[1])}
    probe_obs = {"state": torch.as_tensor(probes["state"]), "goal": torch.as_tensor(probes["goal"])}
    rows = []
    with torch.inference_mode():
        rows.append(
            row(
                "eager PyTorch, predict_action (FiLM in every step, as DPPO computes it)",
                lambda: policy.predict_action(obs, deterministic=True),
                args.calls,
                0.0,
                backend="eager",
            )
        )
        rows.append(
            flat_chain_row(
                policy, probes, one, reference, args.calls, "eager PyTorch, the exported graph (FlatChain) run eagerly"
            )
        )
        precomputed = max_abs_diff(precomputed_conditioning_action(policy, probe_obs).numpy(), reference)
        rows.append(
            row(
                "eager PyTorch, FiLM conditioning precomputed once per action",
                lambda: precomputed_conditioning_action(policy, obs),
                args.calls,
                precomputed,
                backend="eager",
            )
        )
        policy.set_sampler(SamplerConfig("ddpm", 100, 0.0))
        rows.append(
            row(
                "eager PyTorch, DDPM-100",
                lambda: policy.predict_action(obs, deterministic=True),
                args.ddpm_calls,
                None,
                backend="eager",
                sampler="DDPM-100",
            )
        )
        policy.set_sampler(SamplerConfig("ddim", 5, 0.0))
    return rows


def flat_chain_row(
    model: DiffusionPolicy, probes, one, reference, calls: int, name: str, **facts: Any
) -> dict[str, Any]:
    """The graph ``dmloco export`` writes (normalizer folded, FiLM once per action, scheduler constants as
    numbers), run by eager PyTorch: the precomputed algebra without an export runtime."""
    chain = export_graph(model)
    state, goal = (torch.as_tensor(x) for x in one)
    with torch.inference_mode():
        parity = max_abs_diff(
            chain(torch.as_tensor(probes["state"]), torch.as_tensor(probes["goal"])).numpy(), reference
        )
        return row(
            name, lambda: chain(state, goal), calls, parity, backend="eager", graph=type(chain).__name__, **facts
        )


def student_rows(probes, one, calls: int, directory: Path) -> list[dict[str, Any]]:
    """``dmloco-fast`` (the distilled one-level UNet): eager ``predict_action`` and its exported chain."""
    if not FAST_PATH.exists():
        rows = [{"row": "dmloco-fast", "skipped": f"{FAST_PATH} is missing (dmloco distill --ship makes it)"}]
        print(json.dumps(rows[0]))
        return rows
    student = DiffusionPolicy.load_checkpoint(FAST_PATH).requires_grad_(False)
    reference = eager_actions(student, probes["state"], probes["goal"])
    obs = {"state": torch.as_tensor(one[0]), "goal": torch.as_tensor(one[1])}
    sizes = {"policy": "dmloco-fast", "down_dims": list(student.network.config.down_dims)}
    with torch.inference_mode():
        eager = row(
            "eager PyTorch, dmloco-fast (distilled one-level UNet), predict_action",
            lambda: student.predict_action(obs, deterministic=True),
            calls,
            0.0,
            backend="eager",
            **sizes,
        )
    flat = flat_chain_row(
        student,
        probes,
        one,
        reference,
        calls,
        "eager PyTorch, dmloco-fast, the exported graph (FlatChain) run eagerly",
        **sizes,
    )
    artifact = export_policy(student, directory / "fast-onnx", "onnx", source_facts(str(FAST_PATH), student))
    exported = load_artifact(artifact)
    onnx = row(
        "ONNX Runtime, dmloco-fast, whole chain in one graph, matrix form (dmloco export)",
        lambda: exported.actions(*one),
        calls,
        max_abs_diff(exported.actions(probes["state"], probes["goal"]), reference),
        backend="onnx",
        graph="FlatChain",
        **sizes,
    )
    return [eager, flat, onnx]


def write_table(result: dict[str, Any], path: Path) -> None:
    lines = [
        "| runtime (DDIM-5, fp32 unless said, 1 CPU thread, batch 1) | actions/s | p50 ms | p99 ms | CPU ms p50 | max abs diff vs eager |",
        "|---|---|---|---|---|---|",
    ]
    for r in result["rows"]:
        if "skipped" in r:
            lines.append(f"| {r['row']} | skipped: {r['skipped']} | | | | |")
            continue
        parity = "" if r["parity_max_abs_diff"] is None else f"{r['parity_max_abs_diff']:.1e}"
        lines.append(
            f"| {r['row']} | {r['actions_per_s']:,.0f} | {r['p50_ms']:.2f} | {r['p99_ms']:.2f} | {r['cpu_ms_p50']:.2f} | {parity} |"
        )
    for name, hz in PAPER.items():
        lines.append(f"| {name} | {hz:,.0f} | {1e3 / hz:.1f} | | | |")
    state = result["cpu_before"]
    lines.append("")
    lines.append(
        f"Machine idle: {result['machine_idle']} (1-minute load < {IDLE_LOAD} before and after). "
        f"Load average before / after: {state['loadavg_1_5_15']} / {result['cpu_after']['loadavg_1_5_15']} "
        f"on {state['cpus']} CPUs ({state['cpu_model']}); busiest processes: {'; '.join(state['busiest_processes'])}."
    )
    path.write_text("\n".join(lines) + "\n")


def plot(result: dict[str, Any], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    timed = [r for r in result["rows"] if "actions_per_s" in r]
    names = [r["row"] for r in timed] + list(PAPER)
    values = [r["actions_per_s"] for r in timed] + list(PAPER.values())
    fails = [r.get("parity_holds") is False for r in timed]
    colors = ["tab:orange" if fail else "tab:blue" for fail in fails] + ["tab:gray"] * len(PAPER)
    fig, ax = plt.subplots(figsize=(9, 0.45 * len(names) + 1.5))
    ax.barh(range(len(names)), values, color=colors)
    ax.axvline(CONTROL_HZ, color="tab:red", linestyle="--", label="50 Hz control rate")
    ax.set_xscale("log")
    ax.set_yticks(range(len(names)), [n if len(n) < 70 else n[:67] + "..." for n in names], fontsize=7)
    ax.invert_yaxis()
    ax.set_xlabel("actions per second (log scale)")
    load = result["cpu_before"]["loadavg_1_5_15"][0]
    ax.set_title(
        f"DDIM-5, 1 CPU thread, batch 1 (blue; orange: parity > 1e-3); gray: the paper's\n"
        f"load average {load} on {result['cpu_before']['cpus']} CPUs while timing",
        fontsize=9,
    )
    ax.legend(loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main() -> None:
    args = parse_args(Args, __doc__)
    if args.quick:
        args.calls, args.ddpm_calls = 100, 5
    torch.set_num_threads(1)
    before = cpu_state()
    policy = DiffusionPolicy.load_checkpoint(PRETRAINED_PATH).requires_grad_(False)
    probes = record_histories(policy, args.probe_steps)
    reference = eager_actions(policy, probes["state"], probes["goal"])
    one = (probes["state"][-1:], probes["goal"][-1:])  # a walking history, batch 1
    with tempfile.TemporaryDirectory() as scratch:
        rows = eager_rows(policy, probes, one, reference, args)
        rows += onnx_rows(policy, probes, one, reference, args.calls, Path(scratch))
        rows += compiled_rows(policy, probes, one, reference, args.calls, Path(scratch), args.quick)
        rows += student_rows(probes, one, args.calls, Path(scratch))
    result = {
        "rows": rows,
        "paper_actions_per_s": PAPER,
        "probes": {"histories": int(len(probes["state"])), "zero_filled_after_reset": int(probes["reset"].sum())},
        "cpu_before": before,
        "cpu_after": cpu_state(),
        "machine_idle": max(before["loadavg_1_5_15"][0], cpu_state()["loadavg_1_5_15"][0]) < IDLE_LOAD,
        "torch_threads": torch.get_num_threads(),
        "versions": {"torch": torch.__version__, "onnxruntime": __import__("onnxruntime").__version__},
        "args": asdict(args),
    }
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.with_suffix(".json").write_text(json.dumps(result, indent=2) + "\n")
    write_table(result, out.with_suffix(".md"))
    plot(result, out.with_suffix(".png"))
    print(out.with_suffix(".md").read_text())


if __name__ == "__main__":
    main()
