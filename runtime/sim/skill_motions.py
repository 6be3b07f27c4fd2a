"""The HSR's skills in MuJoCo physics: go, pick, place, open, close, search, turn.

Each skill plans with placo (reach) and the base path check, tracks the plan with position
actuators while the physics steps, then verifies the outcome in the simulated world, and returns
a typed failure with a reason when it does not hold: not grasped, slipped, blocked, not found.
Faults are injected physically (the weld is released mid-lift, a door is jammed, the grasp is
aimed off the object), so that what the robot reports comes from what the physics did.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from inteliplan.runtime.errors import TemplateError
from inteliplan.runtime.robot_interface import SkillResult
from inteliplan.runtime.sim.feasibility import approach_waypoints, rz
from inteliplan.runtime.sim.layout import STANDOFF
from inteliplan.runtime.sim.motion import attach, base_route, detach, drive, in_grasp, set_gripper
from inteliplan.runtime.sim.scene_setup import free_spots, object_fits

Motion = Callable[..., SkillResult]  # (robot, *args) -> the outcome, verified in the simulated world


@dataclass(frozen=True)
class Registered:
    run: Motion
    physical_faults: bool  # an injected fault happens in the physics; for the rest it is reported as given


MOTIONS: dict[str, Registered] = {}  # skill name -> its motion, as `runtime/skills.py` names the skills


def motion(name: str, physical_faults: bool = False) -> Callable[[Motion], Motion]:
    """Registers the MuJoCo side of the skill `name` defined in `runtime.skills.SKILLS`."""
    def register(run: Motion) -> Motion:
        MOTIONS[name] = Registered(run, physical_faults)
        return run
    return register


def check_motions(template) -> None:
    """Every skill the template lists has a motion here (the template loader checked its definition)."""
    missing = [s for s in template.skills if s not in MOTIONS]
    if missing:
        raise TemplateError(str(template.folder / "skills.json"), f"skills.{missing[0]}",
                            f"a skill with a MuJoCo motion in runtime/sim/skill_motions.py ({', '.join(MOTIONS)})")


TURNS = {"left": math.pi / 2, "right": -math.pi / 2, "around": math.pi}
# The search's head scan: wider pans and a higher tilt than the round's look (robot.SCAN), the
# second row swept back the way the first came (a return sweep of 3 rad costs a second a look).
_PANS = (-1.5, -0.75, 0.0, 0.75, 1.5)
WIDE_SCAN = (tuple((pan, -0.15) for pan in _PANS) + tuple((pan, -0.6) for pan in reversed(_PANS))
             + tuple((pan, -1.0) for pan in (-0.75, 0.0, 0.75)))


def _carry(robot) -> None:
    drive(robot.sim, dict(robot.spec.postures["carry"]))


def _drive_base(robot, goal, ends: tuple[str, ...]) -> SkillResult:
    route = base_route(robot.layout, robot.sim.base_pose(), goal, robot.spec.base_radius, ends)
    if route is None:
        return SkillResult(False, "the way is blocked", "blocked")
    for waypoint in route:
        drive(robot.sim, dict(zip(robot.spec.base_joints, waypoint, strict=True)))
    return SkillResult(True)


@motion("go")
def skill_go(robot, location: str) -> SkillResult:
    piece = robot.layout.furniture[location]
    _carry(robot)
    goal = robot.layout.start if location == robot.template.home else piece.stand_pose()
    result = _drive_base(robot, goal, (robot.at, location))
    if result.ok:
        robot.at = location
    return result


@motion("turn")
def skill_turn(robot, direction: str) -> SkillResult:
    x, y, yaw = robot.sim.base_pose()
    drive(robot.sim, {robot.spec.base_joints[2]: yaw + TURNS[direction]})
    return SkillResult(True)


@motion("look")
def skill_look(robot, location: str) -> SkillResult:
    """The head turns to the location's furniture from where the base stands (within the pan
    joint's range), tilted down to its surface."""
    fx, fy, _ = robot.layout.furniture[location].pose
    x, y, yaw = robot.sim.base_pose()
    pan = math.remainder(math.atan2(fy - y, fx - x) - yaw, 2 * math.pi)
    low, high = robot.sim.model.joint("head_pan_joint").range
    if not low <= pan <= high:
        return SkillResult(False, f"the {location} is behind me", "unreachable")
    drive(robot.sim, {"head_pan_joint": pan, "head_tilt_joint": -0.4}, speed=3.0, settle=0.1)
    return SkillResult(True)


