/* Master configuration: calibration, limits, watchdog; EEPROM image. */
#ifndef MCFG_H
#define MCFG_H

#include <stdint.h>
#include "ragno_protocol.h"

typedef struct {
	int16_t offset[RP_NUM_SERVOS];	/* us added to each reference */
	uint16_t min[RP_NUM_SERVOS];	/* us, lowest pulse */
	uint16_t max[RP_NUM_SERVOS];	/* us, highest pulse */
	uint16_t watchdog_ms;
	uint8_t source;			/* RP_CONFIG_SOURCE_* */
} mcfg_t;

/* EEPROM image at address 0: 'R' 'G' protocol-version, the CONFIG payload,
 * CRC-16 of that payload (little-endian). */
#define MCFG_EE_ADDR 0u
#define MCFG_EE_HEAD 3u
#define MCFG_EE_SIZE (MCFG_EE_HEAD + RP_LEN_CONFIG + 2u)

void mcfg_defaults(mcfg_t *c);
/* Checks every field of a CONFIG payload against the spec's ranges and
 * rules; fills c only when all pass (all-or-nothing). Returns 1 if valid. */
uint8_t mcfg_from_payload(mcfg_t *c, const uint8_t *payload);
void mcfg_to_payload(const mcfg_t *c, uint8_t *payload);
uint16_t mcfg_crc(const mcfg_t *c);
/* The pulse servo i gets for reference ref: offset added, then clamped to
 * [min, max]. *clamped is set to 1 when the limits cut it. */
uint16_t mcfg_apply(const mcfg_t *c, uint8_t i, uint16_t ref,
		    uint8_t *clamped);
void mcfg_ee_image(const mcfg_t *c, uint8_t img[MCFG_EE_SIZE]);
/* Loads the EEPROM copy into c if it is intact and valid (source EEPROM),
 * else the defaults. Returns 1 when a copy existed but was invalid. */
uint8_t mcfg_load(mcfg_t *c);

#endif
