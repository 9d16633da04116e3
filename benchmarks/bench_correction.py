"""Speed of ``mutualmocap.DepthCorrector`` against its peers, in one process; JSON on stdout.

The frame: ``synth.room_scene()`` ray cast from a camera at (0, 1.6, 0) pitched 10° and rolled
20°, corrected to the level Base at the same place (the paper's experiment: the camera turns,
the Base stays level). For 320×240 and 640×480 (fx = fy = 525·W/640, principal point at the
image centre) it times:

- ours: ``DepthCorrector(fill="splat" | "mesh", fill_threshold_m=0.10, threads=1 | 2)``, each
  with ``out=`` a preallocated array (no allocation; the numbers the targets use) and without;
- ``cv2.warpFrame`` (splatting) and ``cv2.triangleRasterizeDepth`` (mesh; only the rasteriser
  call and the reset of its depth buffer are timed, the vertex and index arrays are built
  beforehand with the same 10 cm test), at cv2.setNumThreads(1) and (2);
- the one-thread numba kernels of ``numba_peers.py``.

Each method gets a warm-up of at least 10 calls; the timed frames (``time.perf_counter_ns``, one
call each, garbage collector off) are taken in several rounds that cycle through the methods, so
that slow drifts of a shared machine spread over all of them. Reported per resolution, method and
thread count: median, p10, p90 (ms) and fps (1000 / median); ``ratios`` are peer median / our
median for the same fill mode and thread count (> 1: we are faster). ``sanity`` compares every
output with ours and with the scene ray cast directly from the Base, so that we know the peers do
comparable work. Peers that cannot be imported are skipped with the reason.

Usage:
    python benchmarks/bench_correction.py [--quick] [--out FILE]
"""

from __future__ import annotations

import argparse
import gc
import json
import math
import os
import platform
import sys
import time
from pathlib import Path
from typing import Any, Callable

# numpy's OpenBLAS keeps worker threads that spin after the scene set-up's large products; on a
# two-core machine they take a core from the two-thread timings. Nothing timed here needs them.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402  (after the thread setting, which numpy reads on import)

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from machine import cpu_model  # noqa: E402  (benchmarks/machine.py)

RESOLUTIONS = ((320, 240), (640, 480))
THRESHOLD_M = 0.10
CAMERA_IN_WORLD = np.array([0.0, 1.6, 0.0])
PITCH_RAD = math.radians(10.0)
ROLL_RAD = math.radians(20.0)
Z_NEAR_M = 0.01
Z_FAR_M = 100.0


