#!/usr/bin/env python3
"""How far from float64 is the OFFICIAL WAFT-Stereo PyTorch model when it runs in reduced precision?

A bar for the engine's half-storage parity tolerance: for a committed fixture set (checkpoint,
config, input pairs and the float64 references written by ../shared/reference/gen_fixtures.py),
this script rebuilds the official model exactly as gen_fixtures.py does, loads the fixture's
model.pth (strict, and checks the state_dict digest recorded in arch.json), runs the official
forward for every <fixture>/in_*/{left,right}.png in several precisions and compares the outputs
(disp_pred, delta_disp_preds_<t>, init, delta_info_preds_<t>) with the fixture's <name>_f64.npy.

Modes (keys of the JSON; a mode that cannot run is recorded as the string "unsupported: ..." or
"failed: ..." with the reason):
  f64                        model.double() and float64 inputs, as gen_fixtures.py made the references
                             (sanity: how well this machine reproduces the _f64 files)
  f32                        float32 model and inputs (sanity: compared bit for bit with the fixture's
                             _f32 files; checks.json "f32_vs_f64_max_abs" is copied next to it)
  bf16_autocast              the real torch.autocast("cpu", dtype=torch.bfloat16) of this torch
  f16                        the real model.half() + inputs.half() with this torch's CPU kernels
  f16_autocast               the real torch.autocast("cpu", dtype=torch.float16)
  bf16_autocast_cuda_policy  what the official demo does on the GPU (torch.autocast("cuda",
                             bfloat16)), emulated on the CPU: a TorchFunctionMode applies the CUDA
                             autocast cast lists by op (lower precision: conv, conv_transpose,
                             linear, matmul/bmm...; float32: layer_norm, softmax, sum, exp, log,
                             pow, rsqrt...; widest input: grid_sample, index_put...; any other op
                             runs in its inputs' dtype, e.g. GELU, InstanceNorm, SiLU, bilinear
                             resize, unfold, residual adds), then every op with a bf16 input is
                             computed in float32 from those bf16 values and its result rounded once
                             to bf16 (float32 accumulation, as GPU kernels do)
  bf16_autocast_cuda_policy_lora_merged
                             the same after merge_and_unload() of the encoder's LoRA, as
                             demo/demo.py does before inference
  f16_autocast_cuda_policy   the same CUDA policy with dtype float16
  f16_half_emulated          model.half() + inputs.half(), every op computed in float32 from the
                             half values and rounded once to half: "weights and activations stored
                             as IEEE half, arithmetic in float"
  f16_weights_only           float32 model whose parameters are rounded to half, float32 activations
                             (the share of the error that comes from storing the weights in half)
The emulated modes also run the CPU low-precision kernel of every op, only to check it (missing
kernels, wrong shapes or dtypes, results further than 4 ulps from the float32 computation are
counted). The JSON's "op_dtypes" gives, per mode (first input), the aten ops seen with the dtypes
of their outputs and those counts, the casts made by the autocast policy, and the mismatches.

Run (Debian's python, which has torch 1.13; not the python3 on PATH), from the repository root:
  /usr/bin/python3 bench/official_lowp.py --official-root OFFICIAL \
      --fixture tests/data/official-tiny-s --out tests/data/official-tiny-s/lowp.json
  /usr/bin/python3 bench/official_lowp.py --official-root OFFICIAL \
      --fixture ../shared/fixtures/official-tiny-a --out tests/data/official-tiny-a-lowp.json
(the second: error figures only; the crops stay in ../shared)
Options: --set tiny-s|tiny-a (default: "set" in <fixture>/arch.json), --reference-dir (where
gen_fixtures.py and its shims live, default ../shared/reference beside this repository), --threads (default 1),
--modes a,b,... (default: all).

The official code is imported at run time from --official-root and gen_fixtures.py (with its
timm/peft/einops/yacs shims) from --reference-dir; nothing of either is copied here.
"""
import argparse
import contextlib
import copy
import json
import os
import sys
import warnings
from collections import defaultdict

import numpy as np

