/* Pulse schedule for the three servos of a leg (see servo.h). */
#include "servo.h"

void servo_init(servo_t *s)
{
	uint8_t i;

	for (i = 0; i < SERVO_CHANNELS; i++)
		s->width[i] = s->pending[i] = 0;
	s->fresh = 0;
	/* Start at the latch event, 100 us before the first frame. */
	s->phase = SERVO_CHANNELS + 1u;
	s->used = SERVO_PERIOD_US - 100u;
}

void servo_set(servo_t *s, const uint16_t width_us[SERVO_CHANNELS])
{
	uint8_t i;

	/* Called from the main loop while the interrupt may fire at any
	 * point: a set is only taken once it is whole. */
	s->fresh = 0;
	for (i = 0; i < SERVO_CHANNELS; i++)
		s->pending[i] = width_us[i];
	s->fresh = 1;
}

static uint16_t slot(uint16_t w)
{
	return w ? w : SERVO_EMPTY_SLOT_US;
}

static uint8_t high(const servo_t *s, uint8_t ch)
{
	return s->width[ch] ? (uint8_t)(1u << ch) : 0u;
}

uint16_t servo_step(servo_t *s, uint8_t *pins)
{
	uint16_t d;
	uint8_t i;

	if (s->phase < SERVO_CHANNELS) {
		d = slot(s->width[s->phase]);
		s->phase++;
		*pins = s->phase < SERVO_CHANNELS ? high(s, s->phase) : 0u;
		s->used = (uint16_t)(s->used + d);
		return d;
	}
	if (s->phase == SERVO_CHANNELS) {
		/* E3, pulses over: idle until just before the next frame. */
		d = (uint16_t)(SERVO_PERIOD_US - SERVO_LATCH_US - s->used);
		s->phase++;
		*pins = 0u;
		s->used = (uint16_t)(s->used + d);
		return d;
	}
	/* E4, SERVO_LATCH_US before the frame: latch a complete new set, so
	 * an order that came in the idle part goes out in the next frame. */
	d = (uint16_t)(SERVO_PERIOD_US - s->used);
	if (s->fresh) {
		for (i = 0; i < SERVO_CHANNELS; i++)
			s->width[i] = s->pending[i];
		s->fresh = 0;
	}
	s->phase = 0;
	s->used = 0;
	*pins = high(s, 0);
	return d;
}
