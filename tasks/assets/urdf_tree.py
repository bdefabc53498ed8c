"""The kinematic tree of a user URDF, and the derived copy of it that the tasks load.

:class:`UrdfTree` reads a URDF into its links and joints, computes link poses (forward
kinematics; the closed state of every movable joint is its lower limit) and edits the tree the
way a user asset's mapping asks:

- :meth:`UrdfTree.set_limits`: a joint gets the range a mapping gives it (a continuous hinge
  becomes a revolute one);
- :meth:`UrdfTree.reverse`: a joint that is closed at its upper limit gets its axis and limits
  negated, so that its lower limit is closed and a positive motion opens it;
- :meth:`UrdfTree.merge`: a link is welded to its parent at its closed state (its visuals and
  collisions move into the parent, its children hang from the parent);
- :meth:`UrdfTree.reroot`: the links above a given link (PartNet-Mobility's empty ``base`` and
  the fixed joint whose rpy turns the object upright) are removed, so that the given link is
  the articulation's root and the task places *it*.

:meth:`UrdfTree.write` saves the edited tree with absolute mesh paths, so the copy can live
anywhere (a cache directory, never the user's asset directory).
"""

from __future__ import annotations

import copy
import dataclasses
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from harness.contract.geometry import axis_angle_matrix, invert_pose, make_pose, rpy_matrix
from tasks.assets.spec import FloatArray
from tasks.errors import TaskError

MOVABLE = ("revolute", "continuous", "prismatic")
GEOMETRY = ("visual", "collision")


class UrdfError(TaskError):
    """A user asset cannot be loaded; the message names the file and the problem."""


def _floats(text: str | None, n: int, where: str) -> FloatArray:
    try:
        values = np.array([float(x) for x in (text or "").split()], dtype=np.float64)
    except ValueError as exc:
        raise UrdfError(f"{where}: not numbers: {text!r}") from exc
    if values.shape != (n,):
        raise UrdfError(f"{where}: expected {n} numbers, got {text!r}")
    return values


def _origin(elem: ET.Element, where: str) -> FloatArray:
    o = elem.find("origin")
    if o is None:
        return np.eye(4)
    xyz = _floats(o.get("xyz", "0 0 0"), 3, f"{where} origin xyz")
    roll, pitch, yaw = _floats(o.get("rpy", "0 0 0"), 3, f"{where} origin rpy")
    return make_pose(rpy_matrix(roll, pitch, yaw), xyz)


def _mesh_vertices(path: Path, scale: FloatArray, where: str) -> FloatArray:
    import trimesh

    if not path.is_file():
        raise UrdfError(f"{where}: mesh file {path} does not exist")
    try:
        mesh = trimesh.load(path, force="mesh")
    except Exception as exc:
        raise UrdfError(f"{where}: cannot read mesh {path}: {exc}") from exc
    vertices = np.asarray(getattr(mesh, "vertices", np.zeros((0, 3))), dtype=np.float64)
    if len(vertices) == 0:
        raise UrdfError(f"{where}: mesh {path} has no vertices")
    return vertices * scale


def _geometry_points(geom: ET.Element, base_dir: Path, where: str) -> FloatArray:
    """Points whose bounds equal the geometry's bounds, in the geometry's own frame."""
    child = next(iter(geom), None)
    if child is None:
        raise UrdfError(f"{where}: empty <geometry>")
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=np.float64)
    if child.tag == "box":
        return corners * _floats(child.get("size"), 3, f"{where} box size") / 2
    if child.tag == "cylinder":
        r, length = _floats(f"{child.get('radius')} {child.get('length')}", 2, f"{where} cylinder radius, length")
        return corners * np.array([r, r, length / 2])
    if child.tag == "sphere":
        return corners * _floats(child.get("radius"), 1, f"{where} sphere radius")
    if child.tag == "mesh":
        name = child.get("filename")
        if not name:
            raise UrdfError(f"{where}: <mesh> without filename")
        scale = _floats(child.get("scale", "1 1 1"), 3, f"{where} mesh scale")
        return _mesh_vertices(base_dir / name.removeprefix("package://"), scale, where)
    raise UrdfError(f"{where}: unsupported geometry <{child.tag}>")