ALL_MODES = ["f64", "f32", "bf16_autocast", "bf16_autocast_cuda_policy", "bf16_autocast_cuda_policy_lora_merged",
             "f16", "f16_autocast", "f16_half_emulated", "f16_autocast_cuda_policy", "f16_weights_only"]

# CUDA autocast cast lists (aten/src/ATen/autocast_mode.cpp, the "Autocast" = CUDA dispatch key),
# applied by name to the torch functions / Tensor methods the official code calls (autocast acts on
# these top-level ops too, before they are decomposed): lower precision, float32, widest input type.
# Ops in none of the lists run in the dtype of their inputs (with type promotion for mixed inputs).
CUDA_LOWER = {"conv1d", "conv2d", "conv3d", "conv_tbc", "conv_transpose1d", "conv_transpose2d",
              "conv_transpose3d", "convolution", "_convolution", "prelu", "addmm", "addmv", "addr", "matmul",
              "__matmul__", "__rmatmul__", "mm", "mv", "linear", "addbmm", "baddbmm", "bmm", "chain_matmul",
              "multi_dot", "linalg_multi_dot", "einsum", "scaled_dot_product_attention"}
CUDA_FP32 = {"acos", "asin", "cosh", "erfinv", "exp", "expm1", "log", "log10", "log2", "log1p", "reciprocal",
             "rsqrt", "sinh", "tan", "pow", "__pow__", "__rpow__", "float_power", "softplus", "layer_norm",
             "group_norm", "frobenius_norm", "nuclear_norm", "cosine_similarity", "poisson_nll_loss",
             "cosine_embedding_loss", "nll_loss", "nll_loss2d", "hinge_embedding_loss", "kl_div", "l1_loss",
             "smooth_l1_loss", "huber_loss", "mse_loss", "margin_ranking_loss", "multilabel_margin_loss",
             "soft_margin_loss", "triplet_margin_loss", "multi_margin_loss", "binary_cross_entropy_with_logits",
             "dist", "pdist", "cdist", "renorm", "logsumexp",
             # fp32_set_opt_dtype / fp32_append_dtype: computed in float32, float32 result
             "prod", "softmax", "log_softmax", "cumprod", "cumsum", "sum", "norm"}
CUDA_PROMOTE = {"addcdiv", "addcmul", "atan2", "bilinear", "cross", "dot", "grid_sample", "grid_sampler",
                "index_put", "tensordot", "scatter_add"}


def parse_args():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--official-root", required=True, help="export of the official WAFT-Stereo repository")
    ap.add_argument("--fixture", required=True, help="fixture folder (model.pth, config.yaml, arch.json, in_*/)")
    ap.add_argument("--out", required=True, help="output JSON")
    ap.add_argument("--set", default=None, help="fixture set name in gen_fixtures.SETS (default: arch.json 'set')")
    ap.add_argument("--reference-dir",
                    default=os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..",
                                         "shared", "reference"),
                    help="folder with gen_fixtures.py and shims/")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--modes", default=",".join(ALL_MODES))
    return ap.parse_args()


def first_line(e):
    s = str(e).strip().splitlines()
    return (type(e).__name__ + ": " + (s[0] if s else "")).strip()[:300]


