/* Leg controller logic: SPI orders, the foot-switch reflex, servo widths. */
#ifndef LEG_H
#define LEG_H

#include <stdint.h>
#include "leg_link.h"

/* The switch counts as open only after this long without a closed reading,
 * so contact bounce at lift-off never looks like a new touchdown, while a
 * closing switch is seen at once. */
#define LEG_OPEN_DEBOUNCE_MS 20u

typedef struct {
	uint16_t ref[3];	/* pulse widths output, us (when have_refs) */
	uint16_t pot[3];	/* latest potentiometer readings */
	uint16_t closed_ms;	/* last time the raw switch read closed */
	uint8_t mode;		/* reflex mode of the last good transfer */
	uint8_t have_refs;	/* references received since reset */
	uint8_t blocked;	/* reflex fired; cleared by RELEASE */
	uint8_t relaxed;	/* last transfer said relax */
	uint8_t foot;		/* debounced switch, 1 = closed */
	uint8_t rx_error;	/* the last transfer was dropped */
	uint8_t adc_ch;		/* channel being converted */
	uint8_t adc_run;	/* a conversion was started */
	uint8_t reply_dirty;	/* the reply must be rebuilt */
	uint16_t servo_w[3];	/* widths last handed to the servo timer */
} leg_t;

void leg_init(leg_t *l);
/* A select window ended with n bytes in rx; returns 1 when applied. */
uint8_t leg_on_transfer(leg_t *l, const uint8_t *rx, uint8_t n);
/* Raw switch level (1 = closed) sampled at now_ms. */
void leg_on_switch(leg_t *l, uint8_t raw_closed, uint16_t now_ms);
void leg_reply(const leg_t *l, uint8_t tx[LL_SIZE]);
/* What the servos should get: 0 (no pulse) when relaxed or never set. */
void leg_servo_widths(const leg_t *l, uint16_t w[3]);
/* One main-loop pass over the HAL (switch, SPI, ADC, servos). */
void leg_poll(leg_t *l);

#endif
