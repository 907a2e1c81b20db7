"""Find the drone's visual parts in the MJCF attached to a log, with xml.etree only (the replay
never imports the simulator).

Result: for every mesh geom below the free-floating body, its STL bytes and its static pose in
that body's frame; geoms on a hinge-jointed body (the propellers) are posed relative to that
body instead, with the hinge axis and a rotor index, so the replay can spin them.
Handles <include>, <compiler angle/meshdir/eulerseq>, default classes and childclass, and
pos/quat/euler/axisangle poses.
"""

from __future__ import annotations

import math
import posixpath
import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field

import numpy as np

from drone.errors import LogError

Pose = tuple[np.ndarray, np.ndarray]  # (position (3,), quaternion w, x, y, z (4,))


@dataclass
class Part:
    name: str
    mesh: bytes  # STL (or OBJ) file contents
    media_type: str
    pos: np.ndarray  # in the parent frame (free body, or the spinning body)
    quat: np.ndarray  # w, x, y, z
    scale: np.ndarray
    rgba: tuple[float, float, float, float] | None


@dataclass
class Spinner:
    name: str  # body name, e.g. prop1
    rotor: int  # 1-based index into omega1..omega4
    pos: np.ndarray  # body pose in the free body's frame
    quat: np.ndarray
    axis: np.ndarray  # hinge axis in its own body frame
    parts: list[Part] = field(default_factory=list)


@dataclass
class DroneGeometry:
    body: str  # name of the free body
    parts: list[Part]  # rigidly attached to the free body
    spinners: list[Spinner]


def qmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])


