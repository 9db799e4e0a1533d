/* libFuzzer: leg controller logic and the servo schedule on hostile SPI. */
#include <stdlib.h>
#include <string.h>
#include "leg.h"
#include "leg_link.h"
#include "ragno_protocol.h"
#include "servo.h"

#define REQUIRE(c)				\
	do {					\
		if (!(c))			\
			abort();		\
	} while (0)

/*
 * The input is a script: each step's first byte picks a select window of
 * 0..15 bytes (low nibble), a foot switch level (bit 4), a time step (bits
 * 5-7, x 3 ms), then the window's bytes, as the master's MOSI line.
 * Properties: no pulse ever leaves the hard range or the 20 ms frame, the
 * reply is always a valid transfer, a block only ever starts in SWING,
 * and only RELEASE ends it.
 */
int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
	leg_t l;
	ll_slave_t s;
	servo_t sv;
	size_t i = 0;
	uint16_t now = 0, w[3];
	uint8_t tx[LL_SIZE], pins, k;
	uint32_t clock_us = 0, last_e0 = 0;

	leg_init(&l);
	servo_init(&sv);
	memset(&s, 0, sizeof(s));
	leg_reply(&l, ll_slave_tx(&s));
	while (i < size) {
		uint8_t ctl = data[i++], n = ctl & 0x0F, was = l.blocked;
		uint8_t mode_before = l.mode, accepted = 0;
		ll_reply_t r;

		for (k = 0; k < n && i < size; k++)
			ll_slave_byte(&s, data[i++]);
		if (s.idx) {
			uint8_t rx[LL_SIZE];
			uint8_t got = s.idx;

			memcpy(rx, s.rx, sizeof(rx));
			s.idx = 0;
			accepted = leg_on_transfer(&l, rx, got);
			REQUIRE(!accepted || got == LL_SIZE);
		}
		if (was && l.blocked == 0)
			REQUIRE(accepted && l.mode == RP_REFLEX_MODE_RELEASE);
		now = (uint16_t)(now + 3u * (ctl >> 5));
		was = l.blocked;
		mode_before = l.mode;
		leg_on_switch(&l, (ctl >> 4) & 1, now);
		if (!was && l.blocked)
			REQUIRE(mode_before == RP_REFLEX_MODE_SWING);
		leg_reply(&l, tx);
		REQUIRE(ll_unpack_reply(tx, &r));
		memcpy(ll_slave_tx(&s), tx, sizeof(tx));
		leg_servo_widths(&l, w);
		for (k = 0; k < 3; k++)
			REQUIRE(w[k] == 0 || (w[k] >= RP_PULSE_ABS_MIN_US &&
					      w[k] <= RP_PULSE_ABS_MAX_US));
		servo_set(&sv, w);
		for (k = 0; k < 4; k++) {
			clock_us += servo_step(&sv, &pins);
			REQUIRE((pins & (pins - 1)) == 0);
			if (sv.phase == 0) {	/* a frame starts: 50 Hz */
				REQUIRE(!last_e0 ||
					clock_us - last_e0 == SERVO_PERIOD_US);
				last_e0 = clock_us;
			}
		}
	}
	return 0;
}
