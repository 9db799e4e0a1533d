"""Access policy, generated from schemas/keys.yaml by `make proto`. Do not edit.

POLICY: constant -> (key template, kind: data | liveliness | queryable, the roles
that may put (declare the token, serve the queryable), the roles that may subscribe
(watch the tokens, query)); "self" is the service named in the key."""

ROLES = ('bridge', 'console', 'foxglove', 'gait', 'hil', 'planner', 'recorder', 'reflex', 'sim', 'viewer', 'vision', 'router', 'operator', 'run')

POLICY = {
    'CMD_JOINTS': ('cmd/joints', 'data', ('gait',), ('bridge', 'console', 'foxglove', 'gait', 'hil', 'planner', 'recorder', 'reflex', 'sim', 'viewer', 'vision', 'router', 'operator', 'run')),
    'CMD_VELOCITY': ('cmd/velocity', 'data', ('operator', 'console', 'planner', 'foxglove', 'run'), ('bridge', 'console', 'foxglove', 'gait', 'hil', 'planner', 'recorder', 'reflex', 'sim', 'viewer', 'vision', 'router', 'operator', 'run')),
    'CMD_PATH': ('cmd/path', 'data', ('operator', 'console', 'planner', 'foxglove', 'run'), ('bridge', 'console', 'foxglove', 'gait', 'hil', 'planner', 'recorder', 'reflex', 'sim', 'viewer', 'vision', 'router', 'operator', 'run')),
    'CMD_GAIT': ('cmd/gait', 'data', ('operator', 'console', 'planner', 'foxglove', 'run'), ('bridge', 'console', 'foxglove', 'gait', 'hil', 'planner', 'recorder', 'reflex', 'sim', 'viewer', 'vision', 'router', 'operator', 'run')),
    'STATE_JOINTS': ('state/joints', 'data', ('sim', 'bridge', 'hil'), ('bridge', 'console', 'foxglove', 'gait', 'hil', 'planner', 'recorder', 'reflex', 'sim', 'viewer', 'vision', 'router', 'operator', 'run')),
    'STATE_CONTACTS': ('state/contacts', 'data', ('sim', 'bridge', 'hil'), ('bridge', 'console', 'foxglove', 'gait', 'hil', 'planner', 'recorder', 'reflex', 'sim', 'viewer', 'vision', 'router', 'operator', 'run')),
    'STATE_IMU': ('state/imu', 'data', ('sim', 'bridge', 'hil'), ('bridge', 'console', 'foxglove', 'gait', 'hil', 'planner', 'recorder', 'reflex', 'sim', 'viewer', 'vision', 'router', 'operator', 'run')),
    'STATE_ODOM': ('state/odometry', 'data', ('gait',), ('bridge', 'console', 'foxglove', 'gait', 'hil', 'planner', 'recorder', 'reflex', 'sim', 'viewer', 'vision', 'router', 'operator', 'run')),
    'STATE_POSE': ('state/pose', 'data', ('vision',), ('bridge', 'console', 'foxglove', 'gait', 'hil', 'planner', 'recorder', 'reflex', 'sim', 'viewer', 'vision', 'router', 'operator', 'run')),
    'TRUTH_POSE': ('truth/pose', 'data', ('sim', 'hil'), ('bridge', 'console', 'foxglove', 'gait', 'hil', 'planner', 'recorder', 'reflex', 'sim', 'viewer', 'vision', 'router', 'operator', 'run')),
    'SIM_CLOCK': ('sim/clock', 'data', ('sim', 'hil'), ('bridge', 'console', 'foxglove', 'gait', 'hil', 'planner', 'recorder', 'reflex', 'sim', 'viewer', 'vision', 'router', 'operator', 'run')),
    'GAIT_PHASE': ('gait/phase', 'data', ('gait',), ('bridge', 'console', 'foxglove', 'gait', 'hil', 'planner', 'recorder', 'reflex', 'sim', 'viewer', 'vision', 'router', 'operator', 'run')),
    'REFLEX_EVENTS': ('reflex/events', 'data', ('reflex',), ('bridge', 'console', 'foxglove', 'gait', 'hil', 'planner', 'recorder', 'reflex', 'sim', 'viewer', 'vision', 'router', 'operator', 'run')),
    'CAMERA_IMAGE': ('camera/image', 'data', ('sim',), ('bridge', 'console', 'foxglove', 'gait', 'hil', 'planner', 'recorder', 'reflex', 'sim', 'viewer', 'vision', 'router', 'operator', 'run')),
    'OBSTACLES': ('vision/obstacles', 'data', ('vision',), ('bridge', 'console', 'foxglove', 'gait', 'hil', 'planner', 'recorder', 'reflex', 'sim', 'viewer', 'vision', 'router', 'operator', 'run')),
    'MAP': ('planner/map', 'data', ('planner',), ('bridge', 'console', 'foxglove', 'gait', 'hil', 'planner', 'recorder', 'reflex', 'sim', 'viewer', 'vision', 'router', 'operator', 'run')),
    'LOCKSTEP_ACK': ('sim/ack', 'data', ('planner', 'vision', 'reflex'), ('bridge', 'console', 'foxglove', 'gait', 'hil', 'planner', 'recorder', 'reflex', 'sim', 'viewer', 'vision', 'router', 'operator', 'run')),
    'PATH': ('planner/path', 'data', ('planner',), ('bridge', 'console', 'foxglove', 'gait', 'hil', 'planner', 'recorder', 'reflex', 'sim', 'viewer', 'vision', 'router', 'operator', 'run')),
    'HEALTH': ('health/{service}', 'data', ('self',), ('bridge', 'console', 'foxglove', 'gait', 'hil', 'planner', 'recorder', 'reflex', 'sim', 'viewer', 'vision', 'router', 'operator', 'run')),
    'LOG': ('log/{service}', 'data', ('self',), ('bridge', 'console', 'foxglove', 'gait', 'hil', 'planner', 'recorder', 'reflex', 'sim', 'viewer', 'vision', 'router', 'operator', 'run')),
    'ALIVE': ('alive/{service}', 'liveliness', ('self',), ('bridge', 'console', 'foxglove', 'gait', 'hil', 'planner', 'recorder', 'reflex', 'sim', 'viewer', 'vision', 'router', 'operator', 'run')),
    'PARAMS': ('params/{service}', 'queryable', ('self',), ('operator', 'console', 'self')),
}
