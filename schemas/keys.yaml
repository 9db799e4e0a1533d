# The one registry of Zenoh key expressions (docs/design.md §3). `make proto` generates
# ragno/msgs/keys.py and docs/keys.md from it; code uses those constants, never key
# strings.
#
# key:   template under ragno/{robot}/ ; {service} is filled per service
# type:  protobuf full name (ragno.* from schemas/ragno/msgs, foxglove.* well-known)
# qos:   one of the profiles below
# rate:  nominal Hz (0 = on event)
# put:   roles that may publish it (for liveliness: declare the token; for a queryable:
#        serve it); sub: roles that may subscribe (liveliness: watch; queryable: query).
#        A role is a certificate's common name (docs/security.md); `self` is the service
#        named in the key, `all` every role, other names are groups from `roles` below.
#        `tools/codegen.py` turns them into the router's access-control policy.
# max_bytes: the largest payload a receiver decodes on the key (default max_bytes_default
#        below); a larger one is rejected unparsed and counted, so a 10 MB message cannot
#        grow a service's memory.
robot_default: ragno1
max_bytes_default: 65536

# The roles of the secure mode (`ragno secure init`): one certificate each, CN = the name.
# Every service is a role of its own; `operator` is a person at `ragno params` (and the
# other CLI tools), `run` is `ragno run` playing a scenario. Groups name sets of roles.
roles:
  services: [bridge, console, foxglove, gait, hil, planner, recorder, reflex, sim, viewer, vision]
  others: [router, operator, run]
  groups:
    robot: [sim, bridge, hil]
    commanders: [operator, console, planner, foxglove, run]
    setters: [operator, console]

qos:
  command:  {reliability: reliable, priority: interactive_high, express: true, congestion: block}
  event:    {reliability: reliable, priority: interactive_high, express: true, congestion: block}
  # 50 Hz state and 1-10 Hz data block rather than drop: "drop" loses samples at the
  # publisher even on loopback, and the recorder must not lose any. Only the camera
  # (bulk) drops frames under congestion.
  state:    {reliability: reliable, priority: data_high, express: true, congestion: block}
  # State sent in one Zenoh batch a tick: queued (each express put is a write()), then
  # flushed with the tick's last message, express at the same priority: sim/clock after
  # the robot's state, state/odometry after gait/phase. Receivers see the same order.
  batched:  {reliability: reliable, priority: data_high, express: false, congestion: block}
  data:     {reliability: reliable, priority: data, express: false, congestion: block}
  bulk:     {reliability: best_effort, priority: data_low, express: false, congestion: drop}

keys:
  CMD_JOINTS:     {key: cmd/joints,       type: ragno.JointCommand,    qos: command, rate: 50,  producer: gait,    consumers: [sim, bridge, hil], put: [gait], sub: all}
  CMD_VELOCITY:   {key: cmd/velocity,     type: ragno.VelocityCommand, qos: command, rate: 10,  producer: "planner, console, foxglove", consumers: [gait], put: [commanders], sub: all}
  CMD_PATH:       {key: cmd/path,         type: ragno.Path,            qos: command, rate: 0,   producer: "mission, console", consumers: [planner], put: [commanders], sub: all}
  CMD_GAIT:       {key: cmd/gait,         type: ragno.GaitCommand,     qos: command, rate: 0,   producer: "planner, console", consumers: [gait], put: [commanders], sub: all}
  STATE_JOINTS:   {key: state/joints,     type: ragno.JointState,      qos: batched, rate: 50,  producer: sim,     consumers: [gait, reflex, viewer, recorder, console], put: [robot], sub: all}
  STATE_CONTACTS: {key: state/contacts,   type: ragno.FootContacts,    qos: batched, rate: 50,  producer: sim,     consumers: [gait, reflex, viewer, console], put: [robot], sub: all}
  STATE_IMU:      {key: state/imu,        type: ragno.Imu,             qos: batched, rate: 50,  producer: sim,     consumers: [gait, viewer], put: [robot], sub: all}
  STATE_ODOM:     {key: state/odometry,   type: ragno.BodyPose,        qos: state,   rate: 50,  producer: gait,    consumers: [planner, viewer, console], put: [gait], sub: all}
  STATE_POSE:     {key: state/pose,       type: ragno.BodyPose,        qos: state,   rate: 10,  producer: vision,  consumers: [planner, viewer, console], put: [vision], sub: all}
  TRUTH_POSE:     {key: truth/pose,       type: ragno.BodyPose,        qos: data,    rate: 50,  producer: sim,     consumers: [evaluation, viewer, console], put: [sim, hil], sub: all}
  SIM_CLOCK:      {key: sim/clock,        type: ragno.Clock,           qos: state,   rate: 50,  producer: sim,     consumers: [gait, planner, console], put: [sim, hil], sub: all}
  GAIT_PHASE:     {key: gait/phase,       type: ragno.GaitPhase,       qos: batched, rate: 50,  producer: gait,    consumers: [reflex, planner, viewer, console], put: [gait], sub: all}
  REFLEX_EVENTS:  {key: reflex/events,    type: ragno.ReflexEvent,     qos: event,   rate: 0,   producer: reflex,  consumers: [gait, planner, console], put: [reflex], sub: all}
  CAMERA_IMAGE:   {key: camera/image,     type: foxglove.CompressedImage, qos: bulk, rate: 10,  producer: sim,     consumers: [vision, viewer, console], put: [sim], sub: all, max_bytes: 8388608}
  OBSTACLES:      {key: vision/obstacles, type: ragno.Obstacles,       qos: data,    rate: 10,  producer: vision,  consumers: [planner, console], put: [vision], sub: all}
  MAP:            {key: planner/map,      type: ragno.OccupancyGrid,   qos: data,    rate: 2,   producer: planner, consumers: [viewer, console, recorder], put: [planner], sub: all, max_bytes: 1048576}
  LOCKSTEP_ACK:   {key: sim/ack,          type: ragno.LockstepAck,     qos: state,   rate: 50,  producer: "planner, vision, reflex", consumers: [sim], put: [planner, vision, reflex], sub: all}
  PATH:           {key: planner/path,     type: ragno.Path,            qos: data,    rate: 1,   producer: planner, consumers: [viewer, console], put: [planner], sub: all}
  HEALTH:         {key: "health/{service}", type: ragno.Health,       qos: data,    rate: 1,   producer: any,     consumers: [launcher, viewer, console], put: [self], sub: all}
  LOG:            {key: "log/{service}",  type: foxglove.Log,          qos: data,    rate: 0,   producer: any,     consumers: [recorder], put: [self], sub: all}
  # Not published: liveliness tokens and parameter queryables, one per service.
  ALIVE:          {key: "alive/{service}", type: liveliness,           qos: data,    rate: 0,   producer: any,     consumers: [launcher, console], put: [self], sub: all}
  PARAMS:         {key: "params/{service}", type: queryable,           qos: command, rate: 0,   producer: any,     consumers: [cli], put: [self], sub: [setters, self]}
