"""Back-end accuracy benchmark (issue 3, item 9): raptor vs a single-frame baseline vs filterpy.

Simulates drone and tabletop box sequences (``raptor.sim``, default noise: 1.5 px centre, 2 px
sides, 1.5 deg angle, 2 % outliers, shuffled equivalent representations) for seeds that were not
used while tuning (1000, 1001, ...), runs the three trackers on the same boxes in the same run,
and prints markdown tables:

* median / mean translation and rotation errors and coverage per scenario and tracker (the drone's
  rotation error is yaw-symmetric: the angle between the up axes, quadrotor symmetric about z);
* with 95 % intervals of the medians that resample the sequences
  (:func:`raptor.eval.pooled_median_ci`), and raptor's median relative to the single-frame
  baseline's on the same sequences (:func:`raptor.eval.median_ratio_ci`);
* per tabletop class (the tabletop seeds cycle over the six tabletop classes);
* raptor's NEES consistency (see :func:`pose_nees`);
* step time of each tracker;
* the issue's targets, each marked met or missed.

``raptor`` runs with the sequence's camera poses (camera_poses.txt, ``BackendConfig.ego_poses``,
like the authors' filter, which used the motion-capture ego pose); ``raptor-no-ego`` without them
(apparent motion only, the default setting: the upright prior from each class's
``camera_attitude``, a level camera for the quadrotor and one without roll for the tabletop
classes).

raptor, raptor-no-ego and filterpy start from init.csv (first-frame ground truth + uniform 2 cm
noise: the 6-PACK protocol, and the authors' drone runs "started from the initial pose");
``raptor-first-box`` runs with camera poses from the first box instead. The issue's targets are
checked on ``raptor``; the variants are reported beside it.

Usage::

    .venv/bin/python benchmarks/bench_backend_accuracy.py [--seeds 10] [--first-seed 1000]
        [--quick] [--doc docs/BENCHMARKS.md] [--title "Back-end accuracy"]

``--quick`` runs 3 seeds of 120 frames (a smoke test, not the reported figures); ``--doc``
replaces (or appends) the section headed ``--title`` (default "Back-end accuracy") of that
markdown file with the output.
"""

from __future__ import annotations

import argparse
import platform
import shlex
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
from scipy.stats import chi2

from raptor.baselines import track_filterpy, track_single_frame
from raptor.eval import (
    EvalConfig,
    FrameErrors,
    evaluate,
    median_ratio_ci,
    pooled_median_ci,
)
from raptor.geometry import matrix_from_quat, quat_conjugate, quat_multiply, quat_to_rotvec
from raptor.io import PoseTable, Sequence, load_sequence
from raptor.objects import ObjectClass
from raptor.pipeline import BackendConfig, TrackingResult, track_boxes
from raptor.sim import TABLETOP_CLASSES, SimConfig, write_simulated_sequence

TRACKERS = ("raptor", "raptor-no-ego", "raptor-first-box", "single-frame", "filterpy")
SECTION = "## Back-end accuracy"
#: The authors' filter and their single-frame baseline (issue 3), medians: (m, deg).
AUTHORS = {"drone": (0.10, 3.2), "tabletop": (0.021, 12.9)}
AUTHORS_SINGLE = {"drone": (0.17, 4.9), "tabletop": (0.067, 54.0)}


# --------------------------------------------------------------------------------------------
# NEES


