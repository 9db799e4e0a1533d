/* Three servo pulses per 20 ms frame, one after the other, from one timer. */
#ifndef SERVO_H
#define SERVO_H

#include <stdint.h>

/*
 * On an SPI-slave ATmega8 only OC1A is a usable PWM pin (SS = PB2 = OC1B),
 * so the pulses are made in software: Timer1 runs free at 1 MHz (normal
 * mode, not the fast-PWM mode 14 that simavr 1.6 gets wrong) and its
 * compare-A interrupt walks this schedule. At each event the ISR first
 * writes the pins computed one event earlier (a constant latency, so the
 * widths are exact), then asks servo_step() for the next event:
 *
 *   E0 t=0       ch0 high                 (slot = width0)
 *   E1 t=w0      ch0 low, ch1 high        (slot = width1)
 *   E2 t=w0+w1   ch1 low, ch2 high        (slot = width2)
 *   E3 t=w0+w1+w2 all low, idle
 *   E4 t=20 ms - SERVO_LATCH_US   pins unchanged; latch new widths
 *
 * A width of 0 means no pulse on that channel (a 1 ms slot, pin low).
 * Widths set with servo_set() are latched at E4, just before the next
 * frame starts (so an order waits at most one frame, ~10 ms on average,
 * not the frame after next as when latched at E3), all three together:
 * servo_set() clears `fresh` before it writes and sets it after, so the
 * interrupt never takes a half-written set, and no critical section is
 * needed (the SPI interrupt is never held off). SERVO_LATCH_US leaves the
 * ISR time to compute E0's pins before E0.
 */
#define SERVO_CHANNELS 3u
#define SERVO_PERIOD_US 20000u
#define SERVO_EMPTY_SLOT_US 1000u
#define SERVO_LATCH_US 200u

typedef struct {
	uint16_t width[SERVO_CHANNELS];		/* this frame */
	volatile uint16_t pending[SERVO_CHANNELS]; /* latched at E4 */
	volatile uint8_t fresh;			/* pending is complete, new */
	uint16_t used;				/* us of this frame so far */
	uint8_t phase;				/* event just output */
} servo_t;

void servo_init(servo_t *s);
void servo_set(servo_t *s, const uint16_t width_us[SERVO_CHANNELS]);
/* Returns the us from the event just output to the next, and sets *pins to
 * the channel levels at that next event (bit i = channel i high). */
uint16_t servo_step(servo_t *s, uint8_t *pins);

#endif
