"""The climb sequence: a sensed edge crossed by a `stepplan` plan, one leg at a time, tick by tick.

It starts when a front leg is stopped by an edge on its way (a step up) or finds no
ground where it was to land (a step down). The body's frame then becomes the climb frame
C (`ragno.gait.stepplan`); the edge is put where the foot was stopped (or just behind
where it found no ground), its height a guess. Feet still in the air are put down first.
Each swing comes down until its switch closes (past its target, if need be, by up to
SEEK); where it closed is the ground there: a foot that lands more than REPLAN off the
height it aimed at tells the edge's height (or, on the wrong side of the edge, where the
edge is), and the rest of the plan is made again from there. The sequence is over when
the plan is (then the gait walks on from the posture it left), or stuck when no plan goes
on (the robot then stands and says so).
"""

from __future__ import annotations

import math

import numpy as np

from ragno.gait import climbanchor, edges
from ragno.gait import stepplan as sp
from ragno.gait.planahead import PENDING, NextStep
from ragno.robot.geometry import LEG_NAMES, ROBOT

V_SWING = 0.10  # m/s a swing foot moves along its path, in the air
# m/s over its last LAND_SLOW to its target (and below it, feeling for the ground: V_SEEK),
# so that it lands as softly as it did at 0.06 m/s all the way
V_LAND, LAND_SLOW = 0.04, 0.015
V_SEEK = 0.02  # m/s below its target a foot comes down, feeling for the ground
SEEK = 0.10  # m at most a foot feels below its target
V_BODY = 0.03  # m/s, the body's moves (x and z)
W_BODY = math.radians(10.0)  # rad/s, its pitch
RISE_MODE = 0.01  # m a swing foot rises before it is sent as SWING (the reflex arms)
LAND_FROM = 0.5  # of its path, from which a closed switch is the foot landing
REPLAN = 0.01  # m: a foot landing this far off the height it aimed at changes the plan
GUESS_UP, GUESS_DOWN = 0.08, -0.08  # m, the edge's height until a foot finds it
SETTLE = 0.3  # s the body holds still before the gait takes over
# m below the known top a foot crossing onto it comes down without a contact before it is
# taken to be short of the edge (in front of its face: the body is behind where the plan
# has it): it goes back where it lifted from and the plan is made again, the edge further
# on (the top not yet found: SEEK below its guess, or as far as the leg reaches)
TOP_SEEK = 0.015
FRONT_LEGS = (0, 3)  # lf, rf: the legs that lead, and find the edges further on
# m a front swing foot over the last tread (measured) is held off its last command: its leg
# is stopped by the face of a further step (the climb's swings are slow: the servos follow
# them within a few mm)
STOPPED, STOPPED_LANDING = 0.02, 0.012  # mid-swing; landing (the command nearly still)
RAISE = 0.02  # m a guessed step's height is raised by when a foot crossing it is stopped
BACK_OFF = 0.01  # m a stopped foot backs off the face before it comes down


