"""A robot's kinematics through Pinocchio: loading, locked joints, frames and their jets.

The only module that imports ``pinocchio`` (the ``robots`` extra).  A model comes from
example-robot-data by name (``robot.model``) or from a URDF file (``robot.urdf``); joints
listed in ``robot.locked`` are held at their values (``pin.buildReducedModel``).  Every
remaining joint must have one coordinate (revolute or prismatic): the state is the joint
values, named by the joints.

:meth:`Kinematics.frames` evaluates, at a batch of configurations, the world placement of
each frame asked for, its LOCAL_WORLD_ALIGNED Jacobian and (``order`` 1) its kinematic
Hessian H[:, i, a] = dJ[:, i]/dq_a.  Measured pitfall of pin 4.1's Python binding: the
(6, nv, nv) Hessian it returns is C-ordered but holds column-major data, so it is read
with ``ravel().reshape(shape, order="F")`` (then it matches finite differences to 1e-10;
``tests/test_robots.py``).
"""

from __future__ import annotations

import functools
import importlib.util
import os
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from motionsketch_cli.backends.pinocchio.jointtree import JointTree

#: Up to this many configurations are placed by Pinocchio one at a time (66 us each for the
#: Panda), more by :meth:`JointTree.place` at once (0.23 ms for 1, 0.9 ms for 250).
FEW = 3
#: Batches of at least this many points go to Pinocchio's batched dynamics in one call
#: (:meth:`Kinematics._batched`); fewer, one call a point (the batch's fixed cost).
BATCHED = 8
#: What to install for robot problems.
INSTALL = "pip install 'motionsketch[robots]' (pin, example-robot-data)"


def available() -> bool:
    """Whether Pinocchio and example-robot-data can be imported (the ``robots`` extra)."""
    return all(importlib.util.find_spec(name) is not None
               for name in ("pinocchio", "example_robot_data"))


def load_model(name: str | None, urdf: Path | None) -> Any:
    """The full Pinocchio model of an example-robot-data ``name`` or a ``urdf`` file.

    Raises ValueError (with the known names) for an unknown name, OSError or
    ValueError for a URDF that cannot be read."""
    import pinocchio as pin

    if urdf is not None:
        return pin.buildModelFromUrdf(str(urdf))
    return pin.Model(_named_model(name))  # a copy: a problem adds frames, sets limits


def model_from_xml(text: str) -> Any:
    """The full Pinocchio model of a URDF's ``text`` (checked by :func:`urdf.check` first).

    urdfdom explains what it refuses on the process's stderr, in lines of its own before
    motionsketch's one line: file descriptor 2 is sent to a temporary file while it reads,
    and the first of its lines joins the ValueError raised."""
    import tempfile

    import pinocchio as pin

    with tempfile.TemporaryFile() as said:
        sys.stderr.flush()
        saved = os.dup(2)
        try:
            os.dup2(said.fileno(), 2)
            try:
                return pin.buildModelFromXML(text)
            except (ValueError, RuntimeError) as exc:
                said.seek(0)
                words = said.read(4096).decode("utf-8", "replace").split("\n")
                first = next((w.strip().removeprefix("Error:").strip() for w in words
                              if w.strip()), "")
                raise ValueError(f"{exc}{f' ({first})' if first else ''}") from None
        finally:
            os.dup2(saved, 2)
            os.close(saved)


@functools.lru_cache(maxsize=8)
def _named_model(name: str) -> Any:
    """An example-robot-data robot's kinematic model from its URDF alone (its loader's
    ``load`` also builds the collision and visual meshes: 0.8 s for the Panda, against
    0.05 s), kept per process and never modified: :func:`load_model` hands out copies."""
    import example_robot_data as erd
    import example_robot_data.robots_loader as loaders
    import pinocchio as pin

    loader = getattr(loaders, "ROBOTS", {}).get(name)
    if loader is None:
        raise ValueError(f"example-robot-data has no robot `{name}`; it has "
                         f"{', '.join(sorted(getattr(loaders, 'ROBOTS', {}))[:12])}, ...")
    try:
        relative = os.path.join(loader.path, loader.urdf_subpath, loader.urdf_filename)
        root = loader.model_path or loaders.getModelPath(relative)
        joint = pin.JointModelFreeFlyer() if loader.free_flyer else None
        path = os.path.join(root, relative)
        return pin.buildModelFromUrdf(path, joint) if joint else pin.buildModelFromUrdf(path)
    except Exception:  # noqa: BLE001 -- an SDF robot or another loader layout: its own load
        return erd.load(name).model