def _follow(robot, reach, ends) -> SkillResult:
    """Drive to a staging pose with the arm tucked, unfold the arm there 10 cm above the pre-grasp
    height, drive in, lower to the pre-grasp pose, then the straight approach to the grasp.

    Every waypoint pair is collision-checked against the furniture before anything moves.
    """
    stage, waypoints = approach_waypoints(robot.spec, reach)
    ok, why = robot.reach.waypoints_clear(waypoints, robot.part_state())
    if not ok:
        return SkillResult(False, f"blocked: {why}", "blocked")
    _carry(robot)
    r = _drive_base(robot, tuple(stage[j] for j in robot.spec.base_joints), ends)
    if not r.ok:
        return r
    for w in waypoints[1:]:
        drive(robot.sim, w)
    drive(robot.sim, dict(reach.grasp), speed=0.5)
    return SkillResult(True)


def _retreat(robot, reach) -> None:
    """Lift clear, back the base out to the pre-grasp pose, tuck the arm."""
    lift = max(robot.sim.qpos("arm_lift_joint"), reach.pregrasp["arm_lift_joint"]) + 0.04
    drive(robot.sim, {"arm_lift_joint": min(0.69, lift)}, speed=0.5)
    drive(robot.sim, {j: reach.pregrasp[j] for j in robot.spec.base_joints}, speed=0.5)
    _carry(robot)


def _fault(robot, skill: str) -> str | None:
    if skill in robot.faults:
        return robot.faults.pop(skill)
    if skill == "pick" and robot.rng.random() < robot.fault_rate:
        return "slip"
    return None


@motion("pick", physical_faults=True)
def skill_pick(robot, obj: str) -> SkillResult:
    if robot.holding:
        return SkillResult(False, f"the hand already holds the {robot.holding}", "precondition")
    seen = robot.look()
    where = robot.last_seen.get(obj)
    if obj not in seen and where not in (None, robot.at):
        # pick approaches what was seen elsewhere: only a robot that is not strict gets here
        # (`MujocoRobot.strict`; a strict one refuses a pick away from its object, as the
        # symbolic world does)
        moved = skill_go(robot, where)
        if not moved.ok:
            return moved
        seen = robot.look()
    if obj not in seen:  # the search may have seen it at a pan the round's look does not reach
        seen = robot.look(WIDE_SCAN)
    if obj not in seen:
        return SkillResult(False, "the object is not in view", "not_found")
    reach = robot.can_pick(seen[obj])
    if not reach.ok:
        return SkillResult(False, f"cannot reach it: {reach.reason}", "unreachable")
    fault = _fault(robot, "pick") or ""
    if "not grasped" in fault:  # aim the whole approach 10 cm to the side of the object
        bx, by, byaw = robot.spec.base_joints
        for q in (reach.pregrasp, reach.grasp):
            q[bx] -= 0.10 * math.sin(q[byaw])
            q[by] += 0.10 * math.cos(q[byaw])
    gripper = robot.spec.gripper
    set_gripper(robot.sim, gripper["open"])
    r = _follow(robot, reach, (robot.at, robot.locate(seen[obj].position)))
    if not r.ok:
        return r
    if not in_grasp(robot.sim, obj, gripper["open"]):
        set_gripper(robot.sim, gripper["open"])
        _retreat(robot, reach)
        return SkillResult(False, "the object was not grasped", "not_grasped")
    set_gripper(robot.sim, gripper["closed"] + _half_width(robot, obj))
    attach(robot.sim, obj)
    if "slip" in fault:
        detach(robot.sim, obj)  # the grasp gives way as the arm lifts
    _retreat(robot, reach)
    gp, _ = robot.sim.frame_pose(robot.spec.grasp_frame)
    if math.dist(gp, robot.sim.body_pos(obj)) > 0.08:
        detach(robot.sim, obj)
        return SkillResult(False, "the grasp slipped", "slipped")
    gp, gR = robot.sim.frame_pose(robot.spec.grasp_frame)
    robot.holding, robot.grasp_posture = obj, reach.posture
    robot.grasp_offset = gR.T @ (robot.sim.body_pos(obj) - gp)  # where it sits in the hand
    return SkillResult(True)