class ClimbSequence:
    """One climb over one edge; `tick` gives the body-frame feet each control tick."""

    def __init__(
        self,
        feet_b,
        ground,
        leg: int,
        up: bool,
        foot_b=None,
        pitch_up: float = 0.0,
        back_to=None,
        passed: edges.Passed | None = None,
    ):
        """feet_b: (6, 3) commanded feet (body frame); ground: (6,) feet on the ground;
        leg: the front leg that found the edge; up: stopped (True) or no ground (False);
        foot_b: where that foot really is (measured); pitch_up: the body's measured
        pitch; back_to: where that leg lifted from (body frame), where it goes back;
        passed: the edges an earlier climb crossed (body frame), which this one's model
        starts from if the feet are near them (`edges.inherit`)."""
        feet_b = np.asarray(feet_b, dtype=float).copy()
        if foot_b is not None:
            feet_b[leg] = foot_b
        ground = np.asarray(ground, bool)
        r = ROBOT.foot_radius
        self.pose = np.array([0.0, 0.0, pitch_up, 0.0])
        f = sp.to_c(feet_b, self.pose)
        x = float(f[leg, 0])
        edge_x = x + r if up else x - r - 0.005
        self.events: list[str] = []
        model = None
        if passed is not None and up:
            model = edges.inherit(passed, lambda p: sp.to_c(p, self.pose), f, ground, edge_x)
        if model is None:
            h0 = r - float(np.median(f[ground, 2]))
            self.edge = sp.Edge(edge_x, GUESS_UP if up else GUESS_DOWN)
        else:
            # the body's height over the lowest tread, from each foot on the ground over
            # the tread the model has it on
            g = model.ground(f[ground, :2])
            h0 = float(np.median(g + r - f[ground, 2]))
            self.events.append(
                f"{len(model.lines())} edge(s) of the last climb behind: in the model"
            )
            for i in np.flatnonzero(ground):  # a foot on the tread before one: it is further
                said = edges.learn(model, (*f[i, :2], f[i, 2] + h0 - r), LEG_NAMES[i], False)
                if said:
                    self.events.append(said)
            self.events += edges.as_far_as_the_feet(model, f[ground, :2])
            edges.found_ahead(model, x, GUESS_UP)
            self.edge = model
        self.pose[1] = h0
        self.feet = f + np.array([0.0, 0.0, h0])
        self.queue: list = []
        self.swing: int | None = None
        self.path: np.ndarray | None = None
        self.s = 0.0  # m along the swing path
        self.seek = 0.0
        self.back = False  # the swing is going back where it lifted from (no top found)
        self.unreached = np.zeros(6, bool)  # its known ground out of reach: gone back once
        self.move_from: np.ndarray | None = None
        self.move_to = self.pose.copy()
        self.move_u = 0.0
        self.move_T = 0.0
        self.state = "running"  # running, over, stuck
        self.settle = 0.0
        self.events.insert(
            0,
            f"{LEG_NAMES[leg]} found an edge ({'stopped' if up else 'no ground'}) "
            f"{1000 * (edge_x - float(np.mean(self.feet[:, 0]))):.0f} mm ahead: climbing",
        )
        for i in np.flatnonzero(~ground):
            here = self.feet[i].copy()
            if i == leg and back_to is not None:
                home = sp.to_c(np.asarray(back_to, float)[None], self.pose)[0]
                home[2] = r
                over = np.array([*home[:2], max(here[2], home[2]) + sp.APEX])
                path = np.array([here, [*here[:2], over[2]], over, home])
            else:
                down = here.copy()
                down[2] = r
                path = np.array([here, down])
            self.queue.append(sp.Swing(int(i), path))
        self.planned = False
        self.leveled = False
        self.next_step = NextStep()  # the plan's next step, searched in or off the tick
        self.background = False
        self._sent: np.ndarray | None = None  # the feet sent last tick (body frame)
        self.gyro: climbanchor.ClimbYaw | None = None  # the body's yaw on the gyro

    # ------------------------------------------------------------------ the tick
    def tick(
        self, dt: float, contacts, meas_b, background: bool = False, gyro=None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Advance by dt; (body-frame feet (6, 3), swinging (6,), armed (6,): swing legs
        the switch reflex may block). `background`: the plan's searches run off the tick
        (real time; the robot stands still until one answers, `planahead`). `gyro`: (yaw
        rate, the robot time it is the mean over, the bias learnt before the climb), or
        None (no gyro)."""
        self.background = background
        if gyro is not None:
            if self.gyro is None:
                self.gyro = climbanchor.ClimbYaw(gyro[2])
            self.gyro.add(gyro[0], gyro[1], self.move_from is None)
        if self.state == "running" and self.move_from is None and self.swing is None:
            if not self.next_step.running:
                self._anchor(contacts, meas_b)
            self._next()
        if self.move_from is not None:
            self._move(dt)
        elif self.swing is not None:
            self._swing(dt, contacts, meas_b)
        elif self.state == "over":
            self.settle += dt
        swinging = np.zeros(6, bool)
        armed = np.zeros(6, bool)
        feet = self.feet.copy()
        if self.swing is not None:
            swinging[self.swing] = True
            feet[self.swing] = self._foot()
            armed[self.swing] = feet[self.swing, 2] > self.path[0, 2] + RISE_MODE or (
                self.s > 0.5 * self._length()
            )
        self._sent = sp.to_body(feet, self.pose)
        return self._sent.copy(), swinging, armed

    @property
    def finished(self) -> bool:
        return self.state == "over" and self.settle >= SETTLE

    def _next(self) -> None:
        """The next action: the approach first, then the plan's next step from here (made
        one step at a time: each is a fraction of a second of planning)."""
        while True:
            if not self.queue:
                if not self.planned:
                    self.planned = True
                    self.queue = sp.approach(self.pose, self.feet, self.edge)[0]
                    continue
                nxt = self.next_step.get(self.pose, self.feet, self.edge, self.background)
                if nxt is PENDING:
                    return
                if nxt is None:
                    self.state = "stuck"
                    self.events.append(
                        f"climb stuck at {1000 * self.pose[0]:.0f} mm: no step keeps the"
                        " feet in reach, the body clear and the margin: standing"
                        f" ({self._where_feet()})"
                    )
                    return
                if not nxt:
                    if not self.leveled and self._level():
                        continue
                    self.state = "over"
                    tops = ", ".join(f"{1000 * e.height:.0f}" for e in self.edge.lines())
                    self.events.append(f"climbed: the edge was {tops} mm")
                    return
                self.queue = nxt
            a = self.queue.pop(0)
            if isinstance(a, sp.BodyMove):
                d = np.abs(a.pose - self.pose)
                T = max(d[0] / V_BODY, d[1] / V_BODY, d[2] / W_BODY, d[3] / W_BODY)
                if T < 1e-6:
                    continue
                self.move_from, self.move_to, self.move_u, self.move_T = (
                    self.pose.copy(),
                    a.pose.copy(),
                    0.0,
                    T,
                )
                return
            self.swing, self.path, self.s, self.seek = a.leg, a.path.copy(), 0.0, 0.0
            self.path[0] = self.feet[a.leg]  # from where the foot is (re-anchored since)
            return

    def _anchor(self, contacts, meas_b) -> None:
        """Between actions: the plan's body (and its feet) moved to the height and pitch the
        feet on known ground measure and to the gyro's yaw (`climbanchor`)."""
        if contacts is None or meas_b is None:
            return  # a perfect robot: the plan is the robot
        err = climbanchor.posture_error(self.pose, self.feet, meas_b, contacts, self.edge)
        yaw = None if self.gyro is None else self.gyro.yaw()
        self.pose, self.feet = climbanchor.anchored(self.pose, self.feet, err, yaw)

    def _where_feet(self) -> str:
        """Each foot's distance past the edge (mm, negative: behind it), for the logs."""
        d = self.edge.dist(self.feet[:, :2])
        return ", ".join(f"{LEG_NAMES[i]} {1000 * d[i]:+.0f}" for i in range(len(d)))

    def _level(self) -> bool:
        """The plan is over: the feet under the hips, the body level at its standing
        height over the far ground (`stepplan.settle`); True if anything is queued."""
        self.leveled = True
        self.queue = sp.settle(self.pose, self.feet, self.edge)
        return bool(self.queue)

    def _move(self, dt: float) -> None:
        self.move_u = min(1.0, self.move_u + dt / self.move_T)
        u = 0.5 - 0.5 * math.cos(math.pi * self.move_u)
        self.pose = self.move_from + u * (self.move_to - self.move_from)
        if self.move_u >= 1.0:
            self.move_from = None

    # ------------------------------------------------------------------ swings
    def _length(self) -> float:
        return float(np.linalg.norm(np.diff(self.path, axis=0), axis=1).sum())

    def _foot(self) -> np.ndarray:
        """The swing foot's point at arc length s (below the target by seek)."""
        seg = np.diff(self.path, axis=0)
        lens = np.linalg.norm(seg, axis=1)
        s = self.s
        for k, n in enumerate(lens):
            if s <= n or k == len(lens) - 1:
                u = 0.0 if n < 1e-9 else min(1.0, s / n)
                p = self.path[k] + u * seg[k]
                break
            s -= n
        p = p.copy()
        p[2] -= self.seek
        return p

    def _swing(self, dt: float, contacts, meas_b) -> None:
        i = self.swing
        total = self._length()
        closed = contacts is not None and bool(contacts[i])
        if closed and self.s >= LAND_FROM * total:
            self._landed(meas_b)
            return
        if not closed and self._stopped_ahead(meas_b):
            return
        if self.s < total:
            v = V_SWING if self.s < total - LAND_SLOW else V_LAND
            self.s = min(total, self.s + v * dt)
            return
        if contacts is None:  # no switches: the plan's ground is the ground
            self._landed(meas_b)
            return
        self.seek += V_SEEK * dt
        if self._no_top():
            if not self._reachable():
                self.seek -= V_SEEK * dt  # from the last point it reached
            self._go_back()
            return
        if self.seek > SEEK or not self._reachable():
            self.seek -= V_SEEK * dt  # the last point it reached, not past it
            if self._unreached():
                return
            self.events.append(f"{LEG_NAMES[i]}: no ground within reach; standing on it")
            self._landed(meas_b, contact=False)

    def _unreached(self) -> bool:
        """A swing aimed at known ground (the lower ground, a found top) came to its reach
        without a contact: the body is not where the plan has it (higher, or pitched), not
        the ground; the foot goes back where it lifted from (True), once until it lands
        again, and the plan, re-anchored, is made again. Before, it stood on the air there
        and the climb stuck (a real-time 0.08 m run, rf 236 mm on the top)."""
        i = self.swing
        _, known = climbanchor.known_ground(self.edge, self.path[-1][None, :2])
        if self.back or not known[0] or self.unreached[i]:
            return False
        self.unreached[i] = True
        self.events.append(
            f"{LEG_NAMES[i]}: its ground out of reach {1000 * self.seek:.0f} mm below its aim:"
            " back where it lifted from"
        )
        self.path = np.vstack([self._foot()[None], self.path[-2::-1]])
        self.s, self.seek, self.back = 0.0, 0.0, True
        return True

    def _stopped_ahead(self, meas_b) -> bool:
        """A front swing foot over the last tread held back on its way (True): the face of
        a further step; the edge goes into the model, the foot goes back where it lifted
        from (off the face's strip: the ground there is known) and the plan is made again."""
        m = self._held_back(meas_b, STOPPED)
        if m is None:
            return False
        here, start = self._foot(), self.path[0]
        back = np.array([m[0] - BACK_OFF, m[1], here[2]])
        over = np.array([*start[:2], max(here[2], start[2] + sp.APEX)])
        self.path, self.s, self.seek = np.array([here, back, over, start]), 0.0, 0.0
        self.back = True  # going back: held by the face a while yet
        self.queue.clear()
        if self.leveled:  # settling over what was the last edge: not over yet
            self.leveled = False
            self.state = "running"
        return True

    def _held_back(self, meas_b, lag_min: float):
        """Front swing foot measured lag_min short of its last command along the path: over
        the last tread, it met the face of a further step, which goes into the model;
        crossing a step whose height is a guess, that step is higher (`_higher`). Returns
        the measured foot (C), or None."""
        i = self.swing
        if meas_b is None or self._sent is None or i not in FRONT_LEGS or self.back:
            return None
        short = float(np.dot(self._sent[i, :2] - np.asarray(meas_b)[i, :2], self.edge.n))
        if short <= lag_min:
            return None
        m = sp.to_c(np.asarray(meas_b)[i : i + 1], self.pose)[0]
        if self._higher(m):
            return m
        if float(self.edge.last.dist(m[:2])) < sp.EDGE_KEEP:
            return None  # at the edge it is crossing
        new = edges.found_ahead(self.edge, float(m[0]), GUESS_UP)
        d = 1000 * (new.x - float(np.mean(self.feet[:, 0])))
        self.events.append(f"{LEG_NAMES[i]} found a further edge (stopped) {d:.0f} mm ahead")
        return m

    def _higher(self, m) -> bool:
        """The swing crosses an edge whose height is a guess and its foot, measured at m, is
        held short of it: the step is higher than guessed (True; the guess raised, up to
        GUESS_UP over the tread before it)."""
        for e, base in self.edge.crossed(self.path[0][:2], self.path[-1][:2]):
            if not e.found and float(e.dist(m[:2])) < 0 and e.height < base + GUESS_UP - 1e-9:
                e.height = min(base + GUESS_UP, e.height + RAISE)
                self.events.append(
                    f"{LEG_NAMES[self.swing]}: the step is higher than guessed: now"
                    f" {1000 * (e.height - base):.0f} mm"
                )
                return True
        return False

    def _no_top(self) -> bool:
        """A foot crossing onto a top came down without a contact TOP_SEEK below its
        height if it is known, else SEEK below its guess or to the leg's reach: it is not
        over the top (the edge is further on; before, the foot stood on the air there)."""
        e, path = self.edge, self.path
        crossing_up = e.dist(path[0, :2]) < 0 <= e.dist(path[-1, :2])
        if self.back or e.height <= 0 or not crossing_up:
            return False
        return self.seek > (TOP_SEEK if e.found else SEEK) or not self._reachable()

    def _go_back(self) -> None:
        """The crossing foot goes back the way it came, to where it lifted from; the edge
        is at least past that foot (the plan is made again once it is down)."""
        i, r = self.swing, ROBOT.foot_radius
        p = self._foot()
        # the foot (its sphere) is short of the edge, which the plan had it past
        short = float(self.edge.dist(p[:2])) + r + 1e-3
        self.edge.x += short
        self.events.append(
            f"{LEG_NAMES[i]}: no ground {1000 * self.seek:.0f} mm below the top: back where it"
            f" lifted from, the edge {1000 * short:.0f} mm further on"
        )
        self.path = np.vstack([p[None], self.path[-2::-1]])
        self.s, self.seek, self.back = 0.0, 0.0, True

    def _reachable(self) -> bool:
        feet = self.feet.copy()
        feet[self.swing] = self._foot()
        _, sl = sp.joint_slack(sp.to_body(feet, self.pose))
        return bool(sl[self.swing] >= 0.0)

    def _landed(self, meas_b, contact: bool = True) -> None:
        """The swing is down (its switch closed; `contact` False: at the end of its search
        without, where its height says nothing of the ground): what it tells."""
        i, r = self.swing, ROBOT.foot_radius
        aim = self.path[-1].copy()
        p = self._foot()
        held = self._held_back(meas_b, STOPPED_LANDING)
        if held is not None:  # short of where it aimed, against a face: where it stands
            p[:2] = held[:2]
            self.queue.clear()
            if self.leveled:
                self.leveled, self.state = False, "running"
        if meas_b is not None:
            m = sp.to_c(np.asarray(meas_b)[i : i + 1], self.pose)[0]
            p = np.array([p[0], p[1], m[2]])  # the height the switch closed at
        self.feet[i] = p
        self.swing, self.path = None, None
        if contact and not self.back:
            self.unreached[i] = False
        if self.back:  # back on the ground it stood on: a plan for the edge as it is now
            self.back = False
            self.queue.clear()
            return
        off = p[2] - aim[2]
        # the first foot on a tread tells its height, however near the guess it landed
        k = int(self.edge.tread(p[:2]))
        base = self.edge.bases()[k - 1] if k else 0.0
        first_top = k >= 1 and not self.edge.lines()[k - 1].found and p[2] - r - base > REPLAN
        if self.planned and (abs(off) > REPLAN or (first_top and abs(off) > 1e-3)):
            ground = np.array([p[0], p[1], p[2] - r])
            # at the end of a search without contact a foot tells no more than a first height
            said = ""
            if contact or first_top:
                said = edges.learn(self.edge, ground, LEG_NAMES[i], i in FRONT_LEGS)
            if said:
                self.events.append(said)
            self.queue.clear()  # planned for the foot where it was to land
