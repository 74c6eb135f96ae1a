#!/usr/bin/env python3
"""Writes `harness/robots/arm7/`: a 7-joint arm of this project's own design, with mesh
collision geometry and a two-finger gripper, so the harness is exercised on an arm whose
description looks like the public ones (meshes, `package://` URIs, a prismatic mimic finger).

Standard library only. Every number is chosen here; nothing is copied from another arm.

  python3 scripts/robots/make_arm7.py            # (re)writes harness/robots/arm7/

Geometry (m, z up, all joints at 0 = arm straight up):
  base 0.20 tall; a1 (z) at 0.20; a2 (y) 0.16 above; a3 (z) 0.20 above; a4 (y) 0.20 above;
  a5 (z) 0.20 above; a6 (y) 0.19 above; a7 (z) 0.08 above; hand 0.05 above the flange;
  the TCP 0.12 beyond the hand, between the fingertips.
Collision meshes: links as binary STL, the hand as OBJ (quads), the fingers as Collada in
millimetres (`<unit meter="0.001">`), the base as ASCII STL with a URDF `scale` (centimetres).
"""

import math
import os
import struct

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "harness", "robots", "arm7")
SIDES = 12


def prism(r0, r1, z0, z1, sides=SIDES):
    """A closed convex frustum around z from z0 to z1, radii r0 (bottom) and r1 (top):
    vertices and outward-facing triangles."""
    v = []
    for z, r in ((z0, r0), (z1, r1)):
        for k in range(sides):
            a = 2 * math.pi * k / sides
            v.append((r * math.cos(a), r * math.sin(a), z))
    v.append((0.0, 0.0, z0))
    v.append((0.0, 0.0, z1))
    bot, top = 2 * sides, 2 * sides + 1
    t = []
    for k in range(sides):
        k2 = (k + 1) % sides
        t.append((k, k2, sides + k2))
        t.append((k, sides + k2, sides + k))
        t.append((bot, k2, k))
        t.append((top, sides + k, sides + k2))
    return v, t


