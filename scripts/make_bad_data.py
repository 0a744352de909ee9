#!/usr/bin/env python3
"""Writes the hand-made broken inputs of tests/data/bad and the valid odd meshes of tests/data/zoo.

Each file is small and broken in one way; tests/test_formats.cpp and tests/test_cli.cpp require
every one to be rejected with exit code 3 and a message naming the file and the place.
The broken .skin files are written by `dermis_tests "[.generate-bad-skins]"` (they need zstd and
CRC-32 of real chunks). Run from the repository root: scripts/make_bad_data.py
"""
import os
import struct

HERE = os.path.dirname(os.path.abspath(__file__))
BAD = os.path.join(HERE, "..", "tests", "data", "bad")
ZOO = os.path.join(HERE, "..", "tests", "data", "zoo")

HEAD = "ply\nformat {fmt} 1.0\nelement vertex {nv}\nproperty float x\nproperty float y\nproperty float z\n" \
       "element face {nf}\nproperty list {ct} int vertex_indices\nend_header\n"


def head(nv, nf, fmt="ascii", ct="uchar"):
    return HEAD.format(fmt=fmt, nv=nv, nf=nf, ct=ct)


def binary(nv, nf, verts, faces, ct="B", ctname="uchar"):
    b = head(nv, nf, "binary_little_endian", ctname).encode()
    for v in verts:
        b += struct.pack("<3f", *v)
    for f in faces:
        b += struct.pack("<" + ct, len(f)) + struct.pack("<%di" % len(f), *f)
    return b


TRI = [(0, 0, 0), (1, 0, 0), (0, 1, 0)]

files = {
    "empty.ply": b"",
    "no_magic.ply": b"plx\nformat ascii 1.0\nelement vertex 0\nend_header\n",
    "garbled_header.ply": b"ply\nformat ascii 1.0\nelemnt vertex 3\nend_header\n",
    "no_end_header.ply": b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\n",
    "unknown_format.ply": b"ply\nformat binary_middle_endian 1.0\nelement vertex 0\nend_header\n",
    "count_overflow.ply": b"ply\nformat binary_little_endian 1.0\nelement vertex 99999999999999999999999\n"
                          b"property float x\nproperty float y\nproperty float z\nend_header\n",
    "count_exceeds_bytes.ply": head(1000000, 0, "binary_little_endian").encode() + struct.pack("<9f", *sum(map(list, TRI), [])),
    "truncated_body.ply": binary(3, 1, TRI, [(0, 1, 2)])[:-5],
    "ascii_too_few_values.ply": (head(3, 1) + "0 0 0\n1 0\n0 1 0\n3 0 1 2\n").encode(),
    "ascii_too_many_values.ply": (head(3, 1) + "0 0 0\n1 0 0\n0 1 0 7\n3 0 1 2\n").encode(),
    "ascii_not_a_number.ply": (head(3, 1) + "0 0 0\n1 zero 0\n0 1 0\n3 0 1 2\n").encode(),
    "list_count_0.ply": binary(3, 1, TRI, [()]),
    "list_count_1.ply": binary(3, 1, TRI, [(0,)]),
    "list_count_2.ply": binary(3, 1, TRI, [(0, 1)]),
    "list_count_huge.ply": head(3, 1, "binary_little_endian", "uint").encode() + b"".join(struct.pack("<3f", *v) for v in TRI)
                           + struct.pack("<I", 0xFFFFFFFF) + struct.pack("<3i", 0, 1, 2),
    "face_index_negative.ply": binary(3, 1, TRI, [(0, -1, 2)]),
    "face_index_out_of_range.ply": binary(3, 1, TRI, [(0, 1, 3)]),
    "nan_coordinate.ply": (head(3, 1) + "0 0 0\nnan 0 0\n0 1 0\n3 0 1 2\n").encode(),
    "inf_coordinate_binary.ply": binary(3, 1, [(0, 0, 0), (float("inf"), 0, 0), (0, 1, 0)], [(0, 1, 2)]),
    "unknown_property_type.ply": b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float128 x\nend_header\n0\n",
    "float_list_indices.ply": b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
                              b"element face 1\nproperty list uchar float vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n",
    "no_vertex_element.ply": b"ply\nformat ascii 1.0\nelement face 0\nproperty list uchar int vertex_indices\nend_header\n",
    "missing_z.ply": b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nend_header\n0 0\n",
    "obj_index_zero.obj": b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n",
    "obj_relative_before_first.obj": b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf -1 -2 -4\n",
    "obj_index_out_of_range.obj": b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n",
    "obj_nan.obj": b"v 0 0 0\nv nan 0 0\nv 0 1 0\nf 1 2 3\n",
    "obj_two_vertex_face.obj": b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2\n",
    "obj_empty.obj": b"",
    "stl_size_mismatch.stl": b"binary stl header".ljust(80, b" ") + struct.pack("<I", 5) + b"\0" * 100,
    "stl_truncated_ascii.stl": b"solid x\n facet normal 0 0 1\n  outer loop\n   vertex 0 0 0\n   vertex 1 0 0\n",
    "drc_garbled.drc": b"DRACO\x02\x02\x01\x01\x00\x00" + b"\xff" * 40,
}

