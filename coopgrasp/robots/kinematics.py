"""Forward kinematics, task Jacobian and inverse kinematics of serial and closed-chain robots.

One interface for both: a closed chain is a tree (the URDF) plus closure equations (robot.yaml).
The passive joints follow from the closure, so every public function takes or returns actuated
joint angles only and never says which kind of robot it has.

Frames: positions and Jacobians are in the world frame (the robot's base pose applied); the
task axes (x, y, z, roll, pitch, yaw) are the axes of the robot's *base* frame, so a planar
robot's task plane is its own plane wherever its base is, or with `task_frame: world` the
world's (a rotated base needs no translating of the axes by hand). Units: m, rad.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from coopgrasp.config.schema import TASK_AXES
from coopgrasp.robots.model import RobotModel

if TYPE_CHECKING:
    from coopgrasp.robots.collision import Penetration, RobotCollision


class IkResult(NamedTuple):
    """Outcome of one IK solve. `ok` is False for an unreachable target, never a silent miss."""

    q: np.ndarray  # actuated joint angles (the best found, even when not ok)
    ok: bool  # converged within tolerance (task and closure)
    residual: float  # norm of the final task + closure error (m, rad)
    closure_residual_m: float  # norm of the closure error alone
    iterations: int  # Newton / DLS iterations used
    reason: str = ""  # why not ok
    collisions: tuple[Penetration, ...] = ()  # what a home in collision overlaps, deepest first


def _rpy_matrix(rpy: tuple[float, float, float]) -> np.ndarray:
    import pinocchio as pin

    return np.asarray(pin.rpy.rpyToMatrix(*rpy))


def _align(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotation taking unit vector a onto unit vector b."""
    v = np.cross(a, b)
    c = float(a @ b)
    if c < -1.0 + 1e-12:  # opposite: turn half a turn about any axis normal to a
        axis = np.cross(a, [1.0, 0.0, 0.0])
        if np.linalg.norm(axis) < 1e-6:
            axis = np.cross(a, [0.0, 1.0, 0.0])
        axis /= np.linalg.norm(axis)
        return 2.0 * np.outer(axis, axis) - np.eye(3)
    vx = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + vx + vx @ vx / (1.0 + c)