def box(hx, hy, hz, cx=0.0, cy=0.0, cz=0.0):
    """An axis-aligned box as vertices and quads (outward)."""
    v = [(cx + sx * hx, cy + sy * hy, cz + sz * hz) for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    return v, quads


def normal(a, b, c):
    u = [b[i] - a[i] for i in range(3)]
    w = [c[i] - a[i] for i in range(3)]
    n = [u[1] * w[2] - u[2] * w[1], u[2] * w[0] - u[0] * w[2], u[0] * w[1] - u[1] * w[0]]
    m = math.sqrt(sum(x * x for x in n)) or 1.0
    return [x / m for x in n]


def write_stl_binary(path, v, t):
    with open(path, "wb") as f:
        f.write(b"arm7 binary STL".ljust(80, b" "))
        f.write(struct.pack("<I", len(t)))
        for a, b, c in t:
            f.write(struct.pack("<3f", *normal(v[a], v[b], v[c])))
            for i in (a, b, c):
                f.write(struct.pack("<3f", *v[i]))
            f.write(struct.pack("<H", 0))


def write_stl_ascii(path, v, t, name):
    with open(path, "w") as f:
        f.write(f"solid {name}\n")
        for a, b, c in t:
            n = normal(v[a], v[b], v[c])
            f.write(f"  facet normal {n[0]:.6e} {n[1]:.6e} {n[2]:.6e}\n    outer loop\n")
            for i in (a, b, c):
                f.write(f"      vertex {v[i][0]:.6e} {v[i][1]:.6e} {v[i][2]:.6e}\n")
            f.write("    endloop\n  endfacet\n")
        f.write(f"endsolid {name}\n")


def write_obj(path, v, faces):
    with open(path, "w") as f:
        f.write("# arm7 hand, written by scripts/robots/make_arm7.py\n")
        for p in v:
            f.write(f"v {p[0]:.6f} {p[1]:.6f} {p[2]:.6f}\n")
        for face in faces:
            f.write("f " + " ".join(str(i + 1) for i in face) + "\n")


def write_dae(path, v, quads, unit_m):
    tris = [tri for q in quads for tri in ((q[0], q[1], q[2]), (q[0], q[2], q[3]))]
    pos = " ".join(f"{c / unit_m:.4f}" for p in v for c in p)
    idx = " ".join(str(i) for tri in tris for i in tri)
    with open(path, "w") as f:
        f.write(f"""<?xml version="1.0" encoding="utf-8"?>
<COLLADA xmlns="http://www.collada.org/2005/11/COLLADASchema" version="1.4.1">
  <asset><unit name="millimeter" meter="{unit_m}"/><up_axis>Z_UP</up_axis></asset>
  <library_geometries>
    <geometry id="finger" name="finger">
      <mesh>
        <source id="finger-pos">
          <float_array id="finger-pos-array" count="{3 * len(v)}">{pos}</float_array>
          <technique_common>
            <accessor source="#finger-pos-array" count="{len(v)}" stride="3">
              <param name="X" type="float"/><param name="Y" type="float"/><param name="Z" type="float"/>
            </accessor>
          </technique_common>
        </source>
        <vertices id="finger-vtx"><input semantic="POSITION" source="#finger-pos"/></vertices>
        <triangles count="{len(tris)}">
          <input semantic="VERTEX" source="#finger-vtx" offset="0"/>
          <p>{idx}</p>
        </triangles>
      </mesh>
    </geometry>
  </library_geometries>
  <library_visual_scenes>
    <visual_scene id="scene">
      <node id="finger-node"><instance_geometry url="#finger"/></node>
    </visual_scene>
  </library_visual_scenes>
  <scene><instance_visual_scene url="#scene"/></scene>
</COLLADA>
""")


# (link, radius bottom, radius top, length): each link's body runs from its joint up to the next.
LINKS = [
    ("link1", 0.075, 0.070, 0.16),
    ("link2", 0.070, 0.065, 0.20),
    ("link3", 0.065, 0.060, 0.20),
    ("link4", 0.060, 0.055, 0.20),
    ("link5", 0.055, 0.050, 0.19),
    ("link6", 0.050, 0.045, 0.08),
    ("link7", 0.045, 0.045, 0.03),
]
# (joint, axis, lower, upper (deg), speed (deg/s)); each sits at the top of the previous body.
JOINTS = [
    ("a1", "0 0 1", -170, 170, 150),
    ("a2", "0 1 0", -120, 120, 150),
    ("a3", "0 0 1", -170, 170, 180),
    ("a4", "0 1 0", -120, 120, 180),
    ("a5", "0 0 1", -170, 170, 220),
    ("a6", "0 1 0", -120, 120, 220),
    ("a7", "0 0 1", -175, 175, 260),
]
BASE_H = 0.20
HAND_Z = 0.05
TCP_Z = 0.12
FINGER_OPEN_M = 0.04


def inertial(mass, z):
    return (f'    <inertial><origin xyz="0 0 {z:.3f}"/><mass value="{mass}"/>'
            f'<inertia ixx="0.02" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.01"/></inertial>\n')


def urdf():
    out = ['<?xml version="1.0"?>\n',
           "<!-- arm7: written by scripts/robots/make_arm7.py (this project's own 7-joint arm). -->\n",
           '<robot name="arm7">\n']
    out.append('  <link name="base_link">\n' + inertial(4.0, 0.1) +
               '    <collision><geometry><mesh filename="package://arm7/meshes/base.stl" '
               'scale="0.01 0.01 0.01"/></geometry></collision>\n  </link>\n')
    parent, z = "base_link", BASE_H
    for (link, r0, r1, length), (joint, axis, lo, hi, vel) in zip(LINKS, JOINTS):
        out.append(f'  <joint name="{joint}" type="revolute">\n'
                   f'    <parent link="{parent}"/><child link="{link}"/>\n'
                   f'    <origin xyz="0 0 {z:.3f}" rpy="0 0 0"/><axis xyz="{axis}"/>\n'
                   f'    <limit lower="{math.radians(lo):.6f}" upper="{math.radians(hi):.6f}" '
                   f'effort="100" velocity="{math.radians(vel):.6f}"/>\n  </joint>\n')
        out.append(f'  <link name="{link}">\n' + inertial(2.0, length / 2) +
                   f'    <collision><geometry><mesh filename="package://arm7/meshes/{link}.stl"/>'
                   '</geometry></collision>\n  </link>\n')
        parent, z = link, length
    out.append('  <joint name="hand_joint" type="fixed"><parent link="link7"/><child link="hand"/>\n'
               f'    <origin xyz="0 0 {HAND_Z:.3f}" rpy="0 0 0"/></joint>\n')
    out.append('  <link name="hand">\n' + inertial(0.6, 0.03) +
               '    <collision><geometry><mesh filename="package://arm7/meshes/hand.obj"/>'
               '</geometry></collision>\n  </link>\n')
    for k, (name, sign) in enumerate((("finger_left", 1), ("finger_right", -1))):
        mimic = '    <mimic joint="finger_joint_left" multiplier="1" offset="0"/>\n' if k else ""
        out.append(f'  <joint name="finger_joint_{name.split("_")[1]}" type="prismatic">\n'
                   f'    <parent link="hand"/><child link="{name}"/>\n'
                   f'    <origin xyz="0 0 0.06" rpy="0 0 {0 if sign > 0 else math.pi:.6f}"/>'
                   '<axis xyz="0 1 0"/>\n'
                   f'    <limit lower="0" upper="{FINGER_OPEN_M}" effort="20" velocity="0.2"/>\n'
                   + mimic + '  </joint>\n')
        out.append(f'  <link name="{name}">\n' + inertial(0.05, 0.03) +
                   '    <collision><geometry><mesh filename="package://arm7/meshes/finger.dae"/>'
                   '</geometry></collision>\n  </link>\n')
    out.append('  <joint name="tcp_joint" type="fixed"><parent link="hand"/><child link="tcp"/>\n'
               f'    <origin xyz="0 0 {TCP_Z:.3f}" rpy="0 0 0"/></joint>\n  <link name="tcp"/>\n')
    out.append("</robot>\n")
    return "".join(out)


def main():
    meshes = os.path.join(ROOT, "meshes")
    os.makedirs(meshes, exist_ok=True)
    os.makedirs(os.path.join(ROOT, "urdf"), exist_ok=True)
    # The base in centimetres (the URDF scales it by 0.01), as ASCII STL.
    v, t = prism(9.0, 8.0, 0.0, BASE_H * 100)
    write_stl_ascii(os.path.join(meshes, "base.stl"), v, t, "base")
    for link, r0, r1, length in LINKS:
        v, t = prism(r0, r1, 0.0, length)
        write_stl_binary(os.path.join(meshes, f"{link}.stl"), v, t)
    v, q = box(0.04, 0.10, 0.03, cz=0.03)
    write_obj(os.path.join(meshes, "hand.obj"), v, q)
    # A fingertip: 2 cm wide, 1.2 cm thick, 6 cm long, its inner face at the joint's origin
    # plane side y = 0 .. 0.012 outward, in millimetres.
    v, q = box(0.01, 0.006, 0.03, cy=0.012, cz=0.03)
    write_dae(os.path.join(meshes, "finger.dae"), v, q, 0.001)
    with open(os.path.join(ROOT, "urdf", "arm7.urdf"), "w") as f:
        f.write(urdf())
    with open(os.path.join(ROOT, "package.xml"), "w") as f:
        f.write('<?xml version="1.0"?>\n<package format="3"><name>arm7</name><version>0.1.0</version>'
                "<description>arm7, written by scripts/robots/make_arm7.py</description>"
                "<maintainer email=\"none@example.org\">harness</maintainer><license>MIT</license>"
                "</package>\n")


if __name__ == "__main__":
    main()