def matrix_rpy(r: FloatArray) -> tuple[float, float, float]:
    """URDF ``rpy`` angles (rad) of a rotation matrix: the inverse of :func:`rpy_matrix`."""
    pitch = float(np.arcsin(np.clip(-r[2, 0], -1.0, 1.0)))
    if abs(r[2, 0]) < 1.0 - 1e-9:
        return float(np.arctan2(r[2, 1], r[2, 2])), pitch, float(np.arctan2(r[1, 0], r[0, 0]))
    # Gimbal lock (pitch = +-90 deg): roll and yaw turn about the same axis; put it all in yaw.
    return 0.0, pitch, float(np.arctan2(-r[0, 1], r[1, 1]))


def _set_origin(elem: ET.Element, t: FloatArray) -> None:
    o = elem.find("origin")
    if o is None:
        o = ET.Element("origin")
        elem.insert(0, o)
    o.set("xyz", " ".join(f"{v:.17g}" for v in t[:3, 3]))
    o.set("rpy", " ".join(f"{v:.17g}" for v in matrix_rpy(t[:3, :3])))


@dataclasses.dataclass(frozen=True)
class Joint:
    """One URDF joint, as read from its element.

    Attributes:
        name: Joint name.
        type: URDF joint type (``fixed``, ``revolute``, ``prismatic``...).
        parent: Parent link name.
        child: Child link name.
        origin: (4, 4) joint frame in the parent link frame.
        axis: (3,) unit motion axis in the joint frame.
        limits: (lower, upper), rad or URDF length units; (0, 0) when the joint has none.
    """

    name: str
    type: str
    parent: str
    child: str
    origin: FloatArray
    axis: FloatArray
    limits: tuple[float, float]

    def motion(self, q: float) -> FloatArray:
        """(4, 4) child link frame in the joint frame at joint value ``q``."""
        if self.type in ("revolute", "continuous"):
            return make_pose(axis_angle_matrix(self.axis, q), None)
        if self.type == "prismatic":
            return make_pose(None, self.axis * q)
        return np.eye(4)