# Valid but odd: degenerate triangles, an exact duplicate vertex, a non-manifold edge (3 faces).
zoo = {
    "degenerate_duplicate_nonmanifold.ply": (
        head(7, 6) + "0 0 0\n1 0 0\n0 1 0\n0 -1 0\n0 0 1\n1 0 0\n2 2 2\n"
        "3 0 1 2\n3 1 0 3\n3 0 1 4\n3 0 0 2\n3 0 5 1\n3 6 6 6\n").encode(),
}

# Feature-point inputs of `dermis fit` (tests/test_fit.cpp): each must be rejected.
LM = os.path.join(HERE, "..", "tests", "data", "bad_landmarks")
landmarks = {
    "unknown_names_only.csv": b"name,x,y,z\nforehead_top,0,0,0\nchin_tip,1,1,1\nleft_ear,2,2,2\nright_ear,3,3,3\n",
    "nan_value.csv": b"name,x,y,z\njaw00,-7.2,3.0,2.9\njaw01,nan,0.8,3.1\n",
    "duplicate_names.csv": b"name,x,y,z\njaw00,-7.2,3.0,2.9\njaw00,-6.9,0.8,3.1\n",
    "too_few_points.csv": b"name,x,y,z\njaw00,-7.212970,3.085580,2.982820\njaw01,-6.919800,0.818447,3.110650\n"
                          b"jaw02,-6.5,-1.0,3.2\n",
    "far_off_scan.csv": b"name,x,y,z\njaw00,-7.212970,3.085580,2.982820\njaw01,-6.919800,0.818447,3.110650\n"
                        b"jaw02,-6.5,-1.0,3.2\nnose_bridge3,0,0,900\njaw04,-5,-4,4\n",
    "wrong_field_count.csv": b"name,x,y,z\njaw00,-7.2,3.0\n",
    "empty.csv": b"",
    "pp_without_coordinates.pp": b"<!DOCTYPE PickedPoints>\n<PickedPoints>\n <point name=\"jaw00\" active=\"1\" x=\"1\" y=\"2\"/>\n</PickedPoints>\n",
}
features = {
    "features_out_of_range.csv": b"name,vertex,kind\njaw00,127,major\njaw01,468,minor\n",
    "features_bad_kind.csv": b"name,vertex,kind\njaw00,127,primary\n",
    "features_negative.csv": b"name,vertex,kind\njaw00,-1,major\n",
}
os.makedirs(LM, exist_ok=True)
for name, data in list(landmarks.items()) + list(features.items()):
    with open(os.path.join(LM, name), "wb") as f:
        f.write(data)

os.makedirs(BAD, exist_ok=True)
os.makedirs(ZOO, exist_ok=True)
for name, data in files.items():
    with open(os.path.join(BAD, name), "wb") as f:
        f.write(data)
for name, data in zoo.items():
    with open(os.path.join(ZOO, name), "wb") as f:
        f.write(data)
print("wrote %d bad files and %d zoo files" % (len(files), len(zoo)))
