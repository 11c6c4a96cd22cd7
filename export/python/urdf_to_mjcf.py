"""A MuJoCo model of a URDF robot with no meshes (Unitree H1's), for the kinematic checks of
`robot_check.py` and `robot_peer.py`: the URDF's visuals stripped and its collision shapes kept
where they are primitives (H1's cylinders, boxes and spheres; a mesh collision is dropped, as
its file is not there), loaded by MuJoCo, its base made free (MuJoCo's URDF import fixes it to
the world), and each mapped foot given small spheres at its sole corners (from the mapping
file) so that the feet's height and the floor can be measured. Self-collisions are counted
between those primitives, as MuJoCo does (bodies joined by a joint excluded); the sole
spheres, there to measure the feet's height, collide with nothing.

Usage: python export/python/urdf_to_mjcf.py robots/unitree_h1/h1.urdf robots/unitree_h1/h1.map.json -o target/h1.xml
"""

import argparse
import json
import re
import xml.etree.ElementTree as ET


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("urdf")
    ap.add_argument("mapping")
    ap.add_argument("-o", "--output", required=True)
    a = ap.parse_args()
    import mujoco

    urdf = open(a.urdf).read()
    base = ET.fromstring(urdf)
    children = {j.find("child").get("link") for j in base.iter("joint") if j.find("child") is not None}
    root_link = next(l.get("name") for l in base.iter("link") if l.get("name") not in children)
    urdf = re.sub(r"<visual>.*?</visual>", "", urdf, flags=re.S)
    urdf = re.sub(r"<collision>(?:(?!</collision>).)*?<mesh.*?</collision>", "", urdf, flags=re.S)
    model = mujoco.MjModel.from_xml_string(urdf)
    mujoco.mj_saveLastXML(a.output, model)
    tree = ET.parse(a.output)
    world = tree.getroot().find("worldbody")
    body = ET.Element("body", {"name": root_link, "pos": "0 0 1"})
    ET.SubElement(body, "freejoint", {"name": "floating_base_joint"})
    ET.SubElement(body, "inertial", {"pos": "0 0 0", "mass": "1", "diaginertia": "0.01 0.01 0.01"})
    for child in list(world):
        world.remove(child)
        body.append(child)
    world.append(body)
    mapping = json.load(open(a.mapping))
    for foot in mapping["feet"]:
        b = next(x for x in tree.getroot().iter("body") if x.get("name") == foot["body"])
        for c in foot["sole"]:
            p = c["point"]
            # contype 2 / conaffinity 2 meet neither the body shapes' bits nor the floor's (1): heights only
            ET.SubElement(b, "geom", {"type": "sphere", "size": "0.005", "pos": f"{p[0]} {p[1]} {p[2] + 0.005}",
                                      "contype": "2", "conaffinity": "2"})
    tree.write(a.output)
    m = mujoco.MjModel.from_xml_path(a.output)
    spheres = sum(len(f["sole"]) for f in mapping["feet"])
    print(f"{a.output}: nq {m.nq} ({m.njnt - 1} joints and a free base), {m.ngeom - spheres} collision shapes, "
          f"{spheres} sole spheres")


if __name__ == "__main__":
    main()
