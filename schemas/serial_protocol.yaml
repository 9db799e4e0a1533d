# The Ragno serial link (host <-> ATmega128 master over Bluetooth RS-232): the ONE
# declaration of every frame. ragno/link/protocol.py reads it at import time and
# tools/codegen_serial.py generates firmware/common/ragno_protocol.h and the frame
# tables in docs/protocol.md from it; a test fails when either drifts.
#
# Wire format of every frame (all multi-byte fields little-endian, CRC included):
#   SYNC0 SYNC1 TYPE LEN SEQ PAYLOAD[LEN] CRC_LO CRC_HI
# TYPE fixes LEN (the paper's "flag defines order type and frame length"); LEN is
# sent anyway so a corrupted TYPE that names another frame is caught at once.
# CRC = CRC-16/CCITT-FALSE over TYPE, LEN, SEQ and PAYLOAD (not the sync bytes).
#
# Field types: u8 u16 i16 u32; bits (COUNT booleans packed LSB-first into
# ceil(COUNT/8) bytes, unused bits zero). Optional keys: count (array length),
# min/max (allowed range, checked on encode and decode on both sides), enum / flags
# (named values below; flags reserve every undeclared bit as zero), unit, doc.
# A count, min or max may name a constant. replies: the frames the master may answer
# an order with; every reply carries the SEQ of the order it answers.

protocol_version: 1
baud: 115200
# 8 data bits, no parity, 1 stop bit: 10 bit times per byte on the wire.
bits_per_byte: 10
sync: [0xA5, 0x5A]
crc:
  name: CRC-16/CCITT-FALSE
  width: 16
  poly: 0x1021
  init: 0xFFFF
  refin: false
  refout: false
  xorout: 0x0000
  check: 0x29B1     # CRC of the ASCII bytes "123456789"
  byte_order: little

constants:
  NUM_LEGS: 6
  JOINTS_PER_LEG: 3
  NUM_SERVOS: 18
  # The HS-645MG range from the paper: 0.9-2.1 ms, neutral 1.5 ms.
  PULSE_MIN_US: 900
  PULSE_NEUTRAL_US: 1500
  PULSE_MAX_US: 2100
  # Hard bounds: configured limits must lie inside them and the leg controller
  # clamps to them again, whatever the master sends.
  PULSE_ABS_MIN_US: 500
  PULSE_ABS_MAX_US: 2500
  OFFSET_MAX_US: 400
  WATCHDOG_MIN_MS: 20
  WATCHDOG_MAX_MS: 10000
  WATCHDOG_DEFAULT_MS: 250
  ADC_MAX: 1023

# Cross-field checks, by name; both codecs implement each one.
rules:
  limits_ordered: min_us[i] <= max_us[i] for every servo i

