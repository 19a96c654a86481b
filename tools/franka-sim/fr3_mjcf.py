"""Writes the FR3 MuJoCo model franka-sim runs on, offline.

franka-sim looks for its FR3 model online unless FR3_MJCF names one. This
compiles the FR3 URDF that franka-sim itself ships (franka_sim/models/fr3.urdf)
with MuJoCo, without its <visual> and <collision> elements (their meshes are
not shipped), and saves the compiled model as MJCF. The URDF carries no
rotor inertia, and franka-sim's velocity servo, tau = K_v (dq_c - dq) applied
explicitly at 1 ms steps, is unstable on the wrist's few 1e-4 kg m^2
(joint 7 ran away at 50 rad/s): each joint gets the armature K_v * 1 ms, so
the velocity error falls by the factor 1 - K_v dt / (I + armature) in [0, 1)
each step (the real FR3's reflected rotor inertia is of that order). The
URDF's Coulomb friction (0.2 N m per joint) is removed: that servo is
proportional only, so friction makes a dead zone |dq_c| < 0.2 N m / K_v
(0.4-1 mrad/s) in which a visual servo's last, small commands stall (a real
FR3's joint controller integrates its error away).

    python tools/franka-sim/fr3_mjcf.py OUT.xml
"""

import pathlib
import sys
import xml.etree.ElementTree as ET

import franka_sim
import mujoco
from franka_sim.mujoco_franka_sim import ARM_VELOCITY_KV, DEFAULT_DT


def main(out: str) -> None:
    urdf = pathlib.Path(franka_sim.__file__).parent / "models" / "fr3.urdf"
    tree = ET.parse(urdf)
    for link in tree.getroot().iter("link"):
        for tag in ("visual", "collision"):
            for e in link.findall(tag):
                link.remove(e)
    out_path = pathlib.Path(out).resolve()
    stripped = out_path.with_suffix(".urdf")
    tree.write(stripped)
    model = mujoco.MjModel.from_xml_path(str(stripped))
    mujoco.mj_saveLastXML(str(out_path), model)
    mjcf = ET.parse(out_path)
    joints = [j for j in mjcf.getroot().iter("joint") if j.get("type", "hinge") == "hinge"]
    assert len(joints) == len(ARM_VELOCITY_KV), [j.get("name") for j in joints]
    for j, kv in zip(joints, ARM_VELOCITY_KV):
        j.set("armature", f"{kv * DEFAULT_DT:.4g}")
        j.set("frictionloss", "0")
    mjcf.write(out_path)
    model = mujoco.MjModel.from_xml_path(str(out_path))
    print(f"{out_path}: {model.njnt} joints, {model.nbody} bodies")


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit("usage: fr3_mjcf.py OUT.xml")
    main(sys.argv[1])