def _half_width(robot, obj: str) -> float:
    p = robot.sim.objects[obj]
    return min(p.size[:2]) if p.shape == "box" else p.size[0]


PLACE_TRIES = 4  # free spots the arm tries before it says it cannot reach the location
PLACE_DROP = 0.015  # m above the surface where the hand lets go


def _place_targets(robot, obj: str, location: str) -> list[list[float]]:
    """The grasp-frame targets that put the object on free spots of the location, the best
    spot first."""
    piece = robot.layout.furniture[location]
    others = [p for n, p in robot.sim.objects.items() if n != obj and robot.locate(robot.sim.body_pos(n)) == location]
    others = [p.__class__(**{**p.__dict__, "pos": tuple(robot.sim.body_pos(p.name))}) for p in others]
    spots = free_spots(robot.template, piece, obj, others, robot.rng, back=False, spread=True)
    if not spots and piece.type == "bin":  # no room on the bin's floor: it drops onto what lies there
        spots = free_spots(robot.template, piece, obj, [], robot.rng, back=False, spread=True)
    return [_aim(robot, piece, obj, spot) for spot in spots[:PLACE_TRIES]]


def _aim(robot, piece, obj: str, spot) -> list[float]:
    part = next((pt for pt in piece.parts if pt.name == piece.region.part), None)
    if part is not None:  # a drawer: its region moves with the slide
        dx = robot.sim.qpos(robot.part_joint(piece.name))
        yaw = piece.pose[2]
        spot = spot.__class__(**{**spot.__dict__, "pos": (spot.pos[0] + dx * math.cos(yaw),
                                                          spot.pos[1] + dx * math.sin(yaw), spot.pos[2])})
    # The object hangs in the hand as it was grasped: turn that offset with the hand's orientation
    # at placing (the posture it was grasped with, facing the location) to aim the grasp frame.
    posture = "down" if piece.type == "drawer" else robot.grasp_posture or "level"
    R = rz(piece.stand_pose()[2]) @ robot.reach.seeds[posture][1][:3, :3]
    offset = -(R @ robot.grasp_offset)
    z = spot.pos[2] + PLACE_DROP  # set it down just above the surface
    if piece.type == "drawer":  # from above, with the arm clear of the drawer's front: a short drop
        z = spot.pos[2] + 0.05
    if piece.type == "bin":  # drop it from above the rim
        z = piece.height + max(robot.sim.objects[obj].size) + 0.06
    return [spot.pos[0] + offset[0], spot.pos[1] + offset[1], z + offset[2]]


def _place_reach(robot, piece, targets: list[list[float]]):
    """The first reach that holds the object as it was grasped, released just above the surface
    before the full drop height: a higher release can need a lift past the arm's limit, which
    the solver meets by pitching the hand, and a pitched hand tips a tall object over. A tilted
    hand is the last resort."""
    # Into a drawer the hand goes down from above, into a bin the object drops: no posture to keep.
    keep = piece.type not in ("drawer", "bin") and robot.grasp_posture
    tilted = reach = None
    for target in targets:
        for drop in (0.0, PLACE_DROP - 0.003):
            aim = [target[0], target[1], target[2] - drop]
            reach = robot.reach.query(aim, piece.stand_pose()[2], robot.part_state(), piece.type == "drawer", piece,
                                      prefer=robot.grasp_posture)
            if reach.ok and (not keep or reach.posture == keep):
                return reach
            tilted = tilted or (reach if reach.ok else None)
    return tilted or reach