def pose_nees(
    sequence: Sequence, result: TrackingResult
) -> tuple[np.ndarray, np.ndarray]:
    """NEES of raptor's pose estimate per estimated frame that has ground truth.

    The error state is the filter's: ``dp = p_gt - p_est`` and ``dtheta = log(q_gt q_est^-1)``
    (left perturbation, camera frame), and the covariance is the pose block of the 12-D
    error-state covariance (position and rotation; velocity and angular rate have no ground truth
    here). For a class with a symmetry axis ``a`` the rotation about ``R_est a`` is unobservable
    and meaningless, so the rotation error is the swing taking ``R_est a`` to ``R_gt a`` and both
    error and covariance are projected on the two directions perpendicular to ``R_est a``: the
    NEES has 5 degrees of freedom for symmetric classes and 6 otherwise.

    Returns:
        ``(nees (k,), dof (k,))``.
    """
    gt = sequence.gt
    assert gt is not None
    key = {(int(f), int(o)): i for i, (f, o) in enumerate(
        zip(gt.frame.tolist(), gt.object_id.tolist(), strict=True))}
    poses = result.poses
    out_nees: list[float] = []
    out_dof: list[int] = []
    for i in np.flatnonzero(poses.has_pose).tolist():
        j = key.get((int(poses.frame[i]), int(poses.object_id[i])))
        P = result.covariance[i]
        if j is None or not np.all(np.isfinite(P)):
            continue
        obj: ObjectClass = sequence.classes[str(poses.class_name[i])]
        dp = gt.position[j] - poses.position[i]
        q_est, q_gt = poses.quat_xyzw[i], gt.quat_xyzw[j]
        sel = np.r_[0:3, 6:9]
        Ppose = P[np.ix_(sel, sel)]
        axis = obj.symmetry_axis
        if axis is None:
            dth = quat_to_rotvec(quat_multiply(q_gt, quat_conjugate(q_est)))
            e = np.concatenate([dp, dth])
            T = np.eye(6)
        else:
            a_est = matrix_from_quat(q_est) @ axis
            a_gt = matrix_from_quat(q_gt) @ axis
            cross = np.cross(a_est, a_gt)
            s, c = np.linalg.norm(cross), float(np.clip(a_est @ a_gt, -1.0, 1.0))
            ang = np.arctan2(s, c)
            dth = cross / s * ang if s > 1e-12 else np.zeros(3)
            # orthonormal basis of the plane perpendicular to a_est
            helper = np.eye(3)[int(np.argmin(np.abs(a_est)))]
            b1 = np.cross(a_est, helper)
            b1 /= np.linalg.norm(b1)
            b2 = np.cross(a_est, b1)
            B = np.stack([b1, b2])  # (2, 3)
            T = np.zeros((5, 6))
            T[0:3, 0:3] = np.eye(3)
            T[3:5, 3:6] = B
            e = T @ np.concatenate([dp, dth])
        S = T @ Ppose @ T.T
        try:
            out_nees.append(float(e @ np.linalg.solve(S, e)))
        except np.linalg.LinAlgError:
            continue
        out_dof.append(T.shape[0])
    return np.array(out_nees), np.array(out_dof, dtype=np.int64)


# --------------------------------------------------------------------------------------------
# runs


@dataclass
class Pool:
    """Pooled per-frame errors of one tracker over seeds."""

    translation: list[np.ndarray] = field(default_factory=list)
    rotation: list[np.ndarray] = field(default_factory=list)
    frames: int = 0
    estimates: int = 0
    step_times: list[np.ndarray] = field(default_factory=list)
    failures: int = 0

    def add(self, errors: FrameErrors, step_times: np.ndarray) -> None:
        est = errors.has_estimate
        self.translation.append(errors.translation_m[est])
        self.rotation.append(errors.rotation_deg[est])
        self.frames += len(errors)
        self.estimates += int(est.sum())
        self.step_times.append(step_times)

    def stats(self) -> dict[str, float]:
        t = np.concatenate(self.translation) if self.translation else np.zeros(0)
        r = np.concatenate(self.rotation) if self.rotation else np.zeros(0)
        st = np.concatenate(self.step_times) if self.step_times else np.zeros(0)
        nan = float("nan")
        return {
            "t_med": float(np.median(t)) if t.size else nan,
            "t_mean": float(np.mean(t)) if t.size else nan,
            "r_med": float(np.median(r)) if r.size else nan,
            "r_mean": float(np.mean(r)) if r.size else nan,
            "coverage": self.estimates / self.frames if self.frames else nan,
            "step_med_ms": float(np.median(st)) * 1e3 if st.size else nan,
        }

    def median_ci(self, kind: str = "translation", level: float = 0.95) -> tuple[float, float]:
        """Seed-bootstrap interval of the pooled median (``raptor.eval.pooled_median_ci``)."""
        ci = pooled_median_ci(
            self.translation if kind == "translation" else self.rotation, level=level,
            n_boot=N_BOOT,
        )
        return ci.low, ci.high


#: Bootstrap resamples for the confidence intervals (fixed generator seed: reproducible).
N_BOOT = 2000


@dataclass
class ScenarioRun:
    pools: dict[str, Pool] = field(default_factory=lambda: {k: Pool() for k in TRACKERS})
    per_class: dict[str, dict[str, Pool]] = field(default_factory=dict)
    nees: list[np.ndarray] = field(default_factory=list)
    nees_dof: list[np.ndarray] = field(default_factory=list)
    run_nees: list[float] = field(default_factory=list)  # per seed: mean NEES / dof
    nees_ne: list[np.ndarray] = field(default_factory=list)  # the same without ego poses
    nees_dof_ne: list[np.ndarray] = field(default_factory=list)
    run_nees_ne: list[float] = field(default_factory=list)
    seeds: list[int] = field(default_factory=list)
    frames_per_seq: int = 0