def qrot(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    return qmul(qmul(q, np.array([0.0, *v])), q * np.array([1, -1, -1, -1]))[1:]


def compose(a: Pose, b: Pose) -> Pose:
    return a[0] + qrot(a[1], b[0]), qmul(a[1], b[1])


def _floats(text: str | None, n: int, default) -> np.ndarray:
    if text is None:
        return np.array(default, dtype=float)
    vals = [float(v) for v in text.split()]
    if len(vals) != n:
        raise ValueError(f"expected {n} numbers, got {text!r}")
    return np.array(vals, dtype=float)


class _Model:
    def __init__(self, files: dict[str, bytes], where: str) -> None:
        self.files, self.where = files, where
        self.angle_scale = math.pi / 180.0  # MJCF default: degrees
        self.eulerseq = "xyz"
        self.meshdir = ""
        self.defaults: dict[str, dict[str, dict[str, str]]] = {}  # class -> tag -> attrs
        self.meshes: dict[str, tuple[str, np.ndarray]] = {}  # name -> (file, scale)
        self.materials: dict[str, str] = {}  # name -> rgba text

    def pose(self, el: ET.Element) -> Pose:
        pos = _floats(el.get("pos"), 3, [0, 0, 0])
        if el.get("quat") is not None:
            q = _floats(el.get("quat"), 4, [1, 0, 0, 0])
        elif el.get("axisangle") is not None:
            a = _floats(el.get("axisangle"), 4, [0, 0, 1, 0])
            ang = a[3] * self.angle_scale
            ax = a[:3] / (np.linalg.norm(a[:3]) or 1.0)
            q = np.array([math.cos(ang / 2), *(ax * math.sin(ang / 2))])
        elif el.get("euler") is not None:
            e = _floats(el.get("euler"), 3, [0, 0, 0]) * self.angle_scale
            q = np.array([1.0, 0, 0, 0])
            for ang, axis in zip(e, self.eulerseq):
                v = np.zeros(3)
                v["xyz".index(axis.lower())] = 1.0
                r = np.array([math.cos(ang / 2), *(v * math.sin(ang / 2))])
                q = qmul(q, r) if axis.islower() else qmul(r, q)
        else:
            q = np.array([1.0, 0, 0, 0])
        return pos, q / np.linalg.norm(q)


def _expand(el: ET.Element, files: dict[str, bytes], where: str, depth: int = 0) -> None:
    """Replace <include file=.../> by the included file's children, recursively."""
    for i, child in enumerate(list(el)):
        if child.tag == "include":
            name = child.get("file", "")
            data = _find_file(files, name)
            if data is None:
                raise LogError(where, f"MJCF includes {name!r}, which is not attached",
                               "attach every MJCF file of the model")
            sub = ET.fromstring(data)
            if depth > 8:
                raise LogError(where, "MJCF includes nest too deep")
            _expand(sub, files, where, depth + 1)
            el.remove(child)
            for j, c in enumerate(list(sub)):
                el.insert(i + j, c)
        else:
            _expand(child, files, where, depth)


def _find_file(files: dict[str, bytes], name: str) -> bytes | None:
    name = posixpath.normpath(name)
    if name in files:
        return files[name]
    base = posixpath.basename(name)
    hits = [k for k in files if posixpath.basename(k) == base]
    return files[hits[0]] if len(hits) == 1 else None


def _defaults(model: _Model, el: ET.Element, parent: str | None) -> None:
    cls = el.get("class", "main")
    inherited = {tag: dict(attrs) for tag, attrs in model.defaults.get(parent, {}).items()} \
        if parent else {}
    for child in el:
        if child.tag != "default":
            inherited.setdefault(child.tag, {}).update(child.attrib)
    model.defaults[cls] = inherited
    for child in el:
        if child.tag == "default":
            _defaults(model, child, cls)


def _walk(model: _Model, body: ET.Element, frame: Pose, childclass: str, out: dict) -> None:
    """Collect mesh geoms and hinge bodies below the free body (frame = body in free frame)."""
    childclass = body.get("childclass", childclass)
    hinge = next((j for j in body.findall("joint") if j.get("type", model.defaults.get(
        j.get("class", childclass), {}).get("joint", {}).get("type", "hinge")) == "hinge"), None)
    spinner = None
    if hinge is not None and out["depth"] > 0:
        name = body.get("name", f"body{len(out['spinners'])}")
        digits = re.findall(r"\d+", name) or re.findall(r"\d+", hinge.get("name", ""))
        rotor = int(digits[-1]) if digits else len(out["spinners"]) + 1
        jd = model.defaults.get(hinge.get("class", childclass), {}).get("joint", {})
        axis = _floats(hinge.get("axis", jd.get("axis")), 3, [0, 0, 1])
        spinner = Spinner(name, rotor, frame[0], frame[1], axis / np.linalg.norm(axis))
        out["spinners"].append(spinner)
        frame = (np.zeros(3), np.array([1.0, 0, 0, 0]))  # parts now relative to the spinner
    for i, geom in enumerate(body.findall("geom")):
        attrs = dict(model.defaults.get(geom.get("class", childclass), {}).get("geom", {}))
        attrs.update(geom.attrib)
        mesh_name = attrs.get("mesh")
        if not mesh_name or attrs.get("type", "mesh") != "mesh":
            continue
        if mesh_name not in model.meshes:
            raise LogError(model.where, f"geom uses mesh {mesh_name!r}, not declared in <asset>")
        file, scale = model.meshes[mesh_name]
        data = _find_file(model.files, posixpath.join(model.meshdir, file)) or \
            _find_file(model.files, file)
        if data is None:
            raise LogError(model.where, f"mesh file {file!r} is not attached to the log",
                           "record with model_attachments(model folder)")
        pos, quat = compose(frame, model.pose(ET.Element("g", attrs)))
        rgba_text = attrs.get("rgba") or model.materials.get(attrs.get("material", ""))
        rgba = tuple(float(v) for v in rgba_text.split()) if rgba_text else None
        media = "model/obj" if file.lower().endswith(".obj") else "model/stl"
        part = Part(geom.get("name") or f"{body.get('name', 'body')}_{mesh_name}_{i}", data, media,
                    pos, quat, scale, rgba)
        (spinner.parts if spinner else out["parts"]).append(part)
    out["depth"] += 1
    for child in body.findall("body"):
        _walk(model, child, compose(frame, model.pose(child)), childclass, out)
    out["depth"] -= 1


def drone_geometry(attachments: list[tuple[str, bytes, str]], where: str) -> DroneGeometry:
    """Parse the attached MJCF. LogError if none is attached or it has no free body."""
    files = {posixpath.normpath(name): data for name, data, _ in attachments}
    roots = []
    for name, data in files.items():
        if name.lower().endswith((".xml", ".mjcf")):
            try:
                root = ET.fromstring(data)
            except ET.ParseError as exc:
                raise LogError(where, f"attached MJCF {name} is not valid XML ({exc})") from None
            if root.tag == "mujoco":
                roots.append((name, root))
    if not roots:
        raise LogError(where, "no MJCF model attached to the log",
                       "record with attachments=model_attachments(model folder)")
    for name, root in sorted(roots, key=lambda r: "scene" in r[0]):
        _expand(root, files, where)
        free = next((b for b in root.iter("body")
                     if b.find("freejoint") is not None
                     or any(j.get("type") == "free" for j in b.findall("joint"))), None)
        if free is None:
            continue
        model = _Model(files, f"{where} ({name})")
        for comp in root.iter("compiler"):
            if comp.get("angle") == "radian":
                model.angle_scale = 1.0
            model.eulerseq = comp.get("eulerseq", model.eulerseq)
            model.meshdir = comp.get("meshdir", comp.get("assetdir", model.meshdir))
        for top in root.findall("default"):
            _defaults(model, top, None)
        for mesh in root.iter("mesh"):
            file = mesh.get("file")
            if file:
                mname = mesh.get("name") or posixpath.splitext(posixpath.basename(file))[0]
                model.meshes[mname] = (file, _floats(mesh.get("scale"), 3, [1, 1, 1]))
        for mat in root.iter("material"):
            if mat.get("name") and mat.get("rgba"):
                model.materials[mat.get("name")] = mat.get("rgba")
        out = {"parts": [], "spinners": [], "depth": 0}
        _walk(model, free, (np.zeros(3), np.array([1.0, 0, 0, 0])), "main", out)
        return DroneGeometry(free.get("name", "drone"), out["parts"], out["spinners"])
    raise LogError(where, "the attached MJCF has no free-floating body",
                   "attach the drone model (a body with <freejoint/>)")