@motion("place")
def skill_place(robot, obj: str, location: str) -> SkillResult:
    if robot.holding != obj:
        return SkillResult(False, f"the hand does not hold the {obj}", "precondition")
    piece = robot.layout.furniture[location]
    if piece.region is None:  # a dock: a place to stand, with nothing to put things on
        return SkillResult(False, f"there is no surface to put the {obj} on at the {location}", "blocked")
    if piece.parts and not robot.is_open(location):
        return SkillResult(False, f"the {location} is closed", "precondition")
    if not object_fits(robot.template, robot.layout, obj, location):
        return SkillResult(False, f"the {obj} does not fit in the {location}", "blocked")
    targets = _place_targets(robot, obj, location)
    if not targets:
        return SkillResult(False, f"there is no free space on the {location}", "blocked")
    reach = _place_reach(robot, piece, targets)
    if not reach.ok:
        return SkillResult(False, f"cannot reach the {location}: {reach.reason}", "unreachable")
    r = _follow(robot, reach, (robot.at, location))
    if not r.ok:
        return r
    detach(robot.sim, obj)
    robot.holding = None
    set_gripper(robot.sim, robot.spec.gripper["open"])
    _retreat(robot, reach)
    robot.sim.step(0.5)
    if robot.locate(robot.sim.body_pos(obj)) != location:
        return SkillResult(False, f"the {obj} fell off", "slipped")
    return SkillResult(True)


def _handle(robot, container: str):
    """The handle's world position and the heading that faces it (doors swing, drawers slide)."""
    piece, part = robot.layout.furniture[container], robot.part(container)
    pos = robot.sim.data.geom(f"{robot.part_joint(container)}/handle").xpos.copy()
    angle = robot.sim.qpos(robot.part_joint(container)) if part.joint == "hinge" else 0.0
    toward = math.remainder(piece.pose[2] + angle + math.pi, 2 * math.pi)
    pos[:2] -= 0.012 * math.cos(toward), 0.012 * math.sin(toward)  # fingertips clear of the panel
    return pos, toward


def _jam(robot, joint: str, jammed: bool) -> None:
    """An injected fault: the joint will not move (something blocks the door or the drawer)."""
    dof = robot.sim.model.jnt_dofadr[robot.sim.jid(joint)]
    robot.sim.model.dof_damping[dof] = 1e7 if jammed else 5.0


def _move_part(robot, container: str, value: float) -> SkillResult:
    if robot.holding:
        return SkillResult(False, f"the hand is full (it holds the {robot.holding})", "precondition")
    if (robot.is_open(container)) == (value > 0):
        return SkillResult(True)  # already so
    pos, toward = _handle(robot, container)
    reach = robot.reach.query(pos, toward, robot.part_state())
    if not reach.ok:
        return SkillResult(False, f"cannot reach the handle: {reach.reason}", "unreachable")
    r = _follow(robot, reach, (robot.at, container))
    if not r.ok:
        return r
    joint, part = robot.part_joint(container), robot.part(container)
    jammed = bool(_fault(robot, "open" if value > 0 else "close"))
    _jam(robot, joint, jammed)
    set_gripper(robot.sim, 0.01)
    goal = {joint: value}
    if part.joint == "slide":  # the base pulls (or pushes) the drawer along with the hand
        dx = value - robot.sim.qpos(joint)
        bx, by, byaw = robot.spec.base_joints
        c, s = math.cos(robot.layout.furniture[container].pose[2]), math.sin(robot.layout.furniture[container].pose[2])
        goal |= {bx: robot.sim.qpos(bx) + dx * c, by: robot.sim.qpos(by) + dx * s}
        reach.pregrasp.update({bx: reach.pregrasp[bx] + dx * c, by: reach.pregrasp[by] + dx * s})
    drive(robot.sim, goal, speed=0.5)
    robot.sim.step(0.5)
    moved = abs(robot.sim.qpos(joint) - value) <= 0.2 * part.open
    robot.sim.set_target({joint: robot.sim.qpos(joint)})  # the motor gives up where the part stopped
    _jam(robot, joint, False)
    set_gripper(robot.sim, robot.spec.gripper["open"])
    _retreat(robot, reach)
    _drive_base(robot, robot.layout.furniture[container].stand_pose(), (container,))  # back in front, to look in
    return SkillResult(True) if moved else SkillResult(False, f"the {container} is blocked", "blocked")