def run_one(
    scenario: str, seed: int, frames: int | None, tmp: Path, run: ScenarioRun,
    config: BackendConfig,
) -> None:
    class_name = (
        TABLETOP_CLASSES[seed % len(TABLETOP_CLASSES)] if scenario == "tabletop" else None
    )
    seq_dir = tmp / f"{scenario}_{seed}"
    write_simulated_sequence(
        SimConfig(scenario=scenario, seed=seed, frames=frames, class_name=class_name), seq_dir
    )
    seq = load_sequence(seq_dir)
    eval_cfg = EvalConfig(symmetric_classes={"quadrotor": "z"} if scenario == "drone" else {})
    use_init = True  # the authors' protocol: start from the initial pose (init.csv)
    results: dict[str, tuple[PoseTable, np.ndarray]] = {}
    cfg = BackendConfig(
        ukf=config.ukf, lost_after_s=config.lost_after_s, use_init=use_init,
        reacquire=config.reacquire, dynamics=config.dynamics,
        ego_poses=seq_dir / "camera_poses.txt",
    )
    res = track_boxes(seq, config=cfg)
    step = np.array([res.timing.step_median_s])
    results["raptor"] = (res.poses, step)
    # without camera poses (the default setting): apparent motion only, the upright prior from
    # each class's camera attitude (quadrotor: level camera; tabletop classes: no roll)
    cfg_ne = replace(cfg, ego_poses=None)
    res_ne = track_boxes(seq, config=cfg_ne)
    results["raptor-no-ego"] = (res_ne.poses, np.array([res_ne.timing.step_median_s]))
    # with ego poses, but started from the first box instead of init.csv
    res_fb = track_boxes(seq, config=replace(cfg, use_init=False))
    results["raptor-first-box"] = (res_fb.poses, np.array([res_fb.timing.step_median_s]))
    sf = track_single_frame(seq)
    results["single-frame"] = (sf.poses, sf.step_time_s)
    from raptor.baselines import FilterpyConfig

    fp = track_filterpy(seq, config=FilterpyConfig(use_init=use_init))
    results["filterpy"] = (fp.poses, fp.step_time_s)
    run.pools["filterpy"].failures += fp.failures
    for name, (poses, times) in results.items():
        report = evaluate(seq, poses, eval_cfg)
        run.pools[name].add(report.errors, times)
        for cname in np.unique(report.errors.class_name).tolist():
            sel = report.errors.class_name == cname
            run.per_class.setdefault(str(cname), {k: Pool() for k in TRACKERS})[name].add(
                report.errors.select(sel), times
            )
    nees, dof = pose_nees(seq, res)
    run.nees.append(nees)
    run.nees_dof.append(dof)
    if nees.size:
        run.run_nees.append(float(np.mean(nees / dof)))
    nees, dof = pose_nees(seq, res_ne)
    run.nees_ne.append(nees)
    run.nees_dof_ne.append(dof)
    if nees.size:
        run.run_nees_ne.append(float(np.mean(nees / dof)))
    run.seeds.append(seed)
    run.frames_per_seq = len(seq.frames)


# --------------------------------------------------------------------------------------------
# report


def _f(x: float, digits: int = 3) -> str:
    return "-" if not np.isfinite(x) else f"{x:.{digits}f}"