def make_mode_class():
    import torch
    from torch.utils._python_dispatch import TorchDispatchMode
    from torch.utils._pytree import tree_map, tree_flatten
    from torch.overrides import TorchFunctionMode

    def is_lowp_candidate(t):
        return isinstance(t, torch.Tensor) and t.is_floating_point() and t.dtype != torch.float64

    LOWP = (torch.float16, torch.bfloat16)
    EPS = {torch.float16: 2.0 ** -11, torch.bfloat16: 2.0 ** -8}

    class LowpMode(TorchDispatchMode):
        """Sees every aten op (below autograd and autocast) and counts the dtypes of its outputs.

        f32_compute=True (the emulated modes): every non-view op with a float16/bfloat16 input is
        computed in float32 from those (low-precision) values and its result rounded once to the
        dtype the op produces (that of its inputs, with type promotion, or its dtype argument):
        low-precision storage, float32 arithmetic, as GPU kernels (float32 accumulation) do. The CPU
        low-precision kernel of the op is run too, only to check it: where it raises, returns another
        shape or dtype, or lands further than KERNEL_TOL_ULPS ulps (of the largest |value|) from the
        float32 computation, that is counted ("cpu_kernel_*") and listed in kernel_mismatches.
        f32_compute=False (the real modes): the ops run as called, with the same check."""

        KERNEL_TOL_ULPS = 4

        def __init__(self, f32_compute=False):
            super().__init__()
            self.f32_compute = f32_compute
            self.census = defaultdict(lambda: defaultdict(int))
            self.suspects = []
            self.last_op = None

        @staticmethod
        def _written(func, args, kwargs):
            """(position or name) of the arguments the op writes (in-place / out=)"""
            res = []
            for i, a in enumerate(func._schema.arguments):
                if a.alias_info is not None and a.alias_info.is_write:
                    if i < len(args):
                        res.append(i)
                    elif a.name in kwargs:
                        res.append(a.name)
            return res

        def _f32_compute(self, func, args, kwargs, written):
            """func on float32 copies of the low-precision inputs (written arguments cloned, so
            that nothing of the caller is modified). Returns (all results, the first result or the
            written argument, the output dtype implied by the inputs)."""
            flat = [t for t in tree_flatten((args, kwargs))[0] if is_lowp_candidate(t)]
            dts = {t.dtype for t in flat}
            out_dt = dts.pop() if len(dts) == 1 else torch.float32
            up = lambda t: t.float() if isinstance(t, torch.Tensor) and t.dtype in LOWP else t
            uargs, ukwargs = list(tree_map(up, args)), tree_map(up, kwargs)
            for w in written:
                if isinstance(w, int):
                    if uargs[w] is args[w]:
                        uargs[w] = args[w].clone()
                elif ukwargs[w] is kwargs[w]:
                    ukwargs[w] = kwargs[w].clone()
            out = func(*uargs, **ukwargs)
            if written:
                w = written[0]
                first = uargs[w] if isinstance(w, int) else ukwargs[w]
            else:
                first = out[0] if isinstance(out, (tuple, list)) else out
            return out, first, out_dt

        def __torch_dispatch__(self, func, types, args=(), kwargs=None):
            kwargs = kwargs or {}
            name = func.overloadpacket.__name__
            self.last_op = str(func)
            has_low = any(isinstance(t, torch.Tensor) and t.dtype in LOWP for t in tree_flatten((args, kwargs))[0])
            # views (as_strided, _reshape_alias, ...) depend on the input's strides/offset: no f32 recompute
            is_view = any(r.alias_info is not None and not r.alias_info.is_write for r in func._schema.returns)
            if not has_low or is_view:
                out = func(*args, **kwargs)
                self._count(name, out)
                return out
            written = self._written(func, args, kwargs)
            ref_out, ref_first, out_dt = self._f32_compute(func, args, kwargs, written)
            if isinstance(kwargs.get("dtype"), torch.dtype):
                out_dt = kwargs["dtype"]
            try:
                out, err = func(*args, **kwargs), None
            except Exception as e:   # no CPU kernel for this dtype (or a dtype mix it refuses)
                out, err = None, e
            if err is not None:
                self.census[name]["cpu_kernel_missing"] += 1
                if not self.f32_compute:
                    raise err
            else:
                nat_first = (args[written[0]] if isinstance(written[0], int) else kwargs[written[0]]) if written \
                    else (out[0] if isinstance(out, (tuple, list)) else out)
                if not written and isinstance(nat_first, torch.Tensor) and nat_first.is_floating_point() \
                        and nat_first.dtype != out_dt:
                    self.census[name]["cpu_kernel_other_dtype"] += 1
                    self.suspects.append(f"{func}: returns {nat_first.dtype}, expected {out_dt}")
                    out_dt = nat_first.dtype
                bad = self._mismatch(nat_first, ref_first)
                if bad is not None:
                    self.suspects.append(f"{func}: {bad}")
                    self.census[name]["cpu_kernel_mismatch"] += 1
                if not self.f32_compute:
                    self._count(name, out)
                    return out
            # the float32 computation, rounded to the op's output dtype
            self.census[name]["f32_compute"] += 1
            if written:   # in-place / out=: write the result into the (first) written argument
                res = args[written[0]] if isinstance(written[0], int) else kwargs[written[0]]
                res.copy_(ref_first)
                self._count(name, res)
                return res
            rd = lambda t: t.to(out_dt) if isinstance(t, torch.Tensor) and t.is_floating_point() and t.dtype != out_dt else t
            if isinstance(ref_out, (tuple, list)):
                res = type(ref_out)(rd(t) if i == 0 else t for i, t in enumerate(ref_out))
            else:
                res = rd(ref_out)
            self._count(name, res)
            return res

        def _mismatch(self, nat, ref):
            if not (isinstance(nat, torch.Tensor) and isinstance(ref, torch.Tensor)):
                return None
            if not (nat.is_floating_point() and ref.is_floating_point()):
                return None
            if tuple(nat.shape) != tuple(ref.shape):
                return f"shape {tuple(nat.shape)} != float32 compute {tuple(ref.shape)}"
            if nat.numel() == 0:
                return None
            n, r = nat.double(), ref.to(nat.dtype).double()
            fin = torch.isfinite(r)
            if not torch.equal(fin, torch.isfinite(n)):
                return "non-finite values differ"
            if not fin.any():
                return None
            scale = float(r[fin].abs().max())
            d = float((n[fin] - r[fin]).abs().max())
            tol = self.KERNEL_TOL_ULPS * EPS.get(nat.dtype, 2.0 ** -23) * max(scale, 1e-30)
            return None if d <= tol else f"max diff {d:.3g} > {tol:.3g} (max |ref| {scale:.3g}, {nat.dtype})"

        def _count(self, name, out):
            o0 = out[0] if isinstance(out, (tuple, list)) and out else out
            key = str(o0.dtype).replace("torch.", "") if isinstance(o0, torch.Tensor) else type(o0).__name__
            self.census[name][key] += 1

    class CudaAutocastPolicy(TorchFunctionMode):
        """CUDA autocast's casts, by function name (CUDA_LOWER / CUDA_FP32 / CUDA_PROMOTE), with
        `lowp` as the lower precision dtype; in-place variants are left alone, as autocast does."""

        def __init__(self, lowp):
            super().__init__()
            self.lowp = lowp
            self.casts = defaultdict(int)

        def __torch_function__(self, func, types, args=(), kwargs=None):
            kwargs = kwargs or {}
            name = getattr(func, "__name__", "")
            dt = None
            if name in CUDA_LOWER:
                dt = self.lowp
            elif name in CUDA_FP32:
                dt = torch.float32
            elif name in CUDA_PROMOTE:
                fl = [t for t in tree_flatten((args, kwargs))[0] if is_lowp_candidate(t)]
                if fl:
                    dt = torch.float32 if any(t.dtype == torch.float32 for t in fl) else fl[0].dtype
            if dt is not None:
                f = lambda t: t.to(dt) if is_lowp_candidate(t) and t.dtype != dt else t
                args, kwargs = tree_map(f, args), tree_map(f, kwargs)
                self.casts[f"{name}->{str(dt).replace('torch.', '')}"] += 1
            return func(*args, **kwargs)

    return LowpMode, CudaAutocastPolicy


