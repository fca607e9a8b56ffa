"""One URDF for the whole robot, with every mesh a file path: what the physics engines load.

A robot may be described by two URDFs (a base and an arm attached at a frame of it), and URDFs
from ROS packages name meshes as ``package://NAME/path``. pinocchio resolves those through a
list of package folders; PyBullet and MuJoCo do not. :func:`assemble_urdf` writes one URDF in
which

- the arm's links and joints hang below the mount frame through a fixed joint
  ``wbmpc_arm_mount`` (placement ``mount_xyz``, ``mount_rpy``); arm links, joints and materials
  whose names clash with the base's, or are ``world`` (which MuJoCo's importer takes for its
  world body), are renamed ``arm/NAME``, as the pinocchio model renames their frames
  (:func:`wbmpc.model.robot.load_robot`), so both agree on every name;
- every mesh filename is an absolute path (``package://`` through :func:`package_search_dirs`,
  relative names against their own URDF's folder);
- visual elements are dropped (the engines simulate collision geometry; visual meshes are often
  COLLADA, which MuJoCo cannot read).

The file is written once per content to ``$XDG_CACHE_HOME/wbmpc/urdf/`` (atomic rename, so
parallel trials may race). A missing mesh is a :class:`~wbmpc.errors.RobotModelError` naming the
URDF, the mesh and the folders searched.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path

from typing import TYPE_CHECKING

from ..errors import RobotModelError

if TYPE_CHECKING:
    from .robot_spec import RobotSpec

__all__ = ["package_search_dirs", "resolve_mesh", "arm_urdf_path", "assemble_urdf",
           "urdf_mesh_files", "MOUNT_JOINT", "ARM_PREFIX"]

#: Name of the fixed joint that carries an attached arm.
MOUNT_JOINT = "wbmpc_arm_mount"
#: Prefix of arm names that clash with the base's.
ARM_PREFIX = "arm/"


def arm_urdf_path(spec: RobotSpec, spec_path: Path) -> Path | None:
    """The attached arm's URDF (None for a single-URDF robot)."""
    if spec.arm is None:
        return None
    urdf = spec.arm.urdf
    return (spec_path.parent / urdf).resolve() if isinstance(urdf, str) else urdf.resolve()


def package_search_dirs(spec: RobotSpec, spec_path: Path) -> list[Path]:
    """Folders in which ``package://NAME/...`` looks for ``NAME/``, in order.

    The spec's ``package_dirs`` (relative to the spec file), then the entries of
    ``ROS_PACKAGE_PATH`` (when set), then the share folder of every Python distribution a
    :class:`~wbmpc.model.robot_spec.PackageFile` of the spec names (example-robot-data installs
    its ROS package as ``cmeel.prefix/share/example-robot-data``).
    """
    dirs = [(spec_path.parent / d).resolve() for d in spec.package_dirs]
    dirs += [Path(p) for p in os.environ.get("ROS_PACKAGE_PATH", "").split(os.pathsep) if p]
    files = [spec.arm.urdf] if spec.arm is not None else []
    for file in files:
        if not isinstance(file, str):  # a PackageFile
            resolved = file.resolve()
            share = _share_dir(resolved, file.path)
            if share is not None:
                dirs.append(share.parent)
    unique: list[Path] = []
    for d in dirs:
        if d not in unique:
            unique.append(d)
    return unique


def _share_dir(resolved: Path, relative: str) -> Path | None:
    """The folder ``resolved`` minus the trailing ``relative`` path (the package's root)."""
    parts = Path(relative).parts
    root = resolved
    for _ in parts:
        root = root.parent
    return root if (root / relative).resolve() == resolved.resolve() else None


def resolve_mesh(filename: str, urdf: Path, search_dirs: list[Path]) -> Path:
    """The file a URDF mesh filename names.

    ``package://NAME/REST`` is ``DIR/NAME/REST`` for the first search folder DIR that has it;
    ``file://PATH`` is PATH; anything else is relative to the URDF's folder.

    Raises:
        RobotModelError: no such file (the message names the URDF, the mesh and where it looked).
    """
    if filename.startswith("package://"):
        rest = filename[len("package://"):]
        tried = [d / rest for d in search_dirs]
        for candidate in tried:
            if candidate.is_file():
                return candidate.resolve()
        package = rest.split("/", 1)[0]
        where = ", ".join(str(d) for d in search_dirs) or "no folders (set package_dirs)"
        raise RobotModelError(
            f"{urdf}: mesh {filename!r} not found: package {package!r} is in none of the "
            f"package folders searched ({where}); add its parent folder to package_dirs in "
            f"robot.yaml or to ROS_PACKAGE_PATH")
    path = Path(filename[len("file://"):]) if filename.startswith("file://") else Path(filename)
    if not path.is_absolute():
        path = urdf.parent / path
    if not path.is_file():
        raise RobotModelError(f"{urdf}: mesh {filename!r} not found (no file {path})")
    return path.resolve()


def _parse(urdf: Path) -> ET.Element:
    if not urdf.is_file():
        raise RobotModelError(f"URDF file not found: {urdf}")
    try:
        root = ET.parse(urdf).getroot()
    except ET.ParseError as err:
        raise RobotModelError(f"{urdf}: malformed XML: {err}") from err
    if root.tag != "robot":
        raise RobotModelError(f"{urdf}: the root element is <{root.tag}>, not <robot>")
    return root