def named_srdf(name: str) -> tuple[str, str] | None:
    """(path, text) of the SRDF that example-robot-data ships beside the robot ``name``'s
    URDF (its loader's ``srdf_subpath``/``srdf_filename``), or None where it ships none."""
    import example_robot_data.robots_loader as loaders

    loader = getattr(loaders, "ROBOTS", {}).get(name)
    subpath, filename = (getattr(loader, "srdf_subpath", None),
                         getattr(loader, "srdf_filename", None))
    if loader is None or not subpath or not filename:
        return None
    try:
        relative = os.path.join(loader.path, subpath, filename)
        path = os.path.join(loader.model_path or loaders.getModelPath(relative), relative)
        return path, Path(path).read_text(encoding="utf-8")
    except (OSError, ValueError, UnicodeDecodeError, AttributeError):
        return None


@functools.lru_cache(maxsize=8)
def _strictly_lower(n: int) -> tuple[np.ndarray, np.ndarray]:
    """The (rows, columns) of an n x n matrix's strictly lower triangle (np.tril_indices:
    75 us a call, and the followed path's integration evaluates one point at a time)."""
    rows, cols = np.tril_indices(n, -1)
    rows.flags.writeable = cols.flags.writeable = False
    return rows, cols


@dataclass
class Kinematics:
    """A reduced Pinocchio model (locked joints removed) and the data to evaluate it."""

    model: Any
    data: Any
    joint_names: tuple[str, ...]
    lower: np.ndarray
    upper: np.ndarray
    #: The joints' placements of the last configurations asked (:meth:`joint_placements`):
    #: a body's obstacles are one frame obstacle per sphere radius and shape, all evaluated
    #: on the same dense path.
    _placements: dict = field(default_factory=dict, repr=False, compare=False)
    #: Pinocchio's pool of one model and data for its batched calls (:meth:`_batched`).
    _pool: Any = field(default=None, repr=False, compare=False)

    @property
    def velocity(self) -> np.ndarray:
        """The joints' velocity limits from the URDF (0 where it gives none)."""
        return np.array(self.model.velocityLimit, dtype=float)

    @property
    def effort(self) -> np.ndarray:
        """The joints' effort (torque or force) limits from the URDF (0 where it gives none
        or gives 0, as PHLAME's Digit does for its passive joints)."""
        return np.array(self.model.effortLimit, dtype=float)

    @classmethod
    def build(cls, full: Any, locked: dict[str, float]) -> Kinematics:
        import pinocchio as pin

        reference = pin.neutral(full)
        ids = []
        for name, value in locked.items():
            j = full.getJointId(name)
            reference[full.joints[j].idx_q] = value
            ids.append(j)
        model = pin.buildReducedModel(full, ids, reference) if ids else full
        names = tuple(model.names[j] for j in range(1, model.njoints))
        bad = [names[j - 1] for j in range(1, model.njoints) if model.joints[j].nq != 1
               or model.joints[j].nv != 1]
        if bad:
            raise ValueError(f"joint(s) {', '.join(bad)} have more than one coordinate; "
                             "only revolute and prismatic joints are supported (lock them)")
        lower = np.array(model.lowerPositionLimit, dtype=float)
        upper = np.array(model.upperPositionLimit, dtype=float)
        free = lower >= upper  # a continuous joint: its URDF gives no limits (0, 0)
        lower[free], upper[free] = -np.inf, np.inf
        return cls(model, model.createData(), names, lower, upper)

    def has_frame(self, name: str) -> bool:
        return bool(self.model.existFrame(name))

    def neutral(self) -> np.ndarray:
        """The model's neutral configuration (``pin.neutral``: zeros for revolute and
        prismatic joints), each joint whose neutral value is not strictly inside its limits
        moved to their middle (the Panda's elbow, whose limits exclude 0: a stretched arm
        on a limit is a poor start for an IK); the seed of a pose's IK without ``seed``."""
        import pinocchio as pin

        q = np.array(pin.neutral(self.model), dtype=float)
        outside = ~((self.lower < q) & (q < self.upper))
        q[outside] = ((self.lower + self.upper) / 2)[outside]
        return q

    def frames(self, X: np.ndarray, names: tuple[str, ...], order: int = 0
               ) -> dict[str, tuple[np.ndarray, ...]]:
        """{frame: (p (B, 3), R (B, 3, 3), J (B, 6, n)[, H (B, 6, n, n)])} at the B
        configurations ``X`` (B, n), world coordinates (LOCAL_WORLD_ALIGNED)."""
        T, J, H = self._evaluate(X, names, order)
        p, R = T[:, :, :3, 3], T[:, :, :3, :3]
        return {name: (p[f], R[f], J[f]) + ((H[f],) if order else ())
                for f, name in enumerate(names)}

    def origins(self, X: np.ndarray, names: tuple[str, ...]) -> np.ndarray:
        """The world positions of the frames ``names`` at the B configurations ``X`` (B, n),
        shape (len(names), B, 3): the placements alone (``framesForwardKinematics``, no
        Jacobian; a tenth of :meth:`frames`' time), for sampling and dense checks."""

        X = np.asarray(X, dtype=float).reshape(-1, self.model.nq)
        # each frame is its joint's placement applied to a fixed point: only the joints are
        # placed per configuration
        parents, local = self._frame_points(tuple(names))
        R, t = self.joint_placements(X)
        return (np.einsum("bfij,fj->fbi", R[:, parents], local)
                + t[:, parents].transpose(1, 0, 2))

    def skeleton(self, x: np.ndarray) -> tuple[tuple[str, ...], np.ndarray, np.ndarray]:
        """The joints' names, parents (-1: the world) and world positions (N, J, 3) along
        the joint curve x (N, >= nq: a state's velocities after them are left out; NaN
        where x is not finite)."""
        x = np.asarray(x, dtype=float)[:, :self.model.nq]
        out = np.full((len(x), self.model.njoints - 1, 3), np.nan)
        ok = np.isfinite(x).all(axis=-1)
        if ok.any():
            out[ok] = self.joint_placements(np.ascontiguousarray(x[ok]))[1][:, 1:]
        parents = np.array([self.model.parents[j] - 1 for j in range(1, self.model.njoints)],
                           dtype=np.int64)
        return self.joint_names, parents, out

    def joint_placements(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Every joint's world rotation and translation at the configurations ``X`` (B, nq):
        (B, njoints, 3, 3), (B, njoints, 3), remembered for the last few batches."""
        import pinocchio as pin

        key = (X.shape, X.tobytes())
        hit = self._placements.get(key)
        if hit is not None:
            return hit
        model, data = self.model, self.data
        if self.tree is not None and len(X) > FEW:
            R, t = self.tree.place(X)
        else:  # few, or a joint the tree does not know: Pinocchio's, a configuration a call
            R = np.empty((len(X), model.njoints, 3, 3))
            t = np.empty((len(X), model.njoints, 3))
            for b in range(len(X)):
                pin.forwardKinematics(model, data, X[b])
                for j in range(model.njoints):
                    R[b, j], t[b, j] = data.oMi[j].rotation, data.oMi[j].translation
        if len(self._placements) >= 4:
            self._placements.pop(next(iter(self._placements)))
        self._placements[key] = (R, t)
        return R, t

    def link_joint(self, link: str) -> int:
        """The joint that carries the body ``link`` (0: the world) in this (reduced) model."""
        import pinocchio as pin

        return int(self.model.frames[self.model.getFrameId(link, pin.BODY)].parentJoint)

    def parent_joint(self, joint: int) -> int:
        """The parent of ``joint`` in the kinematic tree (0 for the world's children)."""
        return int(self.model.parents[joint]) if joint else 0

    def placements(self, X: np.ndarray, names: tuple[str, ...]
                   ) -> tuple[np.ndarray, np.ndarray]:
        """The frames' placements [R p; 0 1] (F, B, 4, 4) and LOCAL_WORLD_ALIGNED Jacobians
        (F, B, 6, n) at the B configurations ``X``, frames in the order of ``names`` (the
        native code's inputs: :mod:`backends.pinocchio.native`)."""
        return self._evaluate(X, names, 0)[:2]

    @functools.cached_property
    def tree(self) -> JointTree | None:
        """The joint tree's numbers for :meth:`joint_placements` (None: a joint of a kind
        :mod:`jointtree` does not place)."""
        return JointTree.of(self.model)

    def _frame_points(self, names: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray]:
        """(each frame's joint, its fixed point in that joint's frame), once per names."""
        known = self.__dict__.setdefault("_points", {})
        if names not in known:
            frames = [self.model.frames[i] for i in self.frame_ids(names)]
            known[names] = (np.array([int(f.parentJoint) for f in frames], dtype=np.intp),
                            np.array([f.placement.translation for f in frames]).reshape(-1, 3))
        return known[names]

    def frame_ids(self, names: tuple[str, ...]) -> tuple[int, ...]:
        """The frames' ids in the model (``nframes`` for a name it lacks), looked up once per
        tuple of names: where several frames share a name (a joint and its link, as on
        PHLAME's Digit, where Pinocchio's lookup by name alone raises), the link's body
        frame."""
        known = self.__dict__.setdefault("_ids", {})
        if names not in known:
            known[names] = tuple(self._frame_id(name) for name in names)
        return known[names]

    def _frame_id(self, name: str) -> int:
        try:
            return int(self.model.getFrameId(name))
        except ValueError:  # "Several frames match the filter"
            import pinocchio as pin

            return int(self.model.getFrameId(name, pin.BODY))

    def _evaluate(self, X: np.ndarray, names: tuple[str, ...], order: int
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        import pinocchio as pin

        model, data = self.model, self.data
        X = np.asarray(X, dtype=float).reshape(-1, model.nq)
        B, n = X.shape
        ids = self.frame_ids(tuple(names))
        T = np.empty((len(ids), B, 4, 4))  # the placements, [R p; 0 1]
        J = np.empty((len(ids), B, 6, n))
        H = np.empty((len(ids), B, 6, n, n)) if order else None
        frame = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        for b in range(B):
            pin.computeJointJacobians(model, data, X[b])
            if order:
                pin.computeJointKinematicHessians(model, data)
            for f, fid in enumerate(ids):
                # only the frames asked for are placed (the Panda has 26)
                T[f, b] = pin.updateFramePlacement(model, data, fid).homogeneous
                J[f, b] = pin.getFrameJacobian(model, data, fid, frame)
                if order:
                    h = pin.getFrameKinematicHessian(model, data, fid, frame)
                    H[f, b] = h.ravel().reshape(h.shape, order="F")  # the layout fix
        return T, J, H

    def mass_jets(self, q: np.ndarray, order: int) -> tuple[np.ndarray, ...]:
        """M(q) at every configuration of q (..., nv) and with ``order`` its derivatives dM
        (..., a, i, j) = dM_ij/dq_a: ``crba``, and dM/dq_a = C(q, e_a) + C(q, e_a)^T with C
        the Coriolis matrix of ``computeCoriolisMatrix`` (Christoffel's, for which
        Mdot = C + C^T: exact, the same numbers to rounding as ``computeRNEADerivatives`` at
        v = 0 and a = e_j minus the gravity's, in 0.7 of its time on the Kinova); q alone: a
        change of the velocities asks for none of it again."""
        import pinocchio as pin

        model, data = self.model, self.data
        nv = model.nv
        Q = np.asarray(q, dtype=float).reshape(-1, nv)
        B = len(Q)
        M = np.empty((B, nv, nv))
        dM = np.empty((B, nv, nv, nv)) if order else None
        eye = np.eye(nv)
        for b in range(B):
            M[b] = pin.crba(model, data, Q[b])  # its upper triangle (mirrored below)
            if order:
                for a in range(nv):
                    dM[b, a] = pin.computeCoriolisMatrix(model, data, Q[b], eye[a])
        if order:
            dM += np.swapaxes(dM, -1, -2)  # C(q, e_a) + C(q, e_a)^T
        # crba fills the upper triangle: mirror it, for all points at once (np.triu per point
        # was 40 % of a double pendulum's solve)
        rows, cols = _strictly_lower(nv)
        M[:, rows, cols] = M[:, cols, rows]
        batch = np.shape(q)[:-1]
        out = (M.reshape(batch + (nv, nv)),)
        return out if not order else (*out, dM.reshape(batch + (nv, nv, nv)))

    def forward(self, x: np.ndarray, tau: np.ndarray, order: int) -> tuple[np.ndarray, ...]:
        """The forward dynamics at every point of x (..., 2 nv) = (q, v) under the joint
        torques tau (..., nv): (the acceleration aba(q, v, tau),) and with ``order`` also
        its derivatives in q and in v and M^-1 (its derivative in tau), each (..., nv, nv):
        ``aba``, or ``computeABADerivatives`` (exact, one call a point)."""
        import pinocchio as pin

        if not order:
            return (self._batched("abaInParallel", pin.aba, x, tau),)
        return self._dynamics(pin.aba, pin.computeABADerivatives, "ddq", x, tau, order)

    def inverse(self, x: np.ndarray, a: np.ndarray, order: int) -> tuple[np.ndarray, ...]:
        """The inverse dynamics at every point of x (..., 2 nv) = (q, v) with the joint
        accelerations a (..., nv): (the torques tau = rnea(q, v, a) = M a + C v + g,) and
        with ``order`` also d tau/dq, d tau/dv and M = d tau/da, each (..., nv, nv):
        ``rnea``, or ``computeRNEADerivatives`` (exact, one call a point)."""
        import pinocchio as pin

        if not order:
            return (self._batched("rneaInParallel", pin.rnea, x, a),)
        return self._dynamics(pin.rnea, pin.computeRNEADerivatives, "tau", x, a, order)

    def _batched(self, name: str, value: Any, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """``value(model, data, q, v, y)`` at every point of x (..., 2 nv) and y (..., nv) in
        one call of Pinocchio's ``name`` (``abaInParallel``, ``rneaInParallel``: the batch as
        the columns of (nv, B) matrices, one thread; the same numbers as the loop over
        points to rounding, in a third to a half of its time on PHLAME's chains and the
        Kinova), or by that loop where this Pinocchio has none."""
        import pinocchio as pin

        batch = np.shape(x)[:-1]
        nv = self.model.nv
        X = np.asarray(x, dtype=float).reshape(-1, 2 * nv)
        Y = np.broadcast_to(np.asarray(y, dtype=float), batch + (nv,)).reshape(-1, nv)
        parallel = getattr(pin, name, None)
        if parallel is None or len(X) < BATCHED:
            return self._dynamics(value, None, "", x, y, 0)[0]
        if self._pool is None:
            self._pool = pin.ModelPool(self.model, 1)
        out = np.empty((nv, len(X)), order="F")
        parallel(1, self._pool, np.asfortranarray(X[:, :nv].T), np.asfortranarray(X[:, nv:].T),
                 np.asfortranarray(Y.T), out)
        return out.T.reshape(batch + (nv,))

    def _dynamics(self, value: Any, derivatives: Any, result: str, x: np.ndarray,
                  y: np.ndarray, order: int) -> tuple[np.ndarray, ...]:
        """``value(model, data, q, v, y)`` at every point of x (..., 2 nv) and y (..., nv),
        or with ``order`` ``derivatives``'s three matrices beside it (the value left in
        ``data.<result>``), the third (M or M^-1, which may come as its upper triangle)
        mirrored, for all points at once."""
        model, data = self.model, self.data
        nv = model.nv
        batch = np.shape(x)[:-1]
        X = np.asarray(x, dtype=float).reshape(-1, 2 * nv)
        Y = np.broadcast_to(np.asarray(y, dtype=float), batch + (nv,)).reshape(-1, nv)
        B = len(X)
        out = np.empty((B, nv))
        if not order:
            for b in range(B):
                out[b] = value(model, data, X[b, :nv], X[b, nv:], Y[b])
            return (out.reshape(batch + (nv,)),)
        dq, dv, third = (np.empty((B, nv, nv)) for _ in range(3))
        for b in range(B):
            dq[b], dv[b], third[b] = derivatives(model, data, X[b, :nv], X[b, nv:], Y[b])
            out[b] = getattr(data, result)
        rows, cols = _strictly_lower(nv)
        third[:, rows, cols] = third[:, cols, rows]
        return (out.reshape(batch + (nv,)), *(a.reshape(batch + (nv, nv))
                                              for a in (dq, dv, third)))

    def positions(self, q: np.ndarray, names: tuple[str, ...]) -> np.ndarray:
        """The world positions of the frames ``names`` at joint values q (..., n), shape
        (len(names), ..., 3) (a frame-kept obstacle's clearance)."""
        q = np.asarray(q, dtype=float)
        p = self.origins(q.reshape(-1, q.shape[-1]), names)  # placements alone (no Jacobian)
        return p.reshape((len(names),) + q.shape[:-1] + (3,))

    def placement(self, q: np.ndarray, name: str) -> tuple[np.ndarray, np.ndarray]:
        """(p, R) of frame ``name`` at one configuration."""
        p, R, _ = self.frames(np.asarray(q, dtype=float)[None], (name,))[name]
        return p[0], R[0]