@motion("open", physical_faults=True)
def skill_open(robot, container: str) -> SkillResult:
    return _move_part(robot, container, robot.part(container).open)


@motion("close", physical_faults=True)
def skill_close(robot, container: str) -> SkillResult:
    return _move_part(robot, container, 0.0)




SEARCH_SIM_S = 60.0  # no new place is started after this much simulated time
NEW_ANGLE = 0.2  # m: a viewpoint this close to one already looked from adds no new angle


@motion("search")
def skill_search(robot, obj: str) -> SkillResult:
    """Look where it stands; where that fails, walk the room: each surface and open container of
    the template, nearest first, each from the side that looks at it from the angle most unlike
    those it was already seen from (something hidden from one side is seen from another), until
    the object is seen (the robot then stands there) or the places or SEARCH_SIM_S of simulated
    time run out."""
    start = robot.sim.time

    def spent(places: int) -> dict:
        return {"places": places, "sim_s": round(robot.sim.time - start, 2)}

    if _sees(robot, obj):
        return SkillResult(True, "seen from where it stood", info=spent(0))
    eye = float(robot.sim.data.cam_xpos[0][2])  # the camera's height in the look posture
    looked = [robot.sim.base_pose()[:2]]
    for place in _places(robot):
        if robot.sim.time - start > SEARCH_SIM_S:  # checked between places: one more may run over
            break
        pose = _viewpoint(robot, place, looked, eye)
        if pose is None:
            continue
        _carry(robot)
        if not _drive_base(robot, pose, (robot.at, place)).ok:
            continue
        robot.at = place
        looked.append(pose[:2])
        if _sees(robot, obj):
            return SkillResult(True, f"seen from the {place}", info=spent(len(looked) - 1))
    return SkillResult(False, "the object was not found", "not_found", info=spent(len(looked) - 1))


def _sees(robot, obj: str, views=WIDE_SCAN) -> bool:
    """Look (the wide scan by default); what is seen is remembered where it stands, for the pick."""
    seen = robot.look(views)
    if obj in seen:
        robot.last_seen[obj] = robot.locate(seen[obj].position)
    return obj in seen


def _places(robot) -> list[str]:
    """Where things stand that the camera can see into: surfaces, open containers; nearest first
    (the one it stands at too: it may not have been seen from every side)."""
    x, y, _ = robot.sim.base_pose()
    places = [n for n, loc in robot.template.locations.items() if
              loc.kind == "surface" or loc.kind == "container" and robot.is_open(n)]
    return sorted(places, key=lambda n: math.dist((x, y), robot.layout.furniture[n].stand_pose()[:2]))


def _viewpoint(robot, place: str, looked: list, eye: float):
    """Where to look at `place` from: its front, or for a top the camera sees from above (lower
    than the eye by a margin), either end, facing its centre; of those the base can drive to, the
    one whose bearing from the centre is furthest from every bearing it was looked at from."""
    piece = robot.layout.furniture[place]
    poses = [piece.stand_pose()]
    if piece.height < eye - 0.3:
        for side in (1, -1):
            x, y, _ = piece.to_world((0.0, side * (piece.width / 2 + STANDOFF), 0.0))
            poses.append((x, y, math.atan2(piece.pose[1] - y, piece.pose[0] - x)))
    here = robot.sim.base_pose()

    def bearing(p) -> float:
        return math.atan2(p[1] - piece.pose[1], p[0] - piece.pose[0])

    def novelty(pose) -> float:
        return min(abs(math.remainder(bearing(pose) - bearing(q), 2 * math.pi)) for q in looked)

    free = [p for p in poses if min(math.dist(p[:2], q) for q in looked) > NEW_ANGLE
            and base_route(robot.layout, here, p, robot.spec.base_radius, (robot.at, place)) is not None]
    return max(free, key=novelty, default=None)