def format_report(
    runs: dict[str, ScenarioRun], command: str, elapsed_s: float, heading: str = SECTION
) -> str:
    lines = [
        heading,
        "",
        f"Command: `{command}`  ",
        f"Machine: {platform.machine()} VM ({_cpu_count()} cores), Python "
        f"{platform.python_version()}; wall time {elapsed_s:.0f} s.  ",
        "Simulated with `raptor.sim` defaults (noise 1.5 px centre, 2 px sides, 1.5 deg angle, "
        "2 % outliers, shuffled box representations). "
        + "; ".join(
            f"{sc}: seeds {r.seeds[0]}-{r.seeds[-1]}, {r.frames_per_seq} frames each"
            for sc, r in runs.items() if r.seeds
        )
        + ". Errors are pooled over all frames that have an estimate; coverage is the share of "
        "ground-truth frames with an estimate; the 95 % CIs of the medians "
        f"resample the sequences ({N_BOOT} seed-bootstrap draws; the frames of one sequence "
        "are correlated, so the sequence is the unit). Drone rotation error is yaw-symmetric "
        "(angle between the up axes). raptor, raptor-no-ego and filterpy start from init.csv "
        "(first-frame ground truth + uniform 2 cm noise per axis: the authors' 'started from "
        "the initial pose'; init.csv's std columns state that noise, 0.0115 m per axis and an "
        "exact rotation, and raptor starts with it); raptor-first-box from the first box; the "
        "single-frame baseline never uses init.csv. raptor runs with the sequence's camera "
        "poses, as the authors' filter ran with the ego pose; the issue's targets are checked "
        "on it, the variants are reported beside it.",
        "",
        "| scenario | tracker | t median (m) | t median 95 % CI | t mean (m) | r median (deg) "
        "| r median 95 % CI | r mean (deg) | coverage | step median (ms) |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for sc, run in runs.items():
        for name in TRACKERS:
            pool = run.pools[name]
            s = pool.stats()
            t_lo, t_hi = pool.median_ci("translation")
            r_lo, r_hi = pool.median_ci("rotation")
            lines.append(
                f"| {sc} | {name} | {_f(s['t_med'])} | {_f(t_lo)}-{_f(t_hi)} | {_f(s['t_mean'])} "
                f"| {_f(s['r_med'], 2)} | {_f(r_lo, 2)}-{_f(r_hi, 2)} | {_f(s['r_mean'], 2)} "
                f"| {_f(s['coverage'] * 100, 1)} % | {_f(s['step_med_ms'], 3)} |"
            )
        if sc in AUTHORS:
            a, b = AUTHORS[sc], AUTHORS_SINGLE[sc]
            lines.append(
                f"| {sc} | authors' filter (paper setup) | {a[0]} | | | {a[1]} | | | | 5.6 |"
            )
            lines.append(f"| {sc} | authors' single-frame | {b[0]} | | | {b[1]} | | | | |")
    if "tabletop" in runs and runs["tabletop"].per_class:
        lines += [
            "",
            "Tabletop per class (medians, translation m / rotation deg):",
            "",
            "| class | " + " | ".join(TRACKERS) + " |",
            "|---" * (len(TRACKERS) + 1) + "|",
        ]
        for cname, pools in sorted(runs["tabletop"].per_class.items()):
            cells = []
            for name in TRACKERS:
                s = pools[name].stats()
                cells.append(f"{_f(s['t_med'])} / {_f(s['r_med'], 1)}")
            lines.append(f"| {cname} | " + " | ".join(cells) + " |")
    lines += [
        "",
        "raptor consistency (NEES of the pose part of the error state: position + rotation, "
        "6 dof, or 5 dof for classes with a symmetry axis, where the rotation about the axis is "
        "projected out; velocities have no ground truth). ANEES is the mean over all frames of "
        "NEES / dof, pooled over seeds; the 95 % band treats each of the R seeds' time-averaged "
        "NEES as one chi-square(dof) draw: [chi2.ppf(0.025, R d), chi2.ppf(0.975, R d)] / (R d). "
        "'in 95 %' is the share of frames whose NEES is below its chi-square 0.95 quantile "
        "(0.95 for a consistent filter).",
        "",
        "| scenario (tracker) | frames | ANEES / dof | band (95 %) "
        "| per-seed ANEES / dof (min-max) "
        "| in 95 % |",
        "|---|---|---|---|---|---|",
    ]
    for sc, run in runs.items():
        for label, nl, dl, rl in (
            ("raptor", run.nees, run.nees_dof, run.run_nees),
            ("raptor-no-ego", run.nees_ne, run.nees_dof_ne, run.run_nees_ne),
        ):
            if not nl:
                continue
            nees = np.concatenate(nl)
            dof = np.concatenate(dl)
            if nees.size == 0:
                continue
            d = float(np.mean(dof))
            R = len(rl)
            lo = chi2.ppf(0.025, R * d) / (R * d)
            hi = chi2.ppf(0.975, R * d) / (R * d)
            anees = float(np.mean(nees / dof))
            share = float(np.mean(nees <= chi2.ppf(0.95, dof)))
            lines.append(
                f"| {sc} ({label}) | {nees.size} | {anees:.2f} | [{lo:.2f}, {hi:.2f}] | "
                f"{min(rl):.2f}-{max(rl):.2f} | {share * 100:.1f} % |"
            )
    lines += ["", "Targets (issue 3, item 9):", ""]
    lines += [f"- {t}" for t in check_targets(runs)]
    lines += ["", "Targets without camera poses (issue 18, item 2; raptor-no-ego):", ""]
    lines += [f"- {t}" for t in check_no_ego_targets(runs)]
    lines += [
        "",
        "raptor's translation median relative to the single-frame baseline's on the same "
        "sequences (information, not a target: how much the filter adds whatever the draw's "
        "difficulty), with the authors' ratio:",
        "",
    ]
    for sc, run in runs.items():
        rci = median_ratio_ci(
            run.pools["raptor"].translation, run.pools["single-frame"].translation, n_boot=N_BOOT
        )
        ratio, lo, hi = rci.value, rci.low, rci.high
        extra = ""
        if sc in AUTHORS:
            a, b = AUTHORS[sc], AUTHORS_SINGLE[sc]
            extra = f"; the authors' {a[0]} / {b[0]} = {a[0] / b[0]:.2f}"
        lines.append(f"- {sc}: {_f(ratio, 2)} (95 % CI {_f(lo, 2)}-{_f(hi, 2)}){extra}")
    fp_fail = sum(r.pools["filterpy"].failures for r in runs.values())
    lines += [
        "",
        f"filterpy restarts after a numerical failure: {fp_fail}. raptor's step time is its "
        "per-object predict + gated update (median per sequence, then median over sequences); "
        "the baselines' is per box / per step.",
    ]
    return "\n".join(lines) + "\n"


def check_targets(runs: dict[str, ScenarioRun]) -> list[str]:
    out = []

    def mark(ok: bool) -> str:
        return "met" if ok else "**missed**"

    for sc, run in runs.items():
        out += [f"{sc}, raptor: " + t for t in _targets_of(sc, run, "raptor", mark)]
    return out


#: Issue 18's targets without camera poses: (translation m, rotation deg) medians.
NO_EGO_TARGETS = {"drone": (0.086, 3.2), "tabletop": (0.021, 10.0)}


def _median_of_medians(per_seq: list[np.ndarray]) -> float:
    meds = [float(np.median(x)) for x in per_seq if x.size]
    return float(np.median(meds)) if meds else float("nan")


def check_no_ego_targets(runs: dict[str, ScenarioRun]) -> list[str]:
    """Issue 18's targets on ``raptor-no-ego``: the pooled medians and their CIs' upper ends
    against the targets, the median over sequences of each sequence's median (the held-out
    measure), the tabletop's worst class, and the ANEES band."""
    out = []

    def mark(ok: bool) -> str:
        return "met" if ok else "**missed**"

    for sc, run in runs.items():
        if sc not in NO_EGO_TARGETS:
            continue
        t_max, r_max = NO_EGO_TARGETS[sc]
        pool = run.pools["raptor-no-ego"]
        st = pool.stats()
        t_hi, r_hi = pool.median_ci("translation")[1], pool.median_ci("rotation")[1]
        t_mm, r_mm = _median_of_medians(pool.translation), _median_of_medians(pool.rotation)
        out.append(
            f"{sc}: translation median {st['t_med']:.3f} m (CI upper end {t_hi:.3f}; median of "
            f"sequence medians {t_mm:.3f}) <= {t_max} m: {mark(t_hi <= t_max)}")
        out.append(
            f"{sc}: rotation median {st['r_med']:.2f} deg (CI upper end {r_hi:.2f}; median of "
            f"sequence medians {r_mm:.2f}) <= {r_max} deg: {mark(r_hi <= r_max)}")
        if sc == "tabletop" and run.per_class:
            worst = max((p["raptor-no-ego"].stats()["r_med"], c) for c, p in run.per_class.items())
            out.append(f"{sc}: worst class rotation median {worst[0]:.2f} deg ({worst[1]}) "
                       f"<= 20 deg: {mark(worst[0] <= 20.0)}")
        out += [f"{sc}: " + t for t in _targets_of(sc, run, "raptor-no-ego", mark)
                if t.startswith("ANEES")]
    return out


def _targets_of(
    sc: str, run: ScenarioRun, tracker: str, mark: Callable[[bool], str]
) -> list[str]:
    out = []
    r = run.pools[tracker].stats()
    s = run.pools["single-frame"].stats()
    f = run.pools["filterpy"].stats()
    ok = r["t_med"] <= 0.5 * s["t_med"]
    out.append(
        f"translation median {r['t_med']:.3f} m <= 0.5 x single-frame {s['t_med']:.3f} m: "
        f"{mark(ok)}"
    )
    if sc == "drone":
        ok = r["r_med"] <= 0.8 * s["r_med"]
        out.append(
            f"rotation median {r['r_med']:.2f} deg <= 0.8 x single-frame {s['r_med']:.2f} deg: "
            f"{mark(ok)}"
        )
    else:
        out.append(f"rotation median {r['r_med']:.2f} deg <= 10 deg: {mark(r['r_med'] <= 10.0)}")
        worst = max((pools[tracker].stats()["r_med"], c) for c, pools in run.per_class.items())
        out.append(f"worst class rotation median {worst[0]:.2f} deg ({worst[1]}) <= 20 deg: "
                   f"{mark(worst[0] <= 20.0)}")
    out.append(
        f"below filterpy (t {f['t_med']:.3f} m, r {f['r_med']:.2f} deg): "
        f"{mark(r['t_med'] < f['t_med'] and r['r_med'] < f['r_med'])}"
    )
    if sc in AUTHORS:
        a = AUTHORS[sc]
        pool = run.pools[tracker]
        t_hi = pool.median_ci("translation")[1]
        r_hi = pool.median_ci("rotation")[1]
        out.append(
            f"beats the authors' filter ({a[0]} m / {a[1]} deg): "
            f"{mark(r['t_med'] < a[0] and r['r_med'] < a[1])} (upper ends of the 95 % CIs "
            f"{t_hi:.3f} m / {r_hi:.2f} deg: "
            + ("both below" if t_hi < a[0] and r_hi < a[1] else "not both below") + ")"
        )

    nl, dl, rl = (
        (run.nees, run.nees_dof, run.run_nees) if tracker == "raptor"
        else (run.nees_ne, run.nees_dof_ne, run.run_nees_ne)
    )
    if nl:
        nees = np.concatenate(nl)
        dof = np.concatenate(dl)
        if nees.size:
            d = float(np.mean(dof))
            R = len(rl)
            lo = chi2.ppf(0.025, R * d) / (R * d)
            hi = chi2.ppf(0.975, R * d) / (R * d)
            anees = float(np.mean(nees / dof))
            out.append(f"ANEES / dof {anees:.2f} in [{lo:.2f}, {hi:.2f}]: "
                       f"{mark(lo <= anees <= hi)}")
    return out


def _cpu_count() -> int:
    import os

    return os.cpu_count() or 1


def update_doc(path: Path, section: str, heading: str = SECTION) -> None:
    """Replace the section headed ``heading`` in ``path`` (or append it)."""
    text = path.read_text(encoding="utf-8") if path.exists() else "# Benchmarks\n"
    start = text.find(heading + "\n")
    if start < 0:
        text = text.rstrip("\n") + "\n\n" + section
    else:
        nxt = text.find("\n## ", start + len(heading))
        end = len(text) if nxt < 0 else nxt + 1
        text = text[:start] + section + ("\n" if nxt >= 0 else "") + text[end:]
    path.write_text(text, encoding="utf-8")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, default=10, help="seeds per scenario (default 10)")
    parser.add_argument("--first-seed", type=int, default=1000)
    parser.add_argument("--frames", type=int, default=None, help="frames per sequence")
    parser.add_argument("--quick", action="store_true", help="3 seeds of 120 frames")
    parser.add_argument("--scenarios", default="drone,tabletop")
    parser.add_argument("--doc", type=Path, default=None, help="update this markdown file")
    parser.add_argument("--title", default=SECTION[3:],
                        help=f"heading of the section --doc replaces (default {SECTION[3:]!r})")
    args = parser.parse_args(argv)
    seeds = 3 if args.quick else args.seeds
    frames = 120 if args.quick and args.frames is None else args.frames
    config = BackendConfig()
    runs: dict[str, ScenarioRun] = {}
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        for sc in args.scenarios.split(","):
            run = runs.setdefault(sc, ScenarioRun())
            for seed in range(args.first_seed, args.first_seed + seeds):
                run_one(sc, seed, frames, Path(tmp), run, config)
                print(f"{sc} seed {seed} done ({time.perf_counter() - t0:.0f} s)",
                      file=sys.stderr)
    command = "python benchmarks/bench_backend_accuracy.py " + shlex.join(
        argv if argv is not None else sys.argv[1:]
    )
    heading = "## " + args.title
    section = format_report(runs, command.strip(), time.perf_counter() - t0, heading)
    print(section)
    if args.doc is not None:
        update_doc(args.doc, section, heading)
    return 0


if __name__ == "__main__":
    sys.exit(main())
