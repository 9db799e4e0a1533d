/* Master controller logic (ATmega128): orders, legs, sensors, watchdog. */
#ifndef MASTER_H
#define MASTER_H

#include <stdint.h>
#include "config.h"
#include "leg_link.h"
#include "ragno_protocol.h"
#include "rp_parser.h"

/* Legs are exchanged with at least this often, orders or not, so the
 * measurements stay fresh ("acquisition is performed periodically"). */
#define MASTER_CYCLE_MS 20u
/* After reset the legs may not be up for the first SPI cycles (an ATmega8
 * starts later than the master, up to ~65 ms with a slow start-up fuse):
 * link faults in this window are noted in leg_faults but not latched as
 * errors.LEG_LINK, so a healthy boot reports no error. */
#define MASTER_BOOT_MS 100u
/* Received bytes handled per main-loop pass: a flood of input must not
 * starve the watchdog, the SPI refresh or the EEPROM writer. */
#define MASTER_RX_BURST 64u

typedef struct {
	rp_parser_t parser;
	mcfg_t cfg;
	uint16_t raw_ref[RP_NUM_SERVOS];	/* as the host sent them */
	uint16_t out_ref[RP_NUM_SERVOS];	/* offset + clamp: to legs */
	uint8_t mode[RP_NUM_LEGS];
	uint8_t have_refs;	/* a SET_REFS since boot */
	uint8_t hold;		/* HOLD order */
	uint8_t relaxed;	/* RELAX order */
	uint8_t wdg;		/* command watchdog fired */
	uint8_t wdg_armed;	/* a servo order since boot */
	uint8_t refs_seq;	/* SEQ of the last SET_REFS applied */
	uint8_t errors;		/* RP_ERRORS_*, latched until reported */
	uint16_t last_order_ms;
	uint16_t last_cycle_ms;
	uint16_t boot_ms;	/* hal_millis() at init */
	uint8_t booting;	/* within MASTER_BOOT_MS of init */
	uint16_t pot[RP_NUM_SERVOS];
	uint8_t foot;		/* bit i: leg i foot switch closed */
	uint8_t blocked;	/* bit i: leg i blocked by its reflex */
	uint8_t leg_faults;	/* bit i: last exchange with leg i failed */
	uint16_t accel_x, accel_y, gyro;
	uint8_t adc_ch, adc_run;
	uint8_t ee_active;	/* EEPROM image being written */
	uint8_t ee_pos;
	uint8_t ee_img[MCFG_EE_SIZE];
	uint32_t bad_seen;	/* parser error total already flagged */
	uint8_t tx[RP_MAX_FRAME];
} master_t;

void master_init(master_t *m);
/* One main-loop pass. */
void master_poll(master_t *m);
/* Handles one complete, CRC-checked frame from the parser. */
void master_on_frame(master_t *m, const uint8_t *frame);
/* Exchanges one transfer with each of the six legs. */
void master_spi_cycle(master_t *m);

#endif
