"""Key registry, generated from schemas/keys.yaml by `make proto`. Do not edit."""

from ragno.msgs.keyspec import KeySpec, QoS

ROBOT_DEFAULT = 'ragno1'

QOS_COMMAND = QoS(reliability='reliable', priority='interactive_high', express=True, congestion='block')
QOS_EVENT = QoS(reliability='reliable', priority='interactive_high', express=True, congestion='block')
QOS_STATE = QoS(reliability='reliable', priority='data_high', express=True, congestion='block')
QOS_BATCHED = QoS(reliability='reliable', priority='data_high', express=False, congestion='block')
QOS_DATA = QoS(reliability='reliable', priority='data', express=False, congestion='block')
QOS_BULK = QoS(reliability='best_effort', priority='data_low', express=False, congestion='drop')

CMD_JOINTS = KeySpec('CMD_JOINTS', 'cmd/joints', 'ragno.JointCommand', QOS_COMMAND, 50.0, 'gait', ('sim', 'bridge', 'hil'), 65536)
CMD_VELOCITY = KeySpec('CMD_VELOCITY', 'cmd/velocity', 'ragno.VelocityCommand', QOS_COMMAND, 10.0, 'planner, console, foxglove', ('gait',), 65536)
CMD_PATH = KeySpec('CMD_PATH', 'cmd/path', 'ragno.Path', QOS_COMMAND, 0.0, 'mission, console', ('planner',), 65536)
CMD_GAIT = KeySpec('CMD_GAIT', 'cmd/gait', 'ragno.GaitCommand', QOS_COMMAND, 0.0, 'planner, console', ('gait',), 65536)
STATE_JOINTS = KeySpec('STATE_JOINTS', 'state/joints', 'ragno.JointState', QOS_BATCHED, 50.0, 'sim', ('gait', 'reflex', 'viewer', 'recorder', 'console'), 65536)
STATE_CONTACTS = KeySpec('STATE_CONTACTS', 'state/contacts', 'ragno.FootContacts', QOS_BATCHED, 50.0, 'sim', ('gait', 'reflex', 'viewer', 'console'), 65536)
STATE_IMU = KeySpec('STATE_IMU', 'state/imu', 'ragno.Imu', QOS_BATCHED, 50.0, 'sim', ('gait', 'viewer'), 65536)
STATE_ODOM = KeySpec('STATE_ODOM', 'state/odometry', 'ragno.BodyPose', QOS_STATE, 50.0, 'gait', ('planner', 'viewer', 'console'), 65536)
STATE_POSE = KeySpec('STATE_POSE', 'state/pose', 'ragno.BodyPose', QOS_STATE, 10.0, 'vision', ('planner', 'viewer', 'console'), 65536)
TRUTH_POSE = KeySpec('TRUTH_POSE', 'truth/pose', 'ragno.BodyPose', QOS_DATA, 50.0, 'sim', ('evaluation', 'viewer', 'console'), 65536)
SIM_CLOCK = KeySpec('SIM_CLOCK', 'sim/clock', 'ragno.Clock', QOS_STATE, 50.0, 'sim', ('gait', 'planner', 'console'), 65536)
GAIT_PHASE = KeySpec('GAIT_PHASE', 'gait/phase', 'ragno.GaitPhase', QOS_BATCHED, 50.0, 'gait', ('reflex', 'planner', 'viewer', 'console'), 65536)
REFLEX_EVENTS = KeySpec('REFLEX_EVENTS', 'reflex/events', 'ragno.ReflexEvent', QOS_EVENT, 0.0, 'reflex', ('gait', 'planner', 'console'), 65536)
CAMERA_IMAGE = KeySpec('CAMERA_IMAGE', 'camera/image', 'foxglove.CompressedImage', QOS_BULK, 10.0, 'sim', ('vision', 'viewer', 'console'), 8388608)
OBSTACLES = KeySpec('OBSTACLES', 'vision/obstacles', 'ragno.Obstacles', QOS_DATA, 10.0, 'vision', ('planner', 'console'), 65536)
MAP = KeySpec('MAP', 'planner/map', 'ragno.OccupancyGrid', QOS_DATA, 2.0, 'planner', ('viewer', 'console', 'recorder'), 1048576)
LOCKSTEP_ACK = KeySpec('LOCKSTEP_ACK', 'sim/ack', 'ragno.LockstepAck', QOS_STATE, 50.0, 'planner, vision, reflex', ('sim',), 65536)
PATH = KeySpec('PATH', 'planner/path', 'ragno.Path', QOS_DATA, 1.0, 'planner', ('viewer', 'console'), 65536)
HEALTH = KeySpec('HEALTH', 'health/{service}', 'ragno.Health', QOS_DATA, 1.0, 'any', ('launcher', 'viewer', 'console'), 65536)
LOG = KeySpec('LOG', 'log/{service}', 'foxglove.Log', QOS_DATA, 0.0, 'any', ('recorder',), 65536)
ALIVE = KeySpec('ALIVE', 'alive/{service}', 'liveliness', QOS_DATA, 0.0, 'any', ('launcher', 'console'), 65536)
PARAMS = KeySpec('PARAMS', 'params/{service}', 'queryable', QOS_COMMAND, 0.0, 'any', ('cli',), 65536)

ALL = (CMD_JOINTS, CMD_VELOCITY, CMD_PATH, CMD_GAIT, STATE_JOINTS, STATE_CONTACTS, STATE_IMU, STATE_ODOM, STATE_POSE, TRUTH_POSE, SIM_CLOCK, GAIT_PHASE, REFLEX_EVENTS, CAMERA_IMAGE, OBSTACLES, MAP, LOCKSTEP_ACK, PATH, HEALTH, LOG, ALIVE, PARAMS,)
BY_NAME = {k.name: k for k in ALL}
