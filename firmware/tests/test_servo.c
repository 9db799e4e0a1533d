/* The three-channel software servo pulse schedule (leg/servo.c). */
#include "runner.h"
#include "servo.h"

/* Runs the schedule for `frames` frames; records each channel's last
 * pulse width, the frame period and whether two pins were ever high. */
typedef struct {
	uint32_t width[3];
	uint32_t period;
	int overlap;
	int pulses[3];
} trace_t;

static void run(servo_t *s, int events, trace_t *t)
{
	uint32_t now = 0, rise[3] = {0, 0, 0}, last_e0 = 0;
	uint8_t pins = 0, next;
	int e, ch;

	for (ch = 0; ch < 3; ch++) {
		t->width[ch] = 0;
		t->pulses[ch] = 0;
	}
	t->period = 0;
	t->overlap = 0;
	for (e = 0; e < events; e++) {
		uint16_t d = servo_step(s, &next);

		now += d;
		/* apply `next` at `now` */
		for (ch = 0; ch < 3; ch++) {
			uint8_t was = pins >> ch & 1, is = next >> ch & 1;

			if (!was && is)
				rise[ch] = now;
			if (was && !is) {
				t->width[ch] = now - rise[ch];
				t->pulses[ch]++;
			}
		}
		if (s->phase == 0) {
			if (last_e0)
				t->period = now - last_e0;
			last_e0 = now;
		}
		pins = next;
		if ((pins & (pins - 1)) != 0)
			t->overlap = 1;
	}
}

TEST(servo_pulses_have_the_set_widths_at_50_hz)
{
	servo_t s;
	trace_t t;
	const uint16_t w[3] = {900, 1500, 2100};

	servo_init(&s);
	servo_set(&s, w);
	run(&s, 5 * 10, &t);
	CHECK_EQ(t.width[0], 900);
	CHECK_EQ(t.width[1], 1500);
	CHECK_EQ(t.width[2], 2100);
	CHECK_EQ(t.period, SERVO_PERIOD_US);
	CHECK(!t.overlap);
	CHECK(t.pulses[0] >= 8);
}

TEST(servo_extreme_widths_fit_the_frame)
{
	servo_t s;
	trace_t t;
	const uint16_t w[3] = {2500, 2500, 2500};

	servo_init(&s);
	servo_set(&s, w);
	run(&s, 40, &t);
	CHECK_EQ(t.width[2], 2500);
	CHECK_EQ(t.period, SERVO_PERIOD_US);
}

TEST(servo_zero_width_means_no_pulse)
{
	servo_t s;
	trace_t t;
	const uint16_t w[3] = {0, 1500, 0};

	servo_init(&s);
	servo_set(&s, w);
	run(&s, 40, &t);
	CHECK_EQ(t.pulses[0], 0);
	CHECK_EQ(t.pulses[2], 0);
	CHECK_EQ(t.width[1], 1500);
	CHECK_EQ(t.period, SERVO_PERIOD_US);
}

TEST(servo_new_widths_wait_for_the_next_frame)
{
	servo_t s;
	uint8_t pins;
	const uint16_t a[3] = {1000, 1000, 1000};
	const uint16_t b[3] = {2000, 2000, 2000};

	servo_init(&s);
	servo_set(&s, a);
	servo_step(&s, &pins);		/* to E0 of frame 1 */
	CHECK_EQ(s.phase, 0);
	servo_set(&s, b);		/* mid-frame: must not tear */
	CHECK_EQ(servo_step(&s, &pins), 1000);
	CHECK_EQ(servo_step(&s, &pins), 1000);
	CHECK_EQ(servo_step(&s, &pins), 1000);
	CHECK_EQ(servo_step(&s, &pins),
		 SERVO_PERIOD_US - SERVO_LATCH_US - 3000);
	CHECK_EQ(servo_step(&s, &pins), SERVO_LATCH_US);
	CHECK_EQ(servo_step(&s, &pins), 2000);
}

/* An order that comes in the idle part of a frame (after the last pulse)
 * goes out in the very next frame, not the one after. */
TEST(servo_order_in_the_idle_part_goes_out_next_frame)
{
	servo_t s;
	uint8_t pins;
	const uint16_t a[3] = {1000, 1000, 1000};
	const uint16_t b[3] = {2000, 1800, 1600};

	servo_init(&s);
	servo_set(&s, a);
	servo_step(&s, &pins);		/* E4 -> E0 */
	servo_step(&s, &pins);		/* E0 -> E1 */
	servo_step(&s, &pins);		/* E1 -> E2 */
	servo_step(&s, &pins);		/* E2 -> E3 */
	CHECK_EQ(servo_step(&s, &pins), /* E3 -> E4: idle */
		 SERVO_PERIOD_US - SERVO_LATCH_US - 3000);
	CHECK_EQ(pins, 0);
	servo_set(&s, b);		/* now, 16.8 ms before the frame */
	CHECK_EQ(servo_step(&s, &pins), SERVO_LATCH_US); /* E4 -> E0 */
	CHECK_EQ(pins, 1);
	CHECK_EQ(servo_step(&s, &pins), 2000);
	CHECK_EQ(servo_step(&s, &pins), 1800);
	CHECK_EQ(servo_step(&s, &pins), 1600);
}