def log(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


# --------------------------------------------------------------------------------------------
# Imports that may fail: each gives a module or the reason it is missing.


def _import_ours() -> tuple[Any, str | None]:
    try:
        import mutualmocap

        mutualmocap.DepthCorrector  # noqa: B018
        return mutualmocap, None
    except Exception as error:  # noqa: BLE001 - any failure means "not available"
        return None, f"{type(error).__name__}: {error}"


def _import_scene() -> Any:
    try:
        from mutualmocap.synth import analytic

        return analytic
    except Exception:  # noqa: BLE001 - the package's core is not built: load the file alone
        import importlib.util

        path = HERE.parent / "src" / "mutualmocap" / "synth" / "analytic.py"
        spec = importlib.util.spec_from_file_location("_bench_analytic", path)
        module = importlib.util.module_from_spec(spec)
        sys.modules[spec.name] = module
        spec.loader.exec_module(module)
        return module


def _import_cv2() -> tuple[Any, str | None]:
    try:
        import cv2
    except Exception as error:  # noqa: BLE001
        return None, f"cv2 not importable: {type(error).__name__}: {error}"
    return cv2, None


def _import_numba_peers() -> tuple[Any, str | None]:
    try:
        import numba_peers
    except Exception as error:  # noqa: BLE001
        return None, f"numba peers not importable: {type(error).__name__}: {error}"
    return numba_peers, None


# --------------------------------------------------------------------------------------------
# Timing


def summarise(samples_ns: list[int]) -> dict[str, float]:
    ms = np.asarray(samples_ns, dtype=np.float64) / 1e6
    median = float(np.median(ms))
    return {
        "median_ms": round(median, 4),
        "p10_ms": round(float(np.percentile(ms, 10)), 4),
        "p90_ms": round(float(np.percentile(ms, 90)), 4),
        "fps": round(1000.0 / median, 1) if median > 0 else None,
        "frames": int(ms.size),
    }


class Method:
    """One timed thing: ``call`` renders a frame; ``before`` sets global state (thread count)."""

    def __init__(self, key: tuple[str, str], call: Callable[[], Any],
                 before: Callable[[], None] | None = None) -> None:
        self.key = key
        self.call = call
        self.before = before or (lambda: None)
        self.samples: list[int] = []


SETTLE_S = 0.05  # idle time between methods (thread pools of other methods go to sleep)


def run_methods(methods: list[Method], warmup: int, frames: int, rounds: int) -> None:
    """Warm every method up, then take ``frames`` samples each over ``rounds`` cycles."""
    for method in methods:
        method.before()
        for _ in range(warmup):
            method.call()
    per_round = [frames // rounds + (1 if r < frames % rounds else 0) for r in range(rounds)]
    gc_was_enabled = gc.isenabled()
    try:
        for count in per_round:
            for method in methods:
                method.before()
                # After switching: let the previous method's worker threads (OpenCV's pool,
                # ours) finish spinning and sleep, so they do not take a core from this one,
                # then a few untimed calls to warm caches and this method's own threads.
                time.sleep(SETTLE_S)
                for _ in range(3):
                    method.call()
                gc.disable()
                for _ in range(count):
                    start = time.perf_counter_ns()
                    method.call()
                    method.samples.append(time.perf_counter_ns() - start)
                if gc_was_enabled:
                    gc.enable()
    finally:
        if gc_was_enabled:
            gc.enable()


# --------------------------------------------------------------------------------------------
# Inputs for the peers


def quad_triangles(depth_m: np.ndarray, threshold_m: float) -> np.ndarray:
    """(M, 3) int32 vertex indices (row-major pixel index) of the triangles that pass the test.

    Per 2×2 quad a (u, v), b (u+1, v), c (u, v+1), d (u+1, v+1): T1 = (a, b, d), T2 = (a, d, c),
    each drawn when its corners have depth, its edges differ by ≤ threshold, and, when all four
    corners have depth, |z_a − z_d| ≤ th and |z_b − z_c| ≤ th (docs/correction.md).
    """
    height, width = depth_m.shape
    z = depth_m
    za, zb, zc, zd = z[:-1, :-1], z[:-1, 1:], z[1:, :-1], z[1:, 1:]
    has_a, has_b, has_c, has_d = za > 0, zb > 0, zc > 0, zd > 0

    def near(p: np.ndarray, q: np.ndarray) -> np.ndarray:
        return np.abs(p - q) <= threshold_m

    paper = ~(has_a & has_b & has_c & has_d) | (near(za, zd) & near(zb, zc))
    t1 = has_a & has_b & has_d & near(za, zb) & near(zb, zd) & near(za, zd) & paper
    t2 = has_a & has_d & has_c & near(za, zd) & near(zd, zc) & near(za, zc) & paper
    index = np.arange(height * width, dtype=np.int32).reshape(height, width)
    ia, ib, ic, id_ = index[:-1, :-1], index[:-1, 1:], index[1:, :-1], index[1:, 1:]
    first = np.stack([ia[t1], ib[t1], id_[t1]], axis=-1)
    second = np.stack([ia[t2], id_[t2], ic[t2]], axis=-1)
    return np.ascontiguousarray(np.concatenate([first, second]), dtype=np.int32)


def unproject(depth_m: np.ndarray, fx: float, fy: float, cx: float, cy: float) -> np.ndarray:
    """(H·W, 3) float32 camera-frame points of every pixel (zero where there is no depth)."""
    height, width = depth_m.shape
    u, v = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
    z = depth_m.astype(np.float64)
    points = np.stack([(u - cx) / fx * z, (v - cy) / fy * z, z], axis=-1)
    return np.ascontiguousarray(points.reshape(-1, 3), dtype=np.float32)


# --------------------------------------------------------------------------------------------
# Sanity


def compare(depth_m: np.ndarray, reference_m: np.ndarray, tolerance_m: float = 1e-3) -> dict:
    """How ``depth_m`` agrees with ``reference_m`` (both float32 metres, 0 = none)."""
    valid = depth_m > 0
    ref_valid = reference_m > 0
    both = valid & ref_valid
    diff = np.abs(depth_m[both].astype(np.float64) - reference_m[both])
    return {
        "both_valid_fraction": round(float(both.mean()), 4),
        "only_this_fraction": round(float((valid & ~ref_valid).mean()), 4),
        "only_reference_fraction": round(float((ref_valid & ~valid).mean()), 4),
        "agree_1mm_fraction_of_both": round(float((diff <= tolerance_m).mean()), 4)
        if diff.size else None,
        "median_abs_diff_m": round(float(np.median(diff)), 6) if diff.size else None,
        "mean_abs_diff_m": round(float(diff.mean()), 6) if diff.size else None,
    }


# --------------------------------------------------------------------------------------------


def machine_info(cv2: Any, mm: Any) -> dict[str, Any]:
    try:
        usable = len(os.sched_getaffinity(0))
    except AttributeError:
        usable = os.cpu_count()
    versions: dict[str, str | None] = {"python": platform.python_version(),
                                       "numpy": np.__version__}
    versions["cv2"] = getattr(cv2, "__version__", None) if cv2 is not None else None
    try:
        import numba

        versions["numba"] = numba.__version__
    except Exception:  # noqa: BLE001
        versions["numba"] = None
    versions["mutualmocap"] = getattr(mm, "__version__", None) if mm is not None else None
    try:
        load = [round(x, 2) for x in os.getloadavg()]
    except OSError:
        load = None
    return {
        "cpu_model": cpu_model(),
        "load_average_1_5_15_min_at_start": load,
        "logical_cores": os.cpu_count(),
        "usable_cores": usable,
        "platform": platform.platform(),
        "versions": versions,
    }


def parallel_efficiency(peers: Any) -> dict[str, Any]:
    """How much a second thread gains on this machine: 2·t(one job) / t(two jobs at once).

    2.0 is two real cores, 1.0 is no gain (e.g. two vCPUs sharing one core or a 1-CPU quota).
    Uses a GIL-free numba loop; the 2-thread targets mean little where this is near 1.
    """
    spin = getattr(peers, "spin", None) if peers is not None else None
    if spin is None:
        return {"efficiency": None, "reason": "numba peers not importable"}
    import threading

    iterations = 20_000_000
    spin(10)
    best_one = best_two = math.inf
    for _ in range(3):
        start = time.perf_counter()
        spin(iterations)
        best_one = min(best_one, time.perf_counter() - start)
        workers = [threading.Thread(target=spin, args=(iterations,)) for _ in range(2)]
        start = time.perf_counter()
        for worker in workers:
            worker.start()
        for worker in workers:
            worker.join()
        best_two = min(best_two, time.perf_counter() - start)
    return {"efficiency": round(2.0 * best_one / best_two, 2),
            "one_job_s": round(best_one, 4), "two_jobs_s": round(best_two, 4),
            "meaning": "2.0 = two independent cores, 1.0 = a second thread gains nothing"}


def bench_resolution(width: int, height: int, *, mm: Any, cv2: Any, peers: Any,
                     scene_module: Any, skipped: dict[str, str], warmup: int, frames: int,
                     rounds: int) -> dict[str, Any]:
    fx = fy = 525.0 * width / 640.0
    cx, cy = (width - 1) / 2.0, (height - 1) / 2.0
    if mm is not None:
        intrinsics = mm.Intrinsics(fx=fx, fy=fy, cx=cx, cy=cy, width=width, height=height)
    else:
        from types import SimpleNamespace

        intrinsics = SimpleNamespace(fx=fx, fy=fy, cx=cx, cy=cy, width=width, height=height)
    analytic = scene_module
    world_from_camera = analytic.level_camera(CAMERA_IN_WORLD, pitch_rad=PITCH_RAD,
                                              roll_rad=ROLL_RAD)
    world_from_base = analytic.level_camera(CAMERA_IN_WORLD)
    base_from_camera = np.linalg.inv(world_from_base) @ world_from_camera
    scene = analytic.room_scene()
    depth_m, _ = analytic.render(scene, intrinsics, world_from_camera)
    direct_m, _ = analytic.render(scene, intrinsics, world_from_base)
    k_vec = np.array([fx, fy, cx, cy])

    methods: list[Method] = []
    outputs: dict[str, np.ndarray] = {}  # one-thread results, for the sanity checks
    variants: dict[str, list[np.ndarray]] = {}  # ours: every thread count, out= and not
    triangle_count: int | None = None
    mesh_paths: dict[str, str] = {}  # which mesh rule ours_mesh took, per thread count
    compiler_loops: dict[str, np.ndarray] = {}  # ours without the AVX2 kernels, per fill
    # ---- ours
    if mm is not None:
        for fill in ("splat", "mesh"):
            for threads in (1, 2):
                corrector = mm.DepthCorrector(intrinsics, fill=fill,
                                              fill_threshold_m=THRESHOLD_M, threads=threads)
                out = np.empty((height, width), np.float32)

                def call_out(c=corrector, o=out) -> Any:
                    return c.correct(depth_m, world_from_camera, world_from_base, out=o)

                def call_alloc(c=corrector) -> Any:
                    return c.correct(depth_m, world_from_camera, world_from_base)

                methods.append(Method((f"ours_{fill}", str(threads)), call_out))
                methods.append(Method((f"ours_{fill}_alloc", str(threads)), call_alloc))
                core = getattr(corrector, "_core", None)
                if threads == 1 and hasattr(core, "correct_f32"):
                    # The compiled kernel alone (private API): what the Python wrapper costs.
                    camera_from_base = np.ascontiguousarray(
                        np.linalg.inv(world_from_camera) @ world_from_base)

                    def call_core(c=core, o=out, m=camera_from_base) -> Any:
                        return c.correct_f32(depth_m, None, m, o, None)

                    methods.append(Method((f"ours_{fill}_core_only", str(threads)), call_core))
                def variant(switch_off: Callable[[Any], None], f=fill, t=threads) -> Callable:
                    """A corrector of its own with one of its paths switched off, on this frame."""
                    other = mm.DepthCorrector(intrinsics, fill=f, fill_threshold_m=THRESHOLD_M,
                                              threads=t)
                    switch_off(other._core)
                    other_out = np.empty((height, width), np.float32)

                    def call(c=other, o=other_out) -> Any:
                        return c.correct(depth_m, world_from_camera, world_from_base, out=o)

                    return call

                if fill == "mesh" and hasattr(core, "set_rotation_path"):
                    # The general rule on the same frame (what a Base away from the camera,
                    # with parallax, costs): the rotation path off.
                    methods.append(Method(("ours_mesh_general_rule", str(threads)),
                                          variant(lambda c: c.set_rotation_path(False))))
                if (threads == 1 and hasattr(core, "set_avx2_kernels")
                        and core.avx2_kernels_available()):
                    # What the hand-written AVX2 kernels (an AVX2 CPU without AVX-512) give
                    # over the compiler's loops: the kernels off.
                    call_plain = variant(lambda c: c.set_avx2_kernels(False))
                    methods.append(Method((f"ours_{fill}_compiler_loops", str(threads)),
                                          call_plain))
                    compiler_loops.setdefault(fill, call_plain().depth_m.copy())
                variants.setdefault(fill, []).append(call_alloc().depth_m.copy())
                if fill == "mesh" and hasattr(core, "used_rotation_path"):
                    mesh_paths[str(threads)] = (
                        "rotation" if core.used_rotation_path else "general")
                call_out()
                variants[fill].append(out.copy())
        outputs["ours_splat"] = variants["splat"][0]
        outputs["ours_mesh"] = variants["mesh"][0]
    # ---- OpenCV 5
    if cv2 is not None:
        camera_matrix = np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
        rt = np.ascontiguousarray(base_from_camera)
        if hasattr(cv2, "warpFrame"):
            warped = np.empty((height, width), np.float32)

            def call_warp() -> Any:
                return cv2.warpFrame(depth_m, None, None, rt, camera_matrix, warped)

            for threads in (1, 2):
                methods.append(Method(("cv2_warpFrame", str(threads)), call_warp,
                                      lambda t=threads: cv2.setNumThreads(t)))
            cv2.setNumThreads(1)
            result = np.asarray(call_warp()[0])
            outputs["cv2_warpFrame"] = np.nan_to_num(result, nan=0.0, posinf=0.0).astype(
                np.float32)
        else:
            skipped["cv2_warpFrame"] = f"cv2 {cv2.__version__} has no warpFrame (OpenCV 5 API)"
        centred = fx == fy and cx == (width - 1) / 2.0 and cy == (height - 1) / 2.0
        if not centred:
            skipped["cv2_triangleRasterizeDepth"] = (
                "its camera takes only fovY: needs fx == fy and the principal point at the centre")
        elif hasattr(cv2, "triangleRasterizeDepth") and hasattr(cv2, "TriangleRasterizeSettings"):
            # OpenCV's rasteriser: OpenGL-like camera (x right, y up, looking along −z, image
            # flipped vertically after rendering), projection from fovY with the principal point
            # at the image centre, pixel centres at half-integers of its screen, which is our
            # pixel (u, v) with cx = (W − 1)/2, cy = (H − 1)/2. So world2cam = diag(1, −1, −1, 1)
            # @ base_from_camera with the vertices in the camera frame, fovY = 2·atan(H/2 / fy),
            # and it needs fx == fy. Culling is off (the triangles come in either winding).
            vertices = unproject(depth_m, fx, fy, cx, cy)
            indices = quad_triangles(depth_m, THRESHOLD_M)
            gl_from_cv = np.diag([1.0, -1.0, -1.0, 1.0])
            world2cam = np.ascontiguousarray(gl_from_cv @ base_from_camera)
            fov_y = 2.0 * math.atan(height / 2.0 / fy)
            settings = cv2.TriangleRasterizeSettings()
            settings.setCullingMode(cv2.RASTERIZE_CULLING_NONE)
            settings.setShadingType(cv2.RASTERIZE_SHADING_FLAT)
            settings.setGlCompatibleMode(cv2.RASTERIZE_COMPAT_DISABLED)
            zbuf = np.empty((height, width), np.float32)

            def call_raster() -> Any:
                zbuf.fill(Z_FAR_M)
                return cv2.triangleRasterizeDepth(vertices, indices, zbuf, world2cam, fov_y,
                                                  Z_NEAR_M, Z_FAR_M, settings)

            for threads in (1, 2):
                methods.append(Method(("cv2_triangleRasterizeDepth", str(threads)), call_raster,
                                      lambda t=threads: cv2.setNumThreads(t)))
            cv2.setNumThreads(1)
            result = np.asarray(call_raster())
            outputs["cv2_triangleRasterizeDepth"] = np.where(result < Z_FAR_M, result,
                                                               0.0).astype(np.float32)
            triangle_count = int(indices.shape[0])
        else:
            skipped["cv2_triangleRasterizeDepth"] = (
                f"cv2 {cv2.__version__} has no triangleRasterizeDepth (OpenCV 5 API)")
    # ---- numba
    if peers is not None:
        splat_out = np.empty((height, width), np.float32)
        mesh_out = np.empty((height, width), np.float32)
        scratch = peers.mesh_scratch((height, width))

        def call_numba_splat() -> None:
            peers.splat(depth_m, k_vec, k_vec, base_from_camera, splat_out)

        def call_numba_mesh() -> None:
            peers.mesh(depth_m, k_vec, k_vec, base_from_camera, THRESHOLD_M, mesh_out, *scratch)

        log(f"  compiling numba kernels ({width}x{height}) ...")
        call_numba_splat()
        call_numba_mesh()
        methods.append(Method(("numba_splat", "1"), call_numba_splat))
        methods.append(Method(("numba_mesh", "1"), call_numba_mesh))
        outputs["numba_splat"] = splat_out.copy()
        outputs["numba_mesh"] = mesh_out.copy()

    log(f"  timing {len(methods)} methods: warm-up {warmup}, {frames} frames in {rounds} rounds")
    run_methods(methods, warmup, frames, rounds)
    if cv2 is not None:
        cv2.setNumThreads(-1)  # back to OpenCV's default

    timings: dict[str, dict[str, Any]] = {}
    for method in methods:
        name, threads = method.key
        timings.setdefault(name, {})[threads] = summarise(method.samples)

    ratios: dict[str, dict[str, float]] = {}
    peer_fill = {"cv2_warpFrame": "splat", "numba_splat": "splat",
                 "cv2_triangleRasterizeDepth": "mesh", "numba_mesh": "mesh"}
    for peer, fill in peer_fill.items():
        ours = timings.get(f"ours_{fill}")
        if peer not in timings or ours is None:
            continue
        ratios[peer] = {}
        for threads, stats in timings[peer].items():
            if threads in ours:
                ratios[peer][threads] = round(stats["median_ms"] / ours[threads]["median_ms"], 2)

    sanity: dict[str, Any] = {
        "input_valid_fraction": round(float((depth_m > 0).mean()), 4),
        "direct_render_valid_fraction": round(float((direct_m > 0).mean()), 4),
        "note": ("direct_render is the scene ray cast from the Base itself: the ideal corrected "
                 "frame, holes behind occluders aside."),
        "methods": {},
    }
    if triangle_count is not None:
        sanity["triangles_passing_threshold"] = triangle_count
    for name, image in outputs.items():
        entry: dict[str, Any] = {
            "valid_fraction": round(float((image > 0).mean()), 4),
            "vs_direct_render": compare(image, direct_m),
        }
        fill = "mesh" if "mesh" in name or "triangle" in name else "splat"
        ours_key = f"ours_{fill}"
        if ours_key in outputs and name != ours_key:
            entry["vs_ours"] = compare(image, outputs[ours_key])
        sanity["methods"][name] = entry
    for fill, images in variants.items():
        sanity[f"ours_{fill}_bit_identical_across_threads_and_out"] = bool(
            all(np.array_equal(images[0], image) for image in images))
    for fill, image in compiler_loops.items():
        sanity[f"ours_{fill}_bit_identical_with_compiler_loops"] = bool(
            np.array_equal(variants[fill][0], image))
    if mesh_paths:
        sanity["ours_mesh_rule_by_threads"] = mesh_paths

    return {
        "intrinsics": {"fx": fx, "fy": fy, "cx": cx, "cy": cy, "width": width,
                       "height": height},
        "timings": timings,
        "ratios": ratios,
        "sanity": sanity,
    }


def targets(results: dict[str, Any], machine_efficiency: float | None) -> dict[str, Any]:
    def median(res: str, method: str, threads: str) -> float | None:
        try:
            return results[res]["timings"][method][threads]["median_ms"]
        except KeyError:
            return None

    def check(target: float, measured: float | None, at_most: bool, unit: str) -> dict[str, Any]:
        if measured is None:
            return {"target": target, "measured": None, "met": None, "unit": unit}
        met = measured <= target if at_most else measured >= target
        return {"target": target, "measured": round(measured, 4), "met": bool(met),
                "unit": unit}

    mesh_1 = median("640x480", "ours_mesh", "1")
    mesh_2 = median("640x480", "ours_mesh", "2")
    speedup = mesh_1 / mesh_2 if mesh_1 and mesh_2 else None
    return {
        "note": "ours with out= (no allocation), median per frame",
        "mesh_640x480_1_thread_ms": check(2.0, mesh_1, True, "ms, at most"),
        "mesh_320x240_1_thread_ms": check(0.5, median("320x240", "ours_mesh", "1"), True,
                                          "ms, at most"),
        "splat_640x480_1_thread_ms": check(1.0, median("640x480", "ours_splat", "1"), True,
                                           "ms, at most"),
        "mesh_640x480_2_thread_speedup": {
            **check(1.6, speedup, False, "x, at least"),
            "machine_two_thread_efficiency": machine_efficiency,
        },
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true",
                        help="fewer frames (warm-up 10, 20 frames): a smoke test, not a result")
    parser.add_argument("--out", type=Path, help="also write the JSON to this file")
    parser.add_argument("--frames", type=int, default=None,
                        help="timed frames per method (default 100; 20 with --quick)")
    args = parser.parse_args(argv)
    frames = args.frames or (20 if args.quick else 100)
    warmup = 10 if args.quick else 20
    rounds = 2 if args.quick else 5
    if frames < 1:
        parser.error("--frames: expected at least 1")

    mm, ours_missing = _import_ours()
    cv2, cv2_missing = _import_cv2()
    peers, numba_missing = _import_numba_peers()
    scene_module = _import_scene()
    skipped: dict[str, str] = {}
    if ours_missing:
        skipped["ours"] = f"mutualmocap.DepthCorrector not importable: {ours_missing}"
    if cv2_missing:
        skipped["cv2_warpFrame"] = skipped["cv2_triangleRasterizeDepth"] = cv2_missing
    if numba_missing:
        skipped["numba_splat"] = skipped["numba_mesh"] = numba_missing

    report: dict[str, Any] = {
        "benchmark": "depth correction (paper §3.2): splat and mesh hole filling",
        "scene": {
            "scene": "synth.room_scene(person_distance_m=2.5, seed=0)",
            "camera_in_world_m": CAMERA_IN_WORLD.tolist(),
            "camera_pitch_deg": math.degrees(PITCH_RAD),
            "camera_roll_deg": math.degrees(ROLL_RAD),
            "base": "level_camera(camera position): no pitch, roll or yaw",
            "fill_threshold_m": THRESHOLD_M,
        },
        "protocol": {"warmup_calls": warmup, "timed_frames": frames, "rounds": rounds,
                     "settle_s_between_methods": SETTLE_S, "untimed_calls_after_switch": 3,
                     "clock": "time.perf_counter_ns", "quick": bool(args.quick)},
        "machine": machine_info(cv2, mm),
        "two_thread_scaling_of_this_machine": parallel_efficiency(peers),
        "notes": [
            "ours_* use out= (a preallocated float32 array); ours_*_alloc let correct() "
            "allocate its output. Both include the Python wrapper's checks; ours_*_core_only "
            "calls the compiled kernel directly (private API) with out=, to show the wrapper's "
            "cost.",
            "cv2_triangleRasterizeDepth: the timed call includes resetting its depth buffer to "
            "zFar (it does not clear it); building its vertices and indices is not timed. It "
            "draws only triangles, not the isolated points ours and numba draw.",
            "cv2_warpFrame draws a point at pixel floor(u'), floor(v'), ours and numba at the "
            "nearest pixel, so its image is shifted by half a pixel: same work, other pixels.",
            "numba kernels are one-thread, float64, no fixed-point snapping or top-left rule.",
            "The benchmark's Base is at the camera (a pure rotation), so ours_mesh takes the "
            "rotation path (docs/correction.md, 'Pure rotations'); ours_mesh_general_rule times "
            "the general rule (the snapped forward rasteriser of any Base pose) on the same "
            "frame.",
            "ours_*_compiler_loops (only on AVX2 CPUs without AVX-512): the same corrector with "
            "its hand-written AVX2 kernels off (set_avx2_kernels(False)), the compiler's loops "
            "instead; the output is bit-identical.",
        ],
        "skipped": skipped,
        "results": {},
    }
    for width, height in RESOLUTIONS:
        log(f"{width}x{height}")
        report["results"][f"{width}x{height}"] = bench_resolution(
            width, height, mm=mm, cv2=cv2, peers=peers, scene_module=scene_module,
            skipped=skipped, warmup=warmup, frames=frames, rounds=rounds)
    try:
        report["machine"]["load_average_1_5_15_min_at_end"] = [
            round(x, 2) for x in os.getloadavg()]
    except OSError:
        pass
    report["targets"] = targets(report["results"],
                                report["two_thread_scaling_of_this_machine"]["efficiency"])

    text = json.dumps(report, indent=2)
    print(text)
    if args.out:
        args.out.write_text(text + "\n")
        log(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
