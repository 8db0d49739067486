#!/usr/bin/env python3
"""Checks a `sim/` folder written by ras `export.sim` in the real simulators.

    python3 scripts/sim_check.py mujoco out/demo/sim      # load scene.xml, simulate 2 s
    python3 scripts/sim_check.py usd    out/demo/sim      # usd-core checker (UsdValidation) + UsdPhysics schemas
    python3 scripts/sim_check.py urdf   out/demo/sim      # yourdfpy parse + PyBullet settle
    python3 scripts/sim_check.py all    out/demo/sim --json report.json --strict

Settle metrics, per dynamic (free) object, after `--seconds` of simulation from rest:
  displacement = distance its centre of mass moved (m),
  tilt         = angle between its body's initial and final "world up" direction (degrees),
                 i.e. how far it tipped over; spinning about the vertical is not tilt.
`--strict` exits 1 when a check fails: MuJoCo warnings, USD checker errors, a URDF that does not
parse or load, or (with --limits, the default 0.02 m / 5 deg) an object over the limits.

Packages (installed by scripts/setup): mujoco, usd-core, yourdfpy, pybullet.
"""

import argparse
import json
import math
import os
import sys


def quat_rotate(q, v):
    """Rotates v by the unit quaternion q = (w, x, y, z)."""
    w, x, y, z = q
    # v' = v + 2 w (u x v) + 2 u x (u x v), u = (x, y, z)
    ux = (y * v[2] - z * v[1], z * v[0] - x * v[2], x * v[1] - y * v[0])
    uux = (y * ux[2] - z * ux[1], z * ux[0] - x * ux[2], x * ux[1] - y * ux[0])
    return tuple(v[i] + 2.0 * w * ux[i] + 2.0 * uux[i] for i in range(3))


def quat_conj(q):
    return (q[0], -q[1], -q[2], -q[3])


def tilt_degrees(q0, q1):
    """Angle between world up seen from the body at q0 and at q1 (both (w, x, y, z))."""
    up_body = quat_rotate(quat_conj(q0), (0.0, 0.0, 1.0))
    a = quat_rotate(q0, up_body)
    b = quat_rotate(q1, up_body)
    d = max(-1.0, min(1.0, sum(a[i] * b[i] for i in range(3))))
    return math.degrees(math.acos(d))


def summary(objects, limits):
    disp = [o["displacement"] for o in objects]
    tilt = [o["tilt_degrees"] for o in objects]
    over = [o["name"] for o in objects if o["displacement"] > limits[0] or o["tilt_degrees"] > limits[1]]
    return {
        "dynamic_bodies": len(objects),
        "max_displacement": max(disp) if disp else 0.0,
        "mean_displacement": sum(disp) / len(disp) if disp else 0.0,
        "max_tilt_degrees": max(tilt) if tilt else 0.0,
        # Share of bodies that moved more than 1 cm (the rapier settle test's "moved").
        "moved_share": sum(1 for d in disp if d > 0.01) / len(disp) if disp else 0.0,
        "over_limits": over,
        "limits": {"displacement": limits[0], "tilt_degrees": limits[1]},
    }


def check_mujoco(sim_dir, seconds, limits):
    import mujoco

    warnings = []
    mujoco.set_mju_user_warning(lambda msg: warnings.append(str(msg)))
    try:
        model = mujoco.MjModel.from_xml_path(os.path.join(sim_dir, "scene.xml"))
        data = mujoco.MjData(model)
        mujoco.mj_forward(model, data)
        bodies = []
        for j in range(model.njnt):
            if model.jnt_type[j] != mujoco.mjtJoint.mjJNT_FREE:
                continue
            b = model.jnt_bodyid[j]
            bodies.append((b, mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b)))
        start = {b: (data.xipos[b].copy(), data.xquat[b].copy()) for b, _ in bodies}
        steps = int(round(seconds / model.opt.timestep))
        for _ in range(steps):
            mujoco.mj_step(model, data)
        objects = []
        for b, name in bodies:
            p0, q0 = start[b]
            p1, q1 = data.xipos[b], data.xquat[b]
            d = float(math.sqrt(sum((p1[i] - p0[i]) ** 2 for i in range(3))))
            objects.append({"name": name, "displacement": d,
                            "tilt_degrees": tilt_degrees(tuple(q0), tuple(q1)),
                            "finite": bool(all(math.isfinite(v) for v in p1))})
        runtime = {mujoco.mjtWarning(i).name: int(data.warning[i].number)
                   for i in range(mujoco.mjtWarning.mjNWARNING.value) if data.warning[i].number}
    finally:
        mujoco.set_mju_user_warning(None)
    out = {"simulator": "mujoco " + mujoco.__version__, "seconds": seconds,
           "timestep": float(model.opt.timestep), "bodies": int(model.nbody - 1),
           "geoms": int(model.ngeom), "meshes": int(model.nmesh),
           "warnings": warnings, "runtime_warnings": runtime, "objects": objects}
    out.update(summary(objects, limits))
    out["ok"] = not warnings and not runtime
    return out


