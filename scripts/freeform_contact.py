"""How MuJoCo's ways of making a freeform surface touch a sliding tip: the numbers behind
docs/surfaces.md, "Freeform surfaces in MuJoCo".

A 5 mm tip sphere is put at 2001 poses along 10 cm of the wave z = A sin(2 pi x / lambda)
(A = 5 mm, lambda = 8 cm), each 0.1 mm into it along the true normal, and MuJoCo's contacts
are read (mj_forward): how many, their distance against the true -0.1 mm, and the mean of
their normals against the analytic normal, and how often that normal jumps by more than a
degree between poses 0.05 mm apart. The surfaces: MuJoCo's height field at three grid
spacings, a triangle mesh of the wave (MuJoCo collides a mesh as its convex hull), and
mjforce's proxy (a box on a mocap body, its face the tangent plane at the point nearest the
tip: mjforce.world.freeform). Run: ``python scripts/freeform_contact.py``.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from mjforce.world import height
from mjforce.world.freeform import PROXY_HALF_THICKNESS_M, Wave

A, LAM, R, DEPTH = 0.005, 0.08, 0.005, 1e-4
POSES = 2001
WAVE = Wave(0.0, A, LAM, 0.0, dim=2)  # its "up" is z here: (x, z) in the plane y = 0


def _model(surface_xml: str, assets: str = "") -> mujoco.MjModel:
    xml = f"""<mujoco><option timestep="1e-4" gravity="0 0 0"/>
    <asset>{assets}</asset>
    <worldbody>{surface_xml}
      <body name="tip"><joint name="x" type="slide" axis="1 0 0"/><joint name="z" type="slide" axis="0 0 1"/>
        <geom name="tip" type="sphere" size="{R}" mass="1" contype="0" conaffinity="0"/></body>
    </worldbody>
    <contact><pair geom1="surface" geom2="tip" condim="1"/></contact></mujoco>"""
    return mujoco.MjModel.from_xml_string(xml)


def _hfield(step_m: float) -> mujoco.MjModel:
    n = round(0.2 / step_m) + 1
    assets = f'<hfield name="wave" nrow="3" ncol="{n}" size="0.1 0.02 {2 * A} 0.01"/>'
    m = _model(f'<geom name="surface" type="hfield" hfield="wave" pos="0.05 0 {-A}"/>', assets)
    xs = np.linspace(-0.05, 0.15, n)
    m.hfield_data[:] = np.tile((A * np.sin(2 * np.pi * xs / LAM) + A) / (2 * A), 3)
    return m


def _mesh() -> mujoco.MjModel:
    xs = np.linspace(-0.05, 0.15, 401)
    top = [(x, y, A * math.sin(2 * math.pi * x / LAM)) for x in xs for y in (-0.02, 0.02)]
    bottom = [(x, y, -0.02) for x in (xs[0], xs[-1]) for y in (-0.02, 0.02)]
    verts = " ".join(f"{v:.6g}" for p in top + bottom for v in p)
    return _model('<geom name="surface" type="mesh" mesh="wave"/>', f'<mesh name="wave" vertex="{verts}"/>')


def _proxy() -> mujoco.MjModel:
    h = PROXY_HALF_THICKNESS_M
    return _model(f'<body name="proxy" mocap="true"><geom name="surface" type="box" size="0.02 0.02 {h}"/></body>')


def measure(m: mujoco.MjModel, proxy: bool = False) -> dict[str, float]:
    d = mujoco.MjData(m)
    counts, dist_err, ang, prev = [], [], [], None
    jumps = 0
    params = WAVE.kernel_params()
    for x in np.linspace(0.0, 0.1, POSES):
        h, g = A * math.sin(2 * math.pi * x / LAM), A * 2 * math.pi / LAM * math.cos(2 * math.pi * x / LAM)
        n = np.array([-g, 1.0]) / math.hypot(g, 1.0)  # (x, z)
        c = np.array([x, h]) + (R - DEPTH) * n
        d.qpos[:] = c
        if proxy:
            pos, quat = np.zeros(3), np.zeros(4)
            point, normal = np.zeros(2), np.zeros(2)
            height.closest(params, np.array([c[0], c[1]]), point, normal)  # (x, z) as the plane's (x, y)
            nz = np.array([normal[0], 0.0, normal[1]])
            # the wave here is the part's surface itself (mjforce's phi = 0 is the tip centre's
            # locus, one tip radius out): the box's face on it
            pos[:] = np.array([point[0], 0.0, point[1]]) - PROXY_HALF_THICKNESS_M * nz
            w, qx, qy = 1.0 + nz[2], -nz[1], nz[0]
            quat[:] = np.array([w, qx, qy, 0.0]) / math.sqrt(w * w + qx * qx + qy * qy)
            d.mocap_pos[0], d.mocap_quat[0] = pos, quat
        mujoco.mj_forward(m, d)
        cs = [d.contact[i] for i in range(d.ncon)]
        counts.append(len(cs))
        if not cs:
            ang.append(np.nan)
            dist_err.append(np.nan)
            continue
        nm = np.mean([k.frame[:3] for k in cs], axis=0)
        nm = np.array([nm[0], nm[2]]) / math.hypot(nm[0], nm[2])
        nm = nm if nm @ n > 0 else -nm
        a = math.degrees(math.acos(min(1.0, float(nm @ n))))
        ang.append(a)
        dist_err.append(min(k.dist for k in cs) + DEPTH)
        if prev is not None and math.degrees(math.acos(min(1.0, float(nm @ prev)))) > 1.0:
            jumps += 1
        prev = nm
    ang, dist_err = np.array(ang), np.array(dist_err)
    return {"contacts_min": int(np.min(counts)), "contacts_max": int(np.max(counts)),
            "missed": int(np.sum(np.array(counts) == 0)), "normal_mean_deg": float(np.nanmean(ang)),
            "normal_max_deg": float(np.nanmax(ang)), "jumps": jumps,
            "distance_err_max_mm": float(np.nanmax(np.abs(dist_err)) * 1e3)}  # fmt: skip


def slide(m: mujoco.MjModel, proxy: bool = False, seconds: float = 0.6) -> dict[str, float]:
    """The tip (1 kg, on its two slide joints) pressed with 20 N along the true normal onto the
    wave and driven along it at 2 cm/s (friction 0.3, impratio 1000, mjforce's friction rows):
    the normal force's mean and spread after the first 0.2 s, and the time out of contact."""
    m.opt.impratio, m.opt.cone = 1000.0, mujoco.mjtCone.mjCONE_ELLIPTIC
    m.pair_dim[0], m.pair_friction[0, :2] = 3, 0.3
    m.pair_solref[0], m.pair_solimp[0, :2] = (2e-4, 1.0), (0.7, 0.7)
    m.pair_solreffriction[0] = (2.0 / (0.7 * 100.0), 1.0)
    d = mujoco.MjData(m)
    params = WAVE.kernel_params()
    d.qpos[:] = [0.0, R - 1e-6]
    fns, out, steps = [], 0, int(seconds / m.opt.timestep)
    f6 = np.zeros(6)
    for i in range(steps):
        point, normal = np.zeros(2), np.zeros(2)
        height.closest(params, d.qpos.copy(), point, normal)
        nz = np.array([normal[0], 0.0, normal[1]])
        if proxy:
            d.mocap_pos[0] = np.array([point[0], 0.0, point[1]]) - PROXY_HALF_THICKNESS_M * nz
            w, qy = 1.0 + nz[2], nz[0]
            d.mocap_quat[0] = np.array([w, 0.0, qy, 0.0]) / math.hypot(w, qy)
        t = np.array([normal[1], -normal[0]])
        v = float(d.qvel @ t)
        d.qfrc_applied[:] = -20.0 * normal + (200.0 * (0.02 - v) + 6.0) * t
        mujoco.mj_step(m, d)
        if i * m.opt.timestep > 0.2:
            fn = 0.0
            for c in range(d.ncon):
                mujoco.mj_contactForce(m, d, c, f6)
                fn += f6[0]
            fns.append(fn)
            out += d.ncon == 0
    return {"mean": float(np.mean(fns)), "std": float(np.std(fns)), "out_ms": 1e3 * out * m.opt.timestep}


def main() -> None:
    rows = [(f"height field, {s * 1e3:g} mm grid", measure(_hfield(s))) for s in (1e-3, 5e-4, 2.5e-4)]
    rows.append(("triangle mesh (its convex hull)", measure(_mesh())))
    rows.append(("proxy box at the nearest point (mjforce)", measure(_proxy(), proxy=True)))
    print(f"{POSES} poses along 10 cm of the 5 mm / 8 cm wave, a 5 mm tip 0.1 mm in:")
    print(
        "| surface | contacts per pose | poses with none | normal error mean / max, deg | jumps > 1 deg "
        "| distance error max, mm |"
    )
    print("|---|---|---|---|---|---|")
    for name, r in rows:
        print(
            f"| {name} | {r['contacts_min']}-{r['contacts_max']} | {r['missed']} | "
            f"{r['normal_mean_deg']:.2f} / {r['normal_max_deg']:.2f} | {r['jumps']} | {r['distance_err_max_mm']:.3g} |"
        )
    print("\nSliding at 2 cm/s under 20 N, friction 0.3 (normal force after 0.2 s):")
    print("| surface | mean, N | spread (std), N | out of contact, ms |")
    print("|---|---|---|---|")
    for name, model, proxy in (("height field, 1 mm grid", _hfield(1e-3), False),
                               ("height field, 0.25 mm grid", _hfield(2.5e-4), False),
                               ("proxy box (mjforce)", _proxy(), True)):  # fmt: skip
        r = slide(model, proxy)
        print(f"| {name} | {r['mean']:.2f} | {r['std']:.3g} | {r['out_ms']:.1f} |")


if __name__ == "__main__":
    main()
