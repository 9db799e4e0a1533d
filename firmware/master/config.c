/* Master configuration: validation, clamping, EEPROM image and loading. */
#include "config.h"
#include "hal.h"
#include "rp_crc.h"

void mcfg_defaults(mcfg_t *c)
{
	uint8_t i;

	for (i = 0; i < RP_NUM_SERVOS; i++) {
		c->offset[i] = 0;
		c->min[i] = RP_PULSE_MIN_US;
		c->max[i] = RP_PULSE_MAX_US;
	}
	c->watchdog_ms = RP_WATCHDOG_DEFAULT_MS;
	c->source = RP_CONFIG_SOURCE_DEFAULTS;
}

uint8_t mcfg_from_payload(mcfg_t *c, const uint8_t *p)
{
	mcfg_t t;
	uint8_t i;

	for (i = 0; i < RP_NUM_SERVOS; i++) {
		t.offset[i] = rp_get_i16(p + RP_CONFIG_OFFSETS_US_OFF + 2 * i);
		t.min[i] = rp_get_u16(p + RP_CONFIG_MIN_US_OFF + 2 * i);
		t.max[i] = rp_get_u16(p + RP_CONFIG_MAX_US_OFF + 2 * i);
		if (t.offset[i] < RP_CONFIG_OFFSETS_US_MIN ||
		    t.offset[i] > RP_CONFIG_OFFSETS_US_MAX ||
		    t.min[i] < RP_CONFIG_MIN_US_MIN ||
		    t.min[i] > RP_CONFIG_MIN_US_MAX ||
		    t.max[i] < RP_CONFIG_MAX_US_MIN ||
		    t.max[i] > RP_CONFIG_MAX_US_MAX ||
		    t.min[i] > t.max[i])	/* rule limits_ordered */
			return 0;
	}
	t.watchdog_ms = rp_get_u16(p + RP_CONFIG_WATCHDOG_MS_OFF);
	if (t.watchdog_ms < RP_CONFIG_WATCHDOG_MS_MIN ||
	    t.watchdog_ms > RP_CONFIG_WATCHDOG_MS_MAX)
		return 0;
	t.source = c->source;
	*c = t;
	return 1;
}

void mcfg_to_payload(const mcfg_t *c, uint8_t *p)
{
	uint8_t i;

	for (i = 0; i < RP_NUM_SERVOS; i++) {
		rp_put_u16(p + RP_CONFIG_OFFSETS_US_OFF + 2 * i,
			   (uint16_t)c->offset[i]);
		rp_put_u16(p + RP_CONFIG_MIN_US_OFF + 2 * i, c->min[i]);
		rp_put_u16(p + RP_CONFIG_MAX_US_OFF + 2 * i, c->max[i]);
	}
	rp_put_u16(p + RP_CONFIG_WATCHDOG_MS_OFF, c->watchdog_ms);
}

uint16_t mcfg_crc(const mcfg_t *c)
{
	uint8_t p[RP_LEN_CONFIG];

	mcfg_to_payload(c, p);
	return rp_crc16(p, RP_LEN_CONFIG);
}

uint16_t mcfg_apply(const mcfg_t *c, uint8_t i, uint16_t ref,
		    uint8_t *clamped)
{
	int16_t off = c->offset[i];
	uint16_t v;

	/* Saturating 16-bit add: a 65535 us reference plus an offset must
	 * not wrap into the allowed range (and 32-bit math costs the AVR
	 * four times as much, 18 times per order). */
	if (off >= 0) {
		v = (uint16_t)(ref + (uint16_t)off);
		if (v < ref)
			v = 0xFFFFu;	/* wrapped */
	} else {
		uint16_t d = (uint16_t)-off;

		v = ref >= d ? (uint16_t)(ref - d) : 0u;
	}
	if (v < c->min[i]) {
		*clamped = 1;
		return c->min[i];
	}
	if (v > c->max[i]) {
		*clamped = 1;
		return c->max[i];
	}
	return v;
}

void mcfg_ee_image(const mcfg_t *c, uint8_t img[MCFG_EE_SIZE])
{
	img[0] = 'R';
	img[1] = 'G';
	img[2] = RP_PROTOCOL_VERSION;
	mcfg_to_payload(c, img + MCFG_EE_HEAD);
	rp_put_u16(img + MCFG_EE_HEAD + RP_LEN_CONFIG,
		   rp_crc16(img + MCFG_EE_HEAD, RP_LEN_CONFIG));
}

uint8_t mcfg_load(mcfg_t *c)
{
	uint8_t img[MCFG_EE_SIZE];
	uint8_t i;

	mcfg_defaults(c);
	for (i = 0; i < MCFG_EE_SIZE; i++)
		img[i] = hal_eeprom_read((uint16_t)(MCFG_EE_ADDR + i));
	/* An erased EEPROM (never configured) is not an error. */
	if (img[0] == 0xFF && img[1] == 0xFF)
		return 0;
	if (img[0] != 'R' || img[1] != 'G' ||
	    img[2] != RP_PROTOCOL_VERSION ||
	    rp_crc16(img + MCFG_EE_HEAD, RP_LEN_CONFIG) !=
	    rp_get_u16(img + MCFG_EE_HEAD + RP_LEN_CONFIG) ||
	    !mcfg_from_payload(c, img + MCFG_EE_HEAD))
		return 1;
	c->source = RP_CONFIG_SOURCE_EEPROM;
	return 0;
}
