/* Six leg controllers (the real leg logic) behind the host SPI fake. */
#ifndef FAKE_LEGS_H
#define FAKE_LEGS_H

#include <stdint.h>
#include "leg.h"
#include "leg_link.h"
#include "ragno_protocol.h"

typedef struct {
	leg_t leg;
	ll_slave_t slave;
	uint8_t spdr;		/* the byte the leg shifts out next */
	uint8_t foot_raw;
	uint8_t dead;		/* no leg on this select line: MISO 0xFF */
	uint8_t flip_reply;	/* XOR into every reply byte */
	uint8_t flip_cmd;	/* XOR into every command byte */
} fake_leg_t;

extern fake_leg_t fake_legs[RP_NUM_LEGS];

/* Fresh legs, hooked into the host HAL's SPI callbacks. */
void fake_legs_init(void);
/* The raw foot switch of leg i changes; its main loop reacts at once. */
void fake_legs_switch(int i, uint8_t closed);
/* Pulse widths leg i outputs now (0 = none). */
void fake_legs_widths(int i, uint16_t w[3]);

#endif