class Kinematics:
    """Kinematics of one robot at one base pose (world_T_base)."""

    def __init__(
        self,
        robot: RobotModel,
        base_position_m: tuple[float, float, float] = (0.0, 0.0, 0.0),
        base_rpy_rad: tuple[float, float, float] = (0.0, 0.0, 0.0),
    ) -> None:
        import pinocchio as pin

        self._pin = pin
        self.robot = robot
        self.model = robot.model
        self.data = robot.model.createData()
        self.base_p = np.asarray(base_position_m, float)
        self.base_R = _rpy_matrix(base_rpy_rad)
        self._base_rpy = tuple(base_rpy_rad)
        # gravity is given in the world; the model's world is the robot's base frame
        self.model.gravity.linear = self.base_R.T @ np.array([0.0, 0.0, -9.81])
        spec = robot.spec
        self.pos_rows = [TASK_AXES.index(a) for a in spec.task_axes if a in ("x", "y", "z")]
        self.rot_rows = [
            TASK_AXES.index(a) - 3 for a in spec.task_axes if a in ("roll", "pitch", "yaw")
        ]
        self.n_task = len(self.pos_rows) + len(self.rot_rows)
        # row selections as index arrays, computed once (numpy overhead dominates these sizes)
        self._pos_idx = np.array(self.pos_rows, dtype=int)
        self._rot_idx = np.array(self.rot_rows, dtype=int)
        self._jac_rows = np.array(self.pos_rows + [3 + r for r in self.rot_rows], dtype=int)
        # task axes of the world frame: errors and Jacobian rows turned by the base rotation
        # first (None: the base frame's, nothing to turn)
        self._world_R = self.base_R if spec.task_frame == "world" else None
        self._world_R6 = np.kron(np.eye(2), self.base_R) if self._world_R is not None else None
        self.closure_rows = sum(len(c.axes) for c in robot.closures)
        self._closure_axes = [
            (c.frame_a, c.frame_b, np.array(c.axes, dtype=int)) for c in robot.closures
        ]
        self._ee = robot.ee_frame
        self._err = np.zeros(self.n_task + self.closure_rows)  # IK buffers, reused every solve
        self._jac = np.zeros((self.n_task + self.closure_rows, robot.model.nv))
        self._eye = np.eye(len(self._err))  # of J J^T, for the damping (closure rows: a corner)
        self._base_RT = np.ascontiguousarray(self.base_R.T)  # world -> base, for IK targets
        self._llt = _llt_solver()
        # the configuration (bytes of q) at which self.data holds placements *and* joint
        # Jacobians: the last IK iteration leaves them at its solution, which is where the
        # next tick's solve starts, so it need not recompute them
        self._jacobians_at: bytes | None = None
        # what self._err was last computed for: (q bytes, target position, target rotation)
        self._err_for: tuple[bytes, np.ndarray, np.ndarray | None] | None = None
        self.act = robot.actuated
        self.pas = robot.passive
        self._pas_lower, self._pas_upper = robot.lower[self.pas], robot.upper[self.pas]
        self.tol = spec.ik_tolerance_m
        self.max_iter = spec.ik_max_iterations
        self.q = robot.seed.copy()  # full configuration: the warm start of every solve
        self.home_q = robot.home.copy()  # full home configuration (closure solved)
        if self.closure_rows:
            self.q[self.act] = robot.home[self.act]
            self.home_q, _ = self._close(self.q)
        self.q = self.home_q.copy()

    def solver(self) -> Kinematics:
        """A Kinematics of the same robot and base pose with its own solver state (Pinocchio
        data, warm start, buffers): what a motion controller owns, so that nobody else's FK
        moves its IK's starting point."""
        return Kinematics(self.robot, tuple(self.base_p), self._base_rpy)

    # --- low level (full q, base frame) -----------------------------------------------------

    @property
    def n_actuated(self) -> int:
        """Number of actuated joints."""
        return len(self.act)

    def _placements(self, q: np.ndarray) -> None:
        """Joint placements at q (frame placements are left to their readers)."""
        self._pin.forwardKinematics(self.model, self.data, q)
        self._jacobians_at = None  # placements moved away from the stored Jacobians

    def _jacobians(self, q: np.ndarray) -> None:
        """Joint placements and Jacobians at q (frame placements are left to their readers)."""
        self._pin.computeJointJacobians(self.model, self.data, q)
        self._jacobians_at = q.tobytes()

    def _closure_error(self) -> np.ndarray:
        """frame_a - frame_b along the closure axes, at the stored joint placements."""
        m, d, place = self.model, self.data, self._pin.updateFramePlacement
        if len(self._closure_axes) == 1:  # the common case, without list building
            ((fa, fb, axes),) = self._closure_axes
            return (place(m, d, fa).translation - place(m, d, fb).translation)[axes]
        return np.concatenate(
            [
                (place(m, d, fa).translation - place(m, d, fb).translation)[axes]
                for fa, fb, axes in self._closure_axes
            ]
        )

    def _closure_jacobian(self) -> np.ndarray:
        """d(frame_a - frame_b)/dq of the closure axes, from the stored joint Jacobians."""
        pin = self._pin
        get, frame = pin.getFrameJacobian, pin.LOCAL_WORLD_ALIGNED
        rows = [
            (get(self.model, self.data, fa, frame) - get(self.model, self.data, fb, frame))[axes]
            for fa, fb, axes in self._closure_axes
        ]
        if len(rows) == 1:
            return rows[0]
        return np.vstack(rows) if rows else np.zeros((0, self.model.nv))

    def _dls(self, jac: np.ndarray, err: np.ndarray, residual: float) -> np.ndarray:
        """The damped least-squares step J^T (J J^T + lambda^2 I)^-1 err: Gauss-Newton away from
        singularities, bounded at them; lambda shrinks with the residual."""
        jjt = jac @ jac.T
        jjt += (1e-12 + 1e-6 * residual * residual) * self._eye[: len(err), : len(err)]
        return jac.T @ self._llt(jjt, err)

    def _close(self, q: np.ndarray) -> tuple[np.ndarray, float]:
        """Solve the closure for the passive joints, actuated fixed (Newton): (q, residual).

        Leaves the joint placements at the returned q."""
        q = q.copy()
        pas, lower, upper = self.pas, self._pas_lower, self._pas_upper
        for _ in range(self.max_iter):
            # placements first: a warm start is usually closed already, and the joint
            # Jacobians cost more than the check
            self._placements(q)
            err = self._closure_error()
            norm = math.sqrt(err.dot(err))
            if norm < self.tol:
                return q, norm
            self._jacobians(q)
            step = self._dls(self._closure_jacobian()[:, pas], -err, norm)
            q[pas] = np.minimum(np.maximum(q[pas] + step, lower), upper)
        self._placements(q)
        err = self._closure_error()
        return q, math.sqrt(err.dot(err))

    def _task_jacobian_full(self) -> np.ndarray:
        pin = self._pin
        j = pin.getFrameJacobian(self.model, self.data, self._ee, pin.LOCAL_WORLD_ALIGNED)
        if self._world_R6 is not None:
            return (self._world_R6 @ j)[self._jac_rows]
        return j[self._jac_rows]

    # --- public (actuated q, world frame) ---------------------------------------------------

    def full_q(self, q_act: np.ndarray) -> tuple[np.ndarray, float]:
        """All joint angles for these actuated angles (closure solved), and the closure residual."""
        q = self.q.copy()
        q[self.act] = q_act
        if self.closure_rows:
            q, residual = self._close(q)
            return q, residual
        return q, 0.0

    def frame_pose(
        self, q_act: np.ndarray, frame: str | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """World position (m) and rotation of a frame (default: the end effector)."""
        q, _ = self.full_q(q_act)
        self.q = q
        if not self.closure_rows:  # the closure solve leaves the placements at q already
            self._placements(q)
        fid = self._ee if frame is None else self.model.getFrameId(frame)
        oMf = self._pin.updateFramePlacement(self.model, self.data, fid)
        return self.base_p + self.base_R @ oMf.translation, self.base_R @ oMf.rotation

    def fk(self, q_act: np.ndarray) -> np.ndarray:
        """World position of the end-effector frame (m)."""
        return self.frame_pose(q_act)[0]

    def jacobian(self, q_act: np.ndarray) -> np.ndarray:
        """Task Jacobian d(task)/d(q_act), task axes of the base frame (n_task x n_actuated).

        For a closed chain the passive joints are eliminated through the closure:
        dq_p = -J_cp^+ J_ca dq_a.
        """
        q, _ = self.full_q(q_act)
        self._jacobians(q)
        jt = self._task_jacobian_full()
        if not self.closure_rows:
            return jt[:, self.act]
        jc = self._closure_jacobian()
        dpas = -np.linalg.pinv(jc[:, self.pas]) @ jc[:, self.act]
        return jt[:, self.act] + jt[:, self.pas] @ dpas

    def gravity_torque(self, q_act: np.ndarray) -> np.ndarray:
        """Actuated joint torques (N*m) that hold the robot against gravity at q_act.

        For a closed chain the passive joints' gravity torques map onto the actuated ones
        through the closure (virtual work): tau_a = g_a + (dq_p/dq_a)^T g_p.
        """
        q, _ = self.full_q(q_act)
        self._jacobians(q)
        g = np.asarray(self._pin.computeGeneralizedGravity(self.model, self.data, q))
        if not self.closure_rows:
            return g[self.act]
        jc = self._closure_jacobian()
        dpas = -np.linalg.pinv(jc[:, self.pas]) @ jc[:, self.act]
        return g[self.act] + dpas.T @ g[self.pas]

    def joint_inertia(self, q_act: np.ndarray) -> np.ndarray:
        """Joint-space inertia of the actuated joints at q_act (Pinocchio's CRBA; kg*m^2, kg).

        A closed chain's passive joints are eliminated through the closure: M_a = T^T M T with
        T = [I; dq_p/dq_a]."""
        q, _ = self.full_q(q_act)
        mass = np.asarray(self._pin.crba(self.model, self.data, q))
        mass = np.triu(mass) + np.triu(mass, 1).T  # crba fills the upper triangle
        if not self.closure_rows:
            return mass[np.ix_(self.act, self.act)]
        self._jacobians(q)
        jc = self._closure_jacobian()
        t = np.zeros((self.model.nv, len(self.act)))
        t[self.act, np.arange(len(self.act))] = 1.0
        t[self.pas] = -np.linalg.pinv(jc[:, self.pas]) @ jc[:, self.act]
        return t.T @ mass @ t

    def _solve_far(
        self,
        q: np.ndarray,
        target: np.ndarray,
        R: np.ndarray | None,
        tip_world_m: np.ndarray,
        iterations: int,
    ) -> IkResult:
        """IK from far away: bounded, well-damped steps (the tracking IK's Gauss-Newton would
        overshoot across the joint range), then the tracking IK polishes."""
        lower, upper = self.robot.lower, self.robot.upper
        lo, hi = np.maximum(lower, -np.pi), np.minimum(upper, np.pi)
        middle, span = (lo + hi) / 2, np.maximum(hi - lo, 1e-6)
        for _ in range(iterations):
            self._jacobians(q)
            residual = self._residual(target, R)
            if residual < self.tol:
                break
            self._fill_jacobian()
            jac, err = self._jac, self._err
            step = jac.T @ np.linalg.solve(jac @ jac.T + 1e-3 * self._eye, err)
            # a redundant robot's spare motion pulls towards the middle of the joint ranges
            # (in the task's null space), so home keeps its distance to every limit
            null = np.eye(len(q)) - np.linalg.pinv(jac) @ jac
            step += null @ (0.1 * (middle - q) / span**2 * span.min() ** 2)
            norm = float(np.linalg.norm(step))
            if norm > 0.2:
                step *= 0.2 / norm
            q = np.minimum(np.maximum(q + step, lower), upper)
        self.q = q
        self._err_for = None
        return self.ik(tip_world_m, R, q[self.act])

    def solve_home(
        self,
        tip_world_m: np.ndarray,
        approach_world: np.ndarray,
        iterations: int = 300,
        starts: int = 30,
        collision: RobotCollision | None = None,
    ) -> IkResult:
        """Make home the configuration whose tip centre is at `tip_world_m` (world, m) with the
        tool axis along the approach (if the task has orientation axes); on success the robot
        model's home changes too (every solver made from it afterwards starts there).

        IK from the working mode and from 29 further fixed starts (the same home every run);
        of the solutions that reach, those clear of the scene (`collision`: the floor, the
        object, the other robots, the robot's own links) count, and of those the one nearest
        the joints robot.yaml declares in `working_mode` (or else `home`), or with neither the
        one farthest from the joint limits. A result that is not ok says why: the residual and
        the limits it ends on, or what every solution that reached collides with."""
        tip = np.asarray(tip_world_m, float)
        # the orientation nearest the working mode's with the tool axis along the approach
        R = self.orientation_for(approach_world, self.robot.seed) if self.rot_rows else None
        target = self._base_RT @ (tip - self.base_p)
        lower, upper = self.robot.lower, self.robot.upper
        rng = np.random.default_rng(0)
        lo, hi = np.maximum(lower, -np.pi), np.minimum(upper, np.pi)
        reached: list[tuple[IkResult, np.ndarray, list]] = []  # (result, full q, collisions)
        nearest: IkResult | None = None  # of those that did not reach, the tip nearest
        nearest_m = math.inf
        for start in range(starts):
            q = self.robot.seed.copy()
            if start:
                q[self.act] = rng.uniform(lo[self.act], hi[self.act])
            res = self._solve_far(q, target, R, tip, iterations)
            if res.ok:
                full, _ = self.full_q(res.q)
                hits = collision.penetrations(full) if collision is not None else []
                reached.append((res, full, hits))
            else:
                miss = float(np.linalg.norm(tip - self.fk(res.q)))
                if miss < nearest_m:
                    nearest, nearest_m = res, miss
        if not reached:
            assert nearest is not None
            return nearest._replace(reason=self._why_unreached(nearest))
        clear = [r for r in reached if not r[2]]
        if not clear:  # every solution collides: the least deep, with what it hits
            res, _, hits = min(reached, key=lambda r: r[2][0].depth_m)
            from coopgrasp.robots.collision import describe

            return res._replace(
                ok=False,
                collisions=tuple(hits),
                reason=f"each of the {len(reached)} IK solutions that reach collides; the "
                f"least deep: {describe(hits)}",
            )
        declared = self._declared_q()
        if len(declared):
            seed = self.robot.seed[declared]
            res, q, _ = min(clear, key=lambda r: float(np.sum((r[1][declared] - seed) ** 2)))
        else:
            res, q, _ = max(clear, key=lambda r: _home_rank(r[0], lower, upper, self.act))
        self.robot.home[:] = q
        self.home_q = q.copy()
        self.q = q.copy()
        return res

    def _declared_q(self) -> np.ndarray:
        """Indices into q of the joints robot.yaml declares in working_mode (or, with none
        there, in home): the branch a home by IK stays nearest."""
        spec, names = self.robot.spec, self.robot.joint_names
        table = spec.working_mode or spec.home
        return np.array([names.index(n) for n in table if n in names], dtype=int)

    def _why_unreached(self, res: IkResult) -> str:
        """The nearest miss of a home by IK, in words: how far, and the limits it ends on."""
        return f"{res.reason}; {self.limits_text(res.q)}"

    def limits_text(self, q_act: np.ndarray) -> str:
        """Which actuated joints sit on a limit (margin applied) at q_act, in words: the
        limits that bind an IK that stopped there."""
        names = [self.robot.joint_names[i] for i in self.act]
        lower, upper = self.robot.lower[self.act], self.robot.upper[self.act]
        at = []
        for name, q, lo, hi in zip(names, q_act, lower, upper, strict=True):
            if q <= lo + 1e-6:
                at.append(f"{name} at its lower limit {lo:.4g}")
            elif q >= hi - 1e-6:
                at.append(f"{name} at its upper limit {hi:.4g}")
        return f"it ends with {', '.join(at)}" if at else "no joint limit binds"

    def orientation_for(
        self, approach_world: np.ndarray, q_ref: np.ndarray | None = None
    ) -> np.ndarray:
        """Base-frame rotation whose tool axis points along `approach_world`: the smallest turn
        from the tool's orientation at `q_ref` (full q; default home)."""
        q = self.home_q if q_ref is None else q_ref
        _, R_ref_w = self.frame_pose(q[self.act])
        tool_w = R_ref_w @ np.asarray(self.robot.spec.tool_axis)
        return self.base_R.T @ _align(tool_w, np.asarray(approach_world, float)) @ R_ref_w

    def _residual(self, target: np.ndarray, target_R: np.ndarray | None) -> float:
        """Fill self._err with [task error; -closure error] at the stored joint placements (base
        frame); return its norm. Updates only the frames it reads (one call each)."""
        err, n_pos, pin = self._err, len(self.pos_rows), self._pin
        m, d, place = self.model, self.data, pin.updateFramePlacement
        ee = place(m, d, self._ee)
        e = target - ee.translation
        err[:n_pos] = (e if self._world_R is None else self._world_R @ e)[self._pos_idx]
        if self.rot_rows:
            assert target_R is not None
            w = pin.log3(target_R @ ee.rotation.T)
            if self._world_R is not None:
                w = self._world_R @ w
            err[n_pos : self.n_task] = w[self._rot_idx]
        if self.closure_rows:
            np.negative(self._closure_error(), out=err[self.n_task :])
        return math.sqrt(err.dot(err))

    def _fill_jacobian(self) -> None:
        """Fill self._jac with [task Jacobian; closure Jacobian] from the stored Jacobians."""
        self._jac[: self.n_task] = self._task_jacobian_full()
        if self.closure_rows:
            self._jac[self.n_task :] = self._closure_jacobian()

    def ik(
        self,
        target_world_m: np.ndarray,
        target_R_base: np.ndarray | None = None,
        q_seed_act: np.ndarray | None = None,
    ) -> IkResult:
        """Actuated angles putting the end effector at a world position (and orientation).

        Damped least squares on the full configuration, the closure equations stacked under the
        task, joint limits enforced; warm-started from the last solution or `q_seed_act`.
        Tracking a target that moves a little per tick takes one iteration.
        """
        if self.rot_rows and target_R_base is None:
            raise ValueError("this robot's task has orientation axes: give target_R_base")
        target = self._base_RT @ (target_world_m - self.base_p)
        q = self.q.copy()
        if q_seed_act is not None:
            q[self.act] = q_seed_act
        key = q.tobytes()
        if key != self._jacobians_at:
            self._jacobians(q)
        lower, upper = self.robot.lower, self.robot.upper
        err, jac = self._err, self._jac
        iterations = 0
        last = self._err_for
        if last is not None and last[0] == key and last[2] is target_R_base:
            # starting where the last solve ended: its error, shifted by how far the target
            # moved (the task error is linear in the target position, the closure's is not in it)
            moved = target - last[1]
            if self._world_R is not None:
                moved = self._world_R @ moved
            err[: len(self.pos_rows)] += moved[self._pos_idx]
            residual = math.sqrt(err.dot(err))
        else:
            residual = self._residual(target, target_R_base)
        while residual >= self.tol and iterations < self.max_iter:
            iterations += 1
            self._fill_jacobian()
            q += self._dls(jac, err, residual)
            np.minimum(np.maximum(q, lower, out=q), upper, out=q)
            self._jacobians(q)
            residual = self._residual(target, target_R_base)
        self._err_for = (q.tobytes(), target, target_R_base)
        closure = err[self.n_task :]
        closure_m = math.sqrt(closure.dot(closure))
        ok = residual < self.tol
        if ok:
            self.q = q
        reason = (
            ""
            if ok
            else (
                f"unreachable: residual {residual:.3g} after {iterations} iterations "
                f"(target {np.round(target_world_m, 5).tolist()} m)"
            )
        )
        return IkResult(q[self.act], ok, residual, closure_m, iterations, reason)


def _home_rank(
    res: IkResult, lower: np.ndarray, upper: np.ndarray, act: np.ndarray
) -> tuple[bool, float]:
    """How good a home solution is: reached first, then the smallest margin to a limit (as a
    fraction of the joint's range); an unreached one by its residual."""
    if not res.ok:
        return False, -res.residual
    span = np.maximum(np.minimum(upper[act], np.pi) - np.maximum(lower[act], -np.pi), 1e-6)
    return True, float(np.min(np.minimum(res.q - lower[act], upper[act] - res.q) / span))


def _llt_solver():
    """x = A^-1 b for a small symmetric positive definite A, by Eigen's Cholesky (eigenpy comes
    with Pinocchio): a fifth of numpy.linalg.solve's per-call cost at these sizes."""
    import eigenpy

    llt = eigenpy.LLT

    def solve(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        return llt(a).solve(b)

    return solve