enums:
  ReflexMode:
    doc: Per-leg foot-switch reflex mode sent with every SET_REFS.
    values:
      STANCE: {value: 0, doc: the foot switch does not block the leg}
      SWING: {value: 1, doc: a closing foot switch blocks the leg at once (layer 3 reflex)}
      RELEASE: {value: 2, doc: clear the leg's block and follow references as in STANCE}
  NakCode:
    doc: Why an order was refused (NAK payload).
    values:
      BAD_VALUE: {value: 1, doc: a field is out of range (mode, limits, watchdog); nothing was applied}
      NOT_AN_ORDER: {value: 2, doc: the frame type is valid but is a master-to-host frame}
      BUSY: {value: 3, doc: the previous configuration is still being written to EEPROM; retry}
  ConfigSource:
    doc: Where the master's active configuration came from.
    values:
      DEFAULTS: {value: 0, doc: built-in defaults (no valid EEPROM copy, never configured)}
      EEPROM: {value: 1, doc: loaded from EEPROM at boot (CRC checked)}
      HOST: {value: 2, doc: pushed by the host with CONFIG since boot}

flags:
  Status:
    doc: Master state at the time of the measurement (not latched).
    bits:
      WATCHDOG: {bit: 0, doc: "no servo order (SET_REFS, HOLD, RELAX) for watchdog_ms; legs hold position"}
      HOLD: {bit: 1, doc: held by a HOLD order until the next SET_REFS}
      RELAXED: {bit: 2, doc: servo pulses off (RELAX order) until the next SET_REFS}
      CONFIG_DEFAULT: {bit: 3, doc: running on the built-in default configuration}
      NO_REFS: {bit: 4, doc: no SET_REFS since boot; servos get no pulses yet}
      EEPROM_BUSY: {bit: 5, doc: a configuration is being written to EEPROM}
  Errors:
    doc: Error events latched since the previous MEASUREMENT (cleared by reporting them).
    bits:
      RX_OVERFLOW: {bit: 0, doc: the UART receive ring overflowed; bytes were lost}
      UART_ERROR: {bit: 1, doc: UART framing or data-overrun error}
      BAD_FRAME: {bit: 2, doc: a frame was dropped (CRC, length or type error)}
      TX_OVERFLOW: {bit: 3, doc: a reply did not fit the transmit ring and was dropped}
      CLAMPED: {bit: 4, doc: a reference was clamped to its configured limits}
      LEG_LINK: {bit: 5, doc: a leg SPI transfer failed its checksum (see leg_faults)}
      EEPROM: {bit: 6, doc: the EEPROM configuration was invalid at boot or failed to verify}
      WATCHDOG_TRIPPED: {bit: 7, doc: the command watchdog fired}

frames:
  # ---- orders: host -> master ------------------------------------------------
  - name: SET_REFS
    id: 0x10
    direction: host_to_master
    replies: [NAK]    # only when a mode is invalid; silent on success
    doc: >-
      References of all 18 servos and the reflex mode of each leg. The master adds
      the calibration offset, clamps to the configured limits and hands the result
      to the six legs at once. Leaves HOLD, RELAXED and WATCHDOG.
    fields:
      - {name: pulses_us, type: u16, count: NUM_SERVOS, unit: us,
         doc: "servo pulse width, leg-major: index 3*leg + joint"}
      - {name: modes, type: u8, count: NUM_LEGS, enum: ReflexMode, doc: reflex mode of each leg}
  - name: STATE_REQUEST
    id: 0x11
    direction: host_to_master
    replies: [MEASUREMENT]
    doc: Ask for the latest measurements (the paper's one-flag state request).
    fields: []
  - name: HOLD
    id: 0x12
    direction: host_to_master
    replies: [ACK]
    doc: Hold every servo at its current reference until the next SET_REFS.
    fields: []
  - name: RELAX
    id: 0x13
    direction: host_to_master
    replies: [ACK]
    doc: Stop the servo pulses (servos go limp) until the next SET_REFS.
    fields: []
  - name: CONFIG
    id: 0x14
    direction: host_to_master
    replies: [ACK, NAK]
    rules: [limits_ordered]
    doc: >-
      Calibration and limits. Applied atomically (all or nothing) and stored in
      EEPROM. The pulse reaching servo i is clamp(pulses_us[i] + offsets_us[i],
      min_us[i], max_us[i]).
    fields:
      - {name: offsets_us, type: i16, count: NUM_SERVOS, min: -OFFSET_MAX_US,
         max: OFFSET_MAX_US, unit: us, doc: calibration offset added to each reference}
      - {name: min_us, type: u16, count: NUM_SERVOS, min: PULSE_ABS_MIN_US,
         max: PULSE_ABS_MAX_US, unit: us, doc: lowest pulse each servo may get}
      - {name: max_us, type: u16, count: NUM_SERVOS, min: PULSE_ABS_MIN_US,
         max: PULSE_ABS_MAX_US, unit: us, doc: highest pulse each servo may get}
      - {name: watchdog_ms, type: u16, min: WATCHDOG_MIN_MS, max: WATCHDOG_MAX_MS,
         unit: ms, doc: "hold position when no servo order (SET_REFS, HOLD, RELAX) arrives for this long"}
  - name: CONFIG_READ
    id: 0x15
    direction: host_to_master
    replies: [CONFIG_DATA]
    doc: Read the active configuration back with its CRC.
    fields: []
  - name: VERSION
    id: 0x16
    direction: host_to_master
    replies: [VERSION_INFO]
    doc: Ask for the firmware and protocol versions.
    fields: []
  - name: PING
    id: 0x17
    direction: host_to_master
    replies: [PONG]
    doc: Link check; the token comes back unchanged in PONG.
    fields:
      - {name: token, type: u32, doc: any value, echoed}

  # ---- replies: master -> host -----------------------------------------------
  - name: MEASUREMENT
    id: 0x80
    direction: master_to_host
    replies: []
    doc: >-
      The robot state (answer to STATE_REQUEST; SEQ is the request's). The master
      exchanges with all six legs on receiving the request, so joint readings, foot
      switches and blocks are from that exchange (each leg's reply was prepared
      after its previous transfer); the body sensors come from the master's ADC.
    fields:
      - {name: pots, type: u16, count: NUM_SERVOS, max: ADC_MAX,
         doc: "joint potentiometers, 10-bit ADC, leg-major: index 3*leg + joint"}
      - {name: foot_switches, type: bits, count: NUM_LEGS, doc: true = foot switch closed}
      - {name: accel_x, type: u16, max: ADC_MAX, doc: accelerometer x (raw 10-bit ADC)}
      - {name: accel_y, type: u16, max: ADC_MAX, doc: accelerometer y (raw 10-bit ADC)}
      - {name: gyro, type: u16, max: ADC_MAX, doc: yaw-rate gyro (raw 10-bit ADC)}
      - {name: blocked, type: bits, count: NUM_LEGS, doc: true = leg blocked by its foot-switch reflex}
      - {name: leg_faults, type: bits, count: NUM_LEGS,
         doc: "true = the last SPI exchange with the leg failed a checksum, either way (readings stale)"}
      - {name: status, type: u8, flags: Status}
      - {name: errors, type: u8, flags: Errors}
      - {name: refs_seq, type: u8, doc: SEQ of the last SET_REFS applied}
  - name: ACK
    id: 0x81
    direction: master_to_host
    replies: []
    doc: The order with this SEQ was applied.
    fields:
      - {name: order, type: u8, doc: TYPE of the acknowledged order}
  - name: NAK
    id: 0x82
    direction: master_to_host
    replies: []
    doc: The order with this SEQ was refused; nothing of it was applied.
    fields:
      - {name: order, type: u8, doc: TYPE of the refused order}
      - {name: code, type: u8, enum: NakCode}
  - name: CONFIG_DATA
    id: 0x83
    direction: master_to_host
    replies: []
    rules: [limits_ordered]
    doc: >-
      The active configuration (answer to CONFIG_READ). config_crc is the
      CRC-16/CCITT-FALSE of the first 110 payload bytes, exactly the payload of the
      CONFIG frame that would set this configuration.
    fields:
      - {name: offsets_us, type: i16, count: NUM_SERVOS, min: -OFFSET_MAX_US,
         max: OFFSET_MAX_US, unit: us}
      - {name: min_us, type: u16, count: NUM_SERVOS, min: PULSE_ABS_MIN_US,
         max: PULSE_ABS_MAX_US, unit: us}
      - {name: max_us, type: u16, count: NUM_SERVOS, min: PULSE_ABS_MIN_US,
         max: PULSE_ABS_MAX_US, unit: us}
      - {name: watchdog_ms, type: u16, min: WATCHDOG_MIN_MS, max: WATCHDOG_MAX_MS, unit: ms}
      - {name: config_crc, type: u16, doc: CRC of the configuration fields above}
      - {name: source, type: u8, enum: ConfigSource}
  - name: VERSION_INFO
    id: 0x84
    direction: master_to_host
    replies: []
    doc: Firmware identity. schema_crc identifies this file's content (see docs).
    fields:
      - {name: protocol, type: u8, doc: protocol_version of the spec the firmware was built from}
      - {name: fw_major, type: u8}
      - {name: fw_minor, type: u8}
      - {name: fw_patch, type: u8}
      - {name: schema_crc, type: u16, doc: CRC-16 of the canonical spec (see docs/protocol.md)}
  - name: PONG
    id: 0x85
    direction: master_to_host
    replies: []
    doc: Answer to PING.
    fields:
      - {name: token, type: u32, doc: the PING's token}