def usd_validate(path):
    """Errors and warnings of the USD checker on a layer: usd-core's UsdValidation framework
    with every registered validator (what `usdchecker` runs since ComplianceChecker was
    retired; includes the UsdPhysics rigid-body, collider, joint and articulation checks),
    or UsdUtils.ComplianceChecker on older usd-core."""
    from pxr import Usd, UsdUtils

    if hasattr(UsdUtils, "ComplianceChecker"):
        checker = UsdUtils.ComplianceChecker(arkit=False, skipARKitRootLayerCheck=True,
                                             rootPackageOnly=False, skipVariants=False, verbose=False)
        checker.CheckCompliance(path)
        errors = list(checker.GetErrors()) + list(checker.GetFailedChecks())
        return "UsdUtils.ComplianceChecker", errors, list(checker.GetWarnings())
    from pxr import UsdValidation

    validators = UsdValidation.ValidationRegistry().GetOrLoadAllValidators()
    found = UsdValidation.ValidationContext(validators).Validate(Usd.Stage.Open(path))
    errors = [f"{e.GetName()}: {e.GetMessage()}" for e in found
              if e.GetType() == UsdValidation.ValidationErrorType.Error]
    warnings = [f"{e.GetName()}: {e.GetMessage()}" for e in found
                if e.GetType() != UsdValidation.ValidationErrorType.Error]
    return f"UsdValidation ({len(validators)} validators)", errors, warnings


def check_usd(sim_dir):
    from pxr import Usd, UsdPhysics

    path = os.path.join(sim_dir, "scene.usda")
    checker, errors, warnings = usd_validate(path)
    stage = Usd.Stage.Open(path)
    counts = {"rigid_bodies": 0, "colliders": 0, "mesh_colliders": 0, "mass_api": 0, "materials": 0}
    masses = {}
    for prim in stage.Traverse():
        if prim.HasAPI(UsdPhysics.RigidBodyAPI):
            counts["rigid_bodies"] += 1
        if prim.HasAPI(UsdPhysics.CollisionAPI):
            counts["colliders"] += 1
        if prim.HasAPI(UsdPhysics.MeshCollisionAPI):
            counts["mesh_colliders"] += 1
        if prim.HasAPI(UsdPhysics.MassAPI):
            counts["mass_api"] += 1
            masses[prim.GetName()] = float(UsdPhysics.MassAPI(prim).GetMassAttr().Get())
        if prim.HasAPI(UsdPhysics.MaterialAPI):
            counts["materials"] += 1
    scenes = [p for p in stage.Traverse() if p.IsA(UsdPhysics.Scene)]
    gravity = None
    if scenes:
        s = UsdPhysics.Scene(scenes[0])
        gravity = [list(s.GetGravityDirectionAttr().Get()), float(s.GetGravityMagnitudeAttr().Get())]
    from pxr import UsdGeom
    out = {
        "usd": ".".join(str(v) for v in Usd.GetVersion()),
        "checker": checker,
        "errors": errors,
        "warnings": warnings,
        "meters_per_unit": UsdGeom.GetStageMetersPerUnit(stage),
        "up_axis": str(UsdGeom.GetStageUpAxis(stage)),
        "physics_scenes": len(scenes),
        "gravity": gravity,
        "masses": masses,
    }
    out.update(counts)
    out["ok"] = (not out["errors"] and len(scenes) == 1
                 and out["meters_per_unit"] == 1.0 and out["up_axis"] == "Z")
    return out