def err_stats(got, ref):
    g = np.asarray(got, dtype=np.float64)
    r = np.asarray(ref, dtype=np.float64)
    assert g.shape == r.shape, (g.shape, r.shape)
    d = np.abs(g - r)
    res = {"max_abs": float(np.nanmax(d)) if np.isfinite(d).any() else float("nan"),
           "mean_abs": float(np.nanmean(d)) if np.isfinite(d).any() else float("nan"),
           "p99_abs": float(np.nanpercentile(d, 99)) if np.isfinite(d).any() else float("nan"),
           "ref_max_abs": float(np.abs(r).max())}
    nonfinite = int((~np.isfinite(g)).sum())
    if nonfinite:
        res["nonfinite"] = nonfinite
    return res


def main():
    args = parse_args()
    modes = [m for m in args.modes.split(",") if m]
    for m in modes:
        if m not in ALL_MODES:
            raise SystemExit(f"unknown mode {m!r}; known: {ALL_MODES}")
    official_root = os.path.abspath(args.official_root)
    fixture = os.path.abspath(args.fixture)
    sys.path.insert(0, os.path.abspath(args.reference_dir))
    import gen_fixtures as gf   # the fixture generator itself (imports, arch registration, model build)

    gf.setup_imports(official_root)
    import torch
    import cv2
    torch.set_num_threads(args.threads)
    torch.use_deterministic_algorithms(True)
    LowpMode, CudaAutocastPolicy = make_mode_class()

    with open(os.path.join(fixture, "arch.json")) as f:
        arch = json.load(f)
    set_name = args.set or arch["set"]
    if arch.get("set") not in (None, set_name):
        raise SystemExit(f"--set {set_name} but {fixture}/arch.json says {arch['set']!r}")
    if set_name not in gf.SETS:
        raise SystemExit(f"set {set_name!r} not in gen_fixtures.SETS ({sorted(gf.SETS)})")
    spec = gf.SETS[set_name]
    if "official_config" not in spec:
        gf.register_arch(spec)
    cfg = gf.load_cfg(os.path.join(fixture, "config.yaml"))
    model = gf.build_model(cfg, spec["seed"])
    ck = torch.load(os.path.join(fixture, "model.pth"), map_location="cpu")
    model.load_state_dict(ck["model"], strict=True)
    model.eval()
    gf.attach_hooks(model)   # gen_fixtures' recorders (intermediates; no effect on the numbers)
    digest = gf.state_dict_digest(model.state_dict())
    want = arch.get("state_dict_sha256(keys+shapes+dtypes+raw bytes)")
    if want is not None and digest != want:
        raise SystemExit(f"state_dict digest {digest} != arch.json {want}: not the fixture's weights")
    with open(os.path.join(fixture, "checks.json")) as f:
        checks = json.load(f)

    # models per precision (built lazily, each a copy of the fixture's float32 model)
    from peft import PeftModel   # the shim the official code imports
    cache = {}

    def get_model(kind):
        if kind not in cache:
            if kind == "f32":
                cache[kind] = model
            elif kind == "f64":
                cache[kind] = copy.deepcopy(model).double().eval()
            elif kind == "f16w":   # float32 model with weights rounded to half
                m = copy.deepcopy(model)
                with torch.no_grad():
                    for t in list(m.parameters()) + list(m.buffers()):
                        if t.is_floating_point():
                            t.copy_(t.half().float())
                cache[kind] = m.eval()
            elif kind == "f16":
                cache[kind] = copy.deepcopy(model).half().eval()
            elif kind == "merged":
                m = copy.deepcopy(model)
                for _, mod in m.named_modules():
                    if isinstance(mod, PeftModel):   # as demo/demo.py
                        mod.merge_and_unload()
                cache[kind] = m.eval()
        return cache[kind]

    def forward(m, sample, modes_=(), autocast_dtype=None):
        """the official forward (gen_fixtures.run_forward) inside the given context managers"""
        with contextlib.ExitStack() as st:
            if autocast_dtype is not None:
                with warnings.catch_warnings(record=True) as w:
                    warnings.simplefilter("always")
                    try:
                        st.enter_context(torch.autocast("cpu", dtype=autocast_dtype))
                    except Exception as e:
                        raise _Unsupported(f"torch.autocast('cpu', dtype={autocast_dtype}) in torch "
                                           f"{torch.__version__}: {first_line(e)}")
                if not (torch.is_autocast_cpu_enabled() and torch.get_autocast_cpu_dtype() == autocast_dtype):
                    msg = "; ".join(str(x.message) for x in w) or "autocast did not enable"
                    raise _Unsupported(f"torch.autocast('cpu', dtype={autocast_dtype}) is not active in torch "
                                       f"{torch.__version__}: {msg}")
            for c in modes_:
                st.enter_context(c)
            return gf.run_forward(m, sample, capture=True)   # (outputs, intermediates)

    def info(dm, fm=None):
        d = {"aten_ops": {k: dict(v) for k, v in sorted(dm.census.items())},
             "kernel_mismatches": sorted(set(dm.suspects))}
        if fm is not None:
            d["function_casts"] = dict(sorted(fm.casts.items()))
        return d

    def run_mode(mode, left, right):
        """returns (outputs dict, info dict or None) or raises _Unsupported / _Failed"""
        s32 = gf.to_sample(left, right, torch.float32)
        if mode == "f32":
            return forward(get_model("f32"), s32), None
        if mode == "f16_weights_only":
            return forward(get_model("f16w"), s32), None
        if mode == "f64":
            return forward(get_model("f64"), gf.to_sample(left, right, torch.float64)), None
        if mode in ("bf16_autocast", "f16_autocast"):
            dt = torch.bfloat16 if mode.startswith("bf16") else torch.float16
            dm = LowpMode(f32_compute=False)
            try:
                return forward(get_model("f32"), s32, (dm,), dt), info(dm)
            except _Unsupported:
                raise
            except Exception as e:
                raise _Failed(f"{first_line(e)} (last aten op: {dm.last_op})")
        if mode in ("bf16_autocast_cuda_policy", "bf16_autocast_cuda_policy_lora_merged", "f16_autocast_cuda_policy"):
            dt = torch.float16 if mode.startswith("f16") else torch.bfloat16
            fm, dm = CudaAutocastPolicy(dt), LowpMode(f32_compute=True)
            m = get_model("merged" if mode.endswith("lora_merged") else "f32")
            return forward(m, s32, (fm, dm)), info(dm, fm)
        s16 = gf.to_sample(left, right, torch.float16)
        if mode == "f16":
            dm = LowpMode(f32_compute=False)
            try:
                return forward(get_model("f16"), s16, (dm,)), info(dm)
            except Exception as e:
                raise _Unsupported(f"CPU Half kernel missing in torch {torch.__version__}: {first_line(e)} "
                                   f"(last aten op: {dm.last_op})")
        if mode == "f16_half_emulated":
            dm = LowpMode(f32_compute=True)
            return forward(get_model("f16"), s16, (dm,)), info(dm)
        raise AssertionError(mode)

    inputs = sorted(d for d in os.listdir(fixture) if d.startswith("in_") and os.path.isdir(os.path.join(fixture, d)))
    out = {"set": set_name, "generated_by": "bench/official_lowp.py", "torch": torch.__version__,
           "fixture": os.path.relpath(fixture) if fixture.startswith(os.getcwd() + os.sep) else fixture,
           "state_dict_sha256": digest, "threads": args.threads,
           "metrics": "per output, vs <input>/<name>_f64.npy: max_abs, mean_abs, p99_abs = max/mean/99th "
                      "percentile of |x - x_f64|; ref_max_abs = max |x_f64|; intermediates_max_abs: max |x - x_f64| "
                      "of the intermediates the fixture stores (their max |x_f64|: top-level intermediates_ref_max_abs)",
           "modes": {m: MODE_DOC[m] for m in modes}, "cases": {}, "intermediates_ref_max_abs": {}, "op_dtypes": {}}
    for inp in inputs:
        case_dir = os.path.join(fixture, inp)
        left = cv2.cvtColor(cv2.imread(os.path.join(case_dir, "left.png"), cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
        right = cv2.cvtColor(cv2.imread(os.path.join(case_dir, "right.png"), cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
        case, ref_max = {}, {}
        for mode in modes:
            try:
                (res, inter), minfo = run_mode(mode, left, right)
            except _Unsupported as e:
                case[mode] = "unsupported: " + str(e)
                continue
            except _Failed as e:
                case[mode] = "failed: " + str(e)
                continue
            entry = {}
            for name, t in res.items():
                p64 = os.path.join(case_dir, f"{name}_f64.npy")
                if not os.path.exists(p64):
                    continue
                entry[name] = err_stats(t.double().numpy(), np.load(p64))
                if mode == "f32":
                    ref32 = np.load(os.path.join(case_dir, f"{name}_f32.npy"))
                    entry[name]["bitwise_equal_fixture_f32"] = bool(np.array_equal(t.numpy(), ref32))
                    cj = checks.get("cases", {}).get(inp, {}).get("f32_vs_f64_max_abs", {}).get(name)
                    if cj is not None:
                        entry[name]["checks_json_f32_vs_f64_max_abs"] = cj
            entry["output_dtype"] = str(res["disp_pred"].dtype).replace("torch.", "")
            # the intermediates the fixture stores (gen_fixtures' recorder): max |x - x_f64|
            im = {}
            for name, t in inter.items():
                p64 = os.path.join(case_dir, f"{name}_f64.npy")
                if os.path.exists(p64):
                    r = np.load(p64)
                    im[name] = float(np.abs(t.double().numpy() - r).max())
                    ref_max.setdefault(name, float(np.abs(r).max()))
            entry["intermediates_max_abs"] = im
            case[mode] = entry
            if minfo is not None and mode not in out["op_dtypes"]:
                out["op_dtypes"][mode] = minfo
        out["cases"][inp] = case
        out["intermediates_ref_max_abs"][inp] = ref_max
    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    with open(args.out, "w") as f:
        json.dump(out, f, indent=1)
        f.write("\n")
    print_table(out, modes)
    print("wrote", args.out)


class _Unsupported(Exception):
    pass


class _Failed(Exception):
    pass


MODE_DOC = {
    "f64": "model.double() and float64 inputs (sanity check: reproduction of the fixture's _f64 files)",
    "f32": "float32 model and inputs (sanity check against the fixture's _f32 files and checks.json)",
    "bf16_autocast": "torch.autocast('cpu', dtype=torch.bfloat16) of this torch build",
    "bf16_autocast_cuda_policy": "CUDA autocast bf16 cast lists (what demo/demo.py runs on the GPU) applied per op "
                                 "on the CPU; every op with bf16 inputs computed in float32 and rounded once to bf16",
    "bf16_autocast_cuda_policy_lora_merged": "as bf16_autocast_cuda_policy after merge_and_unload() of the "
                                             "encoder LoRA (as demo/demo.py)",
    "f16": "model.half() and inputs.half() with this torch build's CPU kernels",
    "f16_autocast": "torch.autocast('cpu', dtype=torch.float16) of this torch build",
    "f16_half_emulated": "model.half() and inputs.half(); every op computed in float32 from the half values and "
                         "rounded once to half (half storage, float arithmetic)",
    "f16_autocast_cuda_policy": "CUDA autocast cast lists with dtype float16, applied per op as in "
                                "bf16_autocast_cuda_policy",
    "f16_weights_only": "float32 model and activations, parameters rounded to half",
}


def print_table(out, modes):
    for inp, case in out["cases"].items():
        names = []
        for m in modes:
            if isinstance(case.get(m), dict):
                names = sorted(k for k in case[m] if k == "disp_pred" or k.startswith("delta_disp_preds_"))
                break
        ref = next((case[m]["disp_pred"]["ref_max_abs"] for m in modes if isinstance(case.get(m), dict)), float("nan"))
        print(f"\n{out['set']} {inp}  (max |disp_pred_f64| = {ref:.3f}; cells: max_abs / mean_abs vs f64, px)")
        w = max(len(m) for m in modes)
        print(" " * (w + 2) + "".join(f"{n:>22}" for n in names))
        for m in modes:
            v = case.get(m)
            if not isinstance(v, dict):
                print(f"  {m:<{w}}  {v if len(str(v)) <= 120 else str(v)[:117] + '...'}")
                continue
            print(f"  {m:<{w}}" + "".join(f"{v[n]['max_abs']:>11.3g} /{v[n]['mean_abs']:>9.2g}" for n in names))


if __name__ == "__main__":
    main()