class UrdfTree:
    """A URDF's links and joints, with forward kinematics and the edits of the module docstring.

    Args:
        path: The URDF file.

    Raises:
        UrdfError: the file is missing or not valid XML, a joint lacks its parent or child, or
            the links do not form one tree.
    """

    def __init__(self, path: Path) -> None:
        self.path = path
        try:
            self.robot = ET.parse(path).getroot()
        except ET.ParseError as exc:
            raise UrdfError(f"{path}: not valid XML: {exc}") from exc
        except OSError as exc:
            raise UrdfError(f"{path}: cannot read it: {exc}") from exc
        self.links: dict[str, ET.Element] = {str(link.get("name")): link for link in self.robot.findall("link")}
        self._read_joints()

    def _read_joints(self) -> None:
        self.joints: dict[str, Joint] = {}  # by child link
        self._elems: dict[str, ET.Element] = {}  # joint element by joint name
        for elem in self.robot.findall("joint"):
            name = str(elem.get("name"))
            parent, child = elem.find("parent"), elem.find("child")
            if parent is None or child is None or parent.get("link") is None or child.get("link") is None:
                raise UrdfError(f"{self.path}: joint {name!r} needs <parent link=...> and <child link=...>")
            where = f"{self.path}: joint {name!r}"
            axis_elem = elem.find("axis")
            axis = _floats(axis_elem.get("xyz", "1 0 0"), 3, f"{where} axis") if axis_elem is not None else np.eye(3)[0]
            norm = float(np.linalg.norm(axis))
            limit = elem.find("limit")
            limits = (0.0, 0.0)
            if limit is not None:
                lo, hi = _floats(f"{limit.get('lower', '0')} {limit.get('upper', '0')}", 2, f"{where} limit")
                limits = (float(lo), float(hi))
            joint = Joint(
                name,
                str(elem.get("type")),
                str(parent.get("link")),
                str(child.get("link")),
                _origin(elem, where),
                axis / norm if norm > 1e-9 else np.eye(3)[0],
                limits,
            )
            for link in (joint.parent, joint.child):
                if link not in self.links:
                    raise UrdfError(f"{where} names link {link!r}, which the file does not define")
            if joint.child in self.joints:
                raise UrdfError(f"{where}: link {joint.child!r} already has a parent joint")
            self.joints[joint.child] = joint
            self._elems[name] = elem
        roots = [name for name in self.links if name not in self.joints]
        if len(roots) != 1:
            raise UrdfError(f"{self.path}: the links must form one tree with one root; roots: {roots}")
        self.root = roots[0]

    # ------------------------------------------------------------------ reading
    def joint_named(self, name: str) -> Joint:
        """The joint called ``name``; :class:`UrdfError` naming the joints otherwise."""
        for joint in self.joints.values():
            if joint.name == name:
                return joint
        raise UrdfError(f"{self.path}: no joint {name!r}; joints are {sorted(self._elems)}")

    def children(self, link: str) -> list[Joint]:
        """The joints that hang from ``link``, in file order."""
        return [j for j in self.joints.values() if j.parent == link]

    def depth(self, link: str) -> int:
        """Joints between ``link`` and the root."""
        n = 0
        while link in self.joints:
            link, n = self.joints[link].parent, n + 1
        return n

    def chain(self, link: str) -> list[Joint]:
        """The joints from the root down to ``link``."""
        out: list[Joint] = []
        while link in self.joints:
            out.append(self.joints[link])
            link = self.joints[link].parent
        return out[::-1]

    def pose(self, link: str, q: dict[str, float] | None = None) -> FloatArray:
        """(4, 4) pose of ``link`` in the root link frame; joints not in ``q`` are closed (at
        their lower limit)."""
        t = np.eye(4)
        for joint in self.chain(link):
            value = (q or {}).get(joint.name, joint.limits[0])
            t = t @ joint.origin @ joint.motion(value)
        return t

    def has_geometry(self, link: str) -> bool:
        """Whether ``link`` has a visual or a collision element."""
        return any(self.links[link].find(tag) is not None for tag in GEOMETRY)

    def fixed_group(self, link: str) -> list[tuple[str, FloatArray]]:
        """``link`` and every link hanging from it through fixed joints only (one rigid piece:
        PartNet-Mobility may split a part into several links), each with its (4, 4) pose in
        ``link``'s frame; ``link`` first."""
        out, todo = [], [(link, np.eye(4))]
        while todo:
            name, t = todo.pop(0)
            out.append((name, t))
            todo += [(j.child, t @ j.origin) for j in self.children(name) if j.type == "fixed"]
        return out

    # ------------------------------------------------------------------ editing
    def reverse(self, name: str) -> None:
        """Negate joint ``name``'s axis and limits: its upper limit becomes the closed state.

        Raises:
            UrdfError: no such joint, or it is not revolute or prismatic.
        """
        joint = self.joint_named(name)
        if joint.type not in ("revolute", "prismatic"):
            raise UrdfError(f"{self.path}: joint {name!r} is {joint.type}; only revolute and prismatic ones reverse")
        elem = self._elems[name]
        axis = elem.find("axis")
        if axis is None:
            axis = ET.SubElement(elem, "axis")
        axis.set("xyz", " ".join(f"{v:.17g}" for v in -joint.axis))
        self._write_limits(elem, -joint.limits[1], -joint.limits[0])

    def set_limits(self, name: str, lower: float, upper: float) -> None:
        """Give joint ``name`` the range [``lower``, ``upper``]; a continuous one becomes revolute.

        Raises:
            UrdfError: no such joint, it is not movable, or ``lower`` > ``upper``.
        """
        joint = self.joint_named(name)
        if joint.type not in MOVABLE:
            raise UrdfError(f"{self.path}: joint {name!r} is {joint.type}; only movable joints take limits")
        if not lower <= upper:
            raise UrdfError(f"{self.path}: joint {name!r}: limits [{lower}, {upper}] need lower <= upper")
        elem = self._elems[name]
        if joint.type == "continuous":
            elem.set("type", "revolute")
        self._write_limits(elem, lower, upper)

    def _write_limits(self, elem: ET.Element, lower: float, upper: float) -> None:
        """Set a joint element's ``<limit>`` (made if absent) and reread the joints."""
        limit = elem.find("limit")
        if limit is None:
            limit = ET.SubElement(elem, "limit")
        limit.set("lower", f"{lower:.17g}")
        limit.set("upper", f"{upper:.17g}")
        self._read_joints()

    def _move_into(self, source: str, target: str, t: FloatArray) -> None:
        """Move ``source``'s geometry into ``target``; ``t`` is source's frame in target's."""
        for elem in [e for e in self.links[source] if e.tag in GEOMETRY]:
            _set_origin(elem, t @ _origin(elem, f"{self.path}: link {source!r} {elem.tag}"))
            self.links[source].remove(elem)
            self.links[target].append(elem)

    def _drop(self, link: str) -> None:
        joint = self.joints.get(link)
        if joint is not None:
            self.robot.remove(self._elems[joint.name])
        self.robot.remove(self.links.pop(link))

    def merge(self, link: str) -> None:
        """Weld ``link`` to its parent at its closed state (a fixed link as it stands).

        Raises:
            UrdfError: ``link`` is the root or hangs on a joint type that has no closed state.
        """
        joint = self.joints.get(link)
        if joint is None:
            raise UrdfError(f"{self.path}: link {link!r} is the root; it cannot be merged into a parent")
        if joint.type not in (*MOVABLE, "fixed"):
            raise UrdfError(f"{self.path}: link {link!r} hangs on a {joint.type} joint; it cannot be held closed")
        t = joint.origin @ joint.motion(joint.limits[0])
        self._move_into(link, joint.parent, t)
        for child in self.children(link):
            elem = self._elems[child.name]
            _set_origin(elem, t @ child.origin)
            parent = elem.find("parent")
            assert parent is not None
            parent.set("link", joint.parent)
        self._drop(link)
        self._read_joints()

    def reroot(self, link: str) -> FloatArray:
        """Make ``link`` the root: remove the links above it, hanging their other children (and
        moving any geometry they have) onto ``link``.

        Returns:
            (4, 4) pose of ``link`` in the old root frame.

        Raises:
            UrdfError: a joint between the root and ``link`` is not fixed.
        """
        chain = self.chain(link)
        for joint in chain:
            if joint.type != "fixed":
                raise UrdfError(
                    f"{self.path}: the root part's link {link!r} hangs from {self.root!r} through the "
                    f"{joint.type} joint {joint.name!r}; the root part must be the URDF's root link or hang "
                    "from it on fixed joints only"
                )
        t_link = self.pose(link)
        inv = invert_pose(t_link)
        above = [j.parent for j in chain]
        for name in above:
            t_above = inv @ self.pose(name)
            self._move_into(name, link, t_above)
            for child in self.children(name):
                if child.child in above or child.child == link:
                    continue
                elem = self._elems[child.name]
                _set_origin(elem, t_above @ child.origin)
                parent = elem.find("parent")
                assert parent is not None
                parent.set("link", link)
        self._read_joints()
        for name in above:
            self._drop(name)
        if chain:
            self.robot.remove(self._elems[chain[-1].name])
        self._read_joints()
        return t_link

    def absolute_copy(self, mesh_dir: Path) -> ET.Element:
        """A copy of the ``<robot>`` element with every mesh path absolute (from ``mesh_dir``)."""
        robot = copy.deepcopy(self.robot)
        for mesh in robot.iter("mesh"):
            name = mesh.get("filename")
            if name:
                mesh.set("filename", str((mesh_dir / name.removeprefix("package://")).resolve()))
        return robot

    def write(self, path: Path, mesh_dir: Path) -> None:
        """Save the tree to ``path``, every mesh path made absolute (relative to ``mesh_dir``)."""
        path.parent.mkdir(parents=True, exist_ok=True)
        ET.ElementTree(self.absolute_copy(mesh_dir)).write(path, encoding="unicode", xml_declaration=True)