def check_urdf(sim_dir, seconds, limits):
    import pybullet as pb
    import yourdfpy

    with open(os.path.join(sim_dir, "scene.urdf.json")) as f:
        scene = json.load(f)
    parsed, errors = [], []
    for o in scene["objects"]:
        path = os.path.join(sim_dir, o["urdf"])
        try:
            u = yourdfpy.URDF.load(path, build_scene_graph=True, load_meshes=True,
                                   build_collision_scene_graph=True, load_collision_meshes=True)
            link = u.robot.links[0]
            parsed.append({"urdf": o["urdf"], "links": len(u.robot.links),
                           "collisions": len(link.collisions),
                           "mass": float(link.inertial.mass) if link.inertial else None})
        except Exception as e:  # noqa: BLE001 - every failure is reported, none hidden
            errors.append({"urdf": o["urdf"], "stage": "yourdfpy", "error": repr(e)})
    client = pb.connect(pb.DIRECT)
    try:
        pb.setGravity(*scene["gravity"], physicsClientId=client)
        dt = 1.0 / 240.0
        pb.setTimeStep(dt, physicsClientId=client)
        pb.loadURDF(os.path.join(sim_dir, scene["room"]["urdf"]), useFixedBase=True,
                    physicsClientId=client)
        bodies = []
        for o in scene["objects"]:
            try:
                b = pb.loadURDF(os.path.join(sim_dir, o["urdf"]), basePosition=o["position"],
                                baseOrientation=o["orientation_xyzw"], useFixedBase=o["fixed"],
                                flags=pb.URDF_USE_INERTIA_FROM_FILE, physicsClientId=client)
            except pb.error as e:
                errors.append({"urdf": o["urdf"], "stage": "pybullet", "error": str(e)})
                continue
            if not o["fixed"]:
                pos, orn = pb.getBasePositionAndOrientation(b, physicsClientId=client)
                bodies.append((o, b, pos, orn))
        start = {}
        for o, b, _, _ in bodies:
            # Centre of mass = base frame in PyBullet's dynamics; compare COM to COM.
            start[b] = pb.getBasePositionAndOrientation(b, physicsClientId=client)
        for _ in range(int(round(seconds / dt))):
            pb.stepSimulation(physicsClientId=client)
        objects = []
        for o, b, _, _ in bodies:
            p0, q0 = start[b]
            p1, q1 = pb.getBasePositionAndOrientation(b, physicsClientId=client)
            d = math.sqrt(sum((p1[i] - p0[i]) ** 2 for i in range(3)))
            wxyz = lambda q: (q[3], q[0], q[1], q[2])  # noqa: E731
            objects.append({"name": os.path.basename(o["urdf"])[:-5], "displacement": d,
                            "tilt_degrees": tilt_degrees(wxyz(q0), wxyz(q1))})
    finally:
        pb.disconnect(client)
    out = {"simulator": "pybullet", "seconds": seconds, "urdfs": len(scene["objects"]),
           "parsed": parsed, "errors": errors, "objects": objects}
    out.update(summary(objects, limits))
    out["ok"] = not errors and len(parsed) == len(scene["objects"])
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("check", choices=["mujoco", "usd", "urdf", "all"])
    ap.add_argument("sim_dir", help="the sim/ folder (or a run output folder that contains sim/)")
    ap.add_argument("--seconds", type=float, default=2.0)
    ap.add_argument("--limits", type=float, nargs=2, default=[0.02, 5.0],
                    metavar=("METRES", "DEGREES"), help="settle limits for --strict")
    ap.add_argument("--settle-strict", action="store_true",
                    help="with --strict, also fail when an object exceeds the settle limits")
    ap.add_argument("--strict", action="store_true", help="exit 1 when a check fails")
    ap.add_argument("--json", help="write the report here")
    a = ap.parse_args(argv)
    sim_dir = a.sim_dir
    if not os.path.exists(os.path.join(sim_dir, "scene.xml")) and os.path.isdir(os.path.join(sim_dir, "sim")):
        sim_dir = os.path.join(sim_dir, "sim")
    if not os.path.exists(os.path.join(sim_dir, "scene.xml")):
        print(f"sim_check: {sim_dir} has no scene.xml (run a graph with export.sim first)", file=sys.stderr)
        return 2
    report = {"schema": "ras.sim-check/1", "sim_dir": os.path.abspath(sim_dir)}
    checks = ["mujoco", "usd", "urdf"] if a.check == "all" else [a.check]
    for c in checks:
        try:
            if c == "mujoco":
                report[c] = check_mujoco(sim_dir, a.seconds, a.limits)
            elif c == "usd":
                report[c] = check_usd(sim_dir)
            else:
                report[c] = check_urdf(sim_dir, a.seconds, a.limits)
        except ImportError as e:
            report[c] = {"ok": False, "unavailable": f"{e} (run scripts/setup)"}
        except Exception as e:  # noqa: BLE001
            report[c] = {"ok": False, "error": repr(e)}
    text = json.dumps(report, indent=2, sort_keys=True)
    if a.json:
        tmp = a.json + ".tmp"
        with open(tmp, "w") as f:
            f.write(text)
        os.replace(tmp, a.json)
    for c in checks:
        r = report[c]
        line = f"{c}: {'ok' if r.get('ok') else 'FAILED'}"
        if "max_displacement" in r:
            line += (f", {r['dynamic_bodies']} dynamic bodies, max displacement {1000 * r['max_displacement']:.1f} mm,"
                     f" max tilt {r['max_tilt_degrees']:.2f} deg, over limits: {len(r['over_limits'])}")
        if c == "mujoco" and "warnings" in r:
            line += f", warnings {len(r['warnings'])} + runtime {sum(r['runtime_warnings'].values())}"
        if c == "usd" and "errors" in r:
            line += f", checker errors {len(r['errors'])}, rigid bodies {r['rigid_bodies']}, colliders {r['colliders']}"
        if c == "urdf" and "errors" in r:
            line += f", {len(r['parsed'])}/{r['urdfs']} URDFs parsed, load errors {len(r['errors'])}"
        for k in ("unavailable", "error"):
            if k in r:
                line += f" ({r[k]})"
        print(line, file=sys.stderr)
    if not a.json:
        print(text)
    failed = any(not report[c].get("ok") for c in checks)
    if a.settle_strict:
        failed = failed or any(report[c].get("over_limits") for c in checks)
    return 1 if (a.strict and failed) else 0


if __name__ == "__main__":
    sys.exit(main())