def urdf_mesh_files(urdf: Path, search_dirs: list[Path], collision_only: bool = False) -> list[Path]:
    """Every mesh file a URDF names (collision meshes only if ``collision_only``), resolved.

    Raises:
        RobotModelError: a mesh cannot be found (see :func:`resolve_mesh`).
    """
    root = _parse(urdf)
    sections = root.iter("collision") if collision_only else [root]
    files: list[Path] = []
    for section in sections:
        for mesh in section.iter("mesh"):
            path = resolve_mesh(mesh.get("filename", ""), urdf, search_dirs)
            if path not in files:
                files.append(path)
    return files


def _resolve_meshes(root: ET.Element, urdf: Path, search_dirs: list[Path]) -> None:
    for link in root.findall("link"):
        for visual in link.findall("visual"):
            link.remove(visual)
    for mesh in root.iter("mesh"):
        mesh.set("filename", str(resolve_mesh(mesh.get("filename", ""), urdf, search_dirs)))


def _root_link(root: ET.Element, urdf: Path) -> str:
    links = [link.get("name") for link in root.findall("link")]
    children = {j.find("child").get("link") for j in root.findall("joint") if j.find("child") is not None}
    roots = [name for name in links if name not in children]
    if len(roots) != 1:
        raise RobotModelError(f"{urdf}: expected one root link, found {roots}")
    return roots[0]


def _mount_link(base: ET.Element, frame: str, urdf: Path) -> str:
    """The base link a mount frame names (a link, or the child link of a joint)."""
    if any(link.get("name") == frame for link in base.findall("link")):
        return frame
    for joint in base.findall("joint"):
        if joint.get("name") == frame and joint.get("type") == "fixed":
            return joint.find("child").get("link")
    names = ", ".join(link.get("name") for link in base.findall("link"))
    raise RobotModelError(f"{urdf}: arm.mount_frame {frame!r} is not a link of the base; links: {names}")


def _merge_arm(base: ET.Element, arm: ET.Element, spec: RobotSpec, base_urdf: Path,
               arm_urdf: Path) -> None:
    assert spec.arm is not None
    # "world" is reserved: MuJoCo's importer takes a link of that name for its world body
    taken = {e.get("name") for tag in ("link", "joint") for e in base.findall(tag)} | {"world"}
    materials = {e.get("name") for e in base.findall("material")}
    renamed: dict[str, str] = {}
    for tag in ("link", "joint"):
        for element in arm.findall(tag):
            name = element.get("name")
            if name in taken:
                renamed[name] = ARM_PREFIX + name
                element.set("name", renamed[name])
    for joint in arm.findall("joint"):
        for end in ("parent", "child"):
            ref = joint.find(end)
            if ref is not None and ref.get("link") in renamed:
                ref.set("link", renamed[ref.get("link")])
    for material in arm.iter("material"):
        if material.get("name") in materials:
            material.set("name", ARM_PREFIX + material.get("name"))
    arm_root = _root_link(arm, arm_urdf)
    mount = ET.SubElement(base, "joint", name=MOUNT_JOINT, type="fixed")
    ET.SubElement(mount, "parent", link=_mount_link(base, spec.arm.mount_frame, base_urdf))
    ET.SubElement(mount, "child", link=arm_root)
    ET.SubElement(mount, "origin", xyz=" ".join(repr(float(v)) for v in spec.arm.mount_xyz),
                  rpy=" ".join(repr(float(v)) for v in spec.arm.mount_rpy))
    for element in list(arm):
        if element.tag in ("link", "joint", "material"):
            base.append(element)


def assemble_urdf(spec: RobotSpec, spec_path: Path, extra: ET.Element | None = None) -> Path:
    """The robot as one URDF file (see the module docstring); ``extra`` is appended to its root
    (e.g. a ``<mujoco>`` compiler element). Returns the cached file's path.

    Raises:
        RobotModelError: a URDF is missing or malformed, a mesh cannot be found, or the arm's
            mount frame is not a link of the base.
    """
    base_urdf = (spec_path.parent / spec.urdf).resolve()
    search = package_search_dirs(spec, spec_path)
    base = _parse(base_urdf)
    _resolve_meshes(base, base_urdf, search)
    arm_urdf = arm_urdf_path(spec, spec_path)
    if arm_urdf is not None:
        arm = _parse(arm_urdf)
        _resolve_meshes(arm, arm_urdf, search)
        _merge_arm(base, arm, spec, base_urdf, arm_urdf)
    if extra is not None:
        base.insert(0, extra)
    text = ET.tostring(base, encoding="unicode")
    digest = hashlib.sha256(text.encode()).hexdigest()[:16]
    cache = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "wbmpc" / "urdf"
    target = cache / f"{spec.name}-{digest}.urdf"
    if not target.is_file():
        cache.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=cache, suffix=".urdf.tmp")
        with os.fdopen(fd, "w") as handle:
            handle.write('<?xml version="1.0"?>\n' + text)
        os.replace(tmp, target)
    return target
