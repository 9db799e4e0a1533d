/* Leg controller logic: reflex, freeze and release, hold, relax, clamp. */
#include <string.h>
#include "hal_host.h"
#include "leg.h"
#include "ragno_protocol.h"
#include "runner.h"

static uint8_t send(leg_t *l, uint8_t mode, uint8_t hold, uint8_t relax,
		    uint16_t r0, uint16_t r1, uint16_t r2)
{
	ll_cmd_t c;
	uint8_t b[LL_SIZE];

	c.mode = mode;
	c.hold = hold;
	c.relax = relax;
	c.ref[0] = r0;
	c.ref[1] = r1;
	c.ref[2] = r2;
	ll_pack_cmd(&c, b);
	return leg_on_transfer(l, b, LL_SIZE);
}

static uint8_t status(const leg_t *l)
{
	uint8_t b[LL_SIZE];
	ll_reply_t r;

	leg_reply(l, b);
	return ll_unpack_reply(b, &r) ? r.status : 0xFF;
}

TEST(leg_starts_without_pulses)
{
	leg_t l;
	uint16_t w[3];

	leg_init(&l);
	leg_servo_widths(&l, w);
	CHECK_EQ(w[0] | w[1] | w[2], 0);
	CHECK(status(&l) & LL_ST_NO_REFS);
	CHECK(status(&l) & LL_ST_RELAXED);
}

TEST(leg_follows_refs_within_hard_limits)
{
	leg_t l;
	uint16_t w[3];

	leg_init(&l);
	CHECK(send(&l, RP_REFLEX_MODE_STANCE, 0, 0, 100, 1500, 4000));
	leg_servo_widths(&l, w);
	CHECK_EQ(w[0], RP_PULSE_ABS_MIN_US);
	CHECK_EQ(w[1], 1500);
	CHECK_EQ(w[2], RP_PULSE_ABS_MAX_US);
	CHECK_EQ(status(&l) & (LL_ST_NO_REFS | LL_ST_RELAXED), 0);
}

TEST(leg_swing_touchdown_blocks_and_freezes)
{
	leg_t l;
	uint16_t w[3];

	leg_init(&l);
	CHECK(send(&l, RP_REFLEX_MODE_SWING, 0, 0, 1400, 1500, 1600));
	leg_on_switch(&l, 1, 100);		/* unexpected obstacle */
	CHECK(l.blocked);
	CHECK(status(&l) & LL_ST_BLOCKED);
	CHECK(status(&l) & LL_ST_FOOT);
	/* later references are ignored until the host releases the leg */
	CHECK(send(&l, RP_REFLEX_MODE_SWING, 0, 0, 1000, 1000, 1000));
	CHECK(send(&l, RP_REFLEX_MODE_STANCE, 0, 0, 1000, 1000, 1000));
	leg_servo_widths(&l, w);
	CHECK_EQ(w[0], 1400);
	CHECK_EQ(w[2], 1600);
	CHECK(send(&l, RP_REFLEX_MODE_RELEASE, 0, 0, 1100, 1200, 1300));
	CHECK(!l.blocked);
	leg_servo_widths(&l, w);
	CHECK_EQ(w[0], 1100);
	CHECK_EQ(w[2], 1300);
}

TEST(leg_stance_contact_does_not_block)
{
	leg_t l;

	leg_init(&l);
	CHECK(send(&l, RP_REFLEX_MODE_STANCE, 0, 0, 1500, 1500, 1500));
	leg_on_switch(&l, 1, 10);
	CHECK(!l.blocked);
	CHECK(status(&l) & LL_ST_FOOT);
}

TEST(leg_liftoff_bounce_is_not_a_touchdown)
{
	leg_t l;
	uint16_t t;

	leg_init(&l);
	CHECK(send(&l, RP_REFLEX_MODE_STANCE, 0, 0, 1500, 1500, 1500));
	leg_on_switch(&l, 1, 0);			/* standing */
	CHECK(send(&l, RP_REFLEX_MODE_SWING, 0, 0, 1500, 1500, 1500));
	/* lift-off: the switch chatters for 15 ms */
	for (t = 1; t < 15; t++)
		leg_on_switch(&l, t & 1, t);
	CHECK(!l.blocked);
	for (; t < 60; t++)
		leg_on_switch(&l, 0, t);		/* in the air */
	CHECK(!l.foot);
	leg_on_switch(&l, 1, 61);			/* obstacle */
	CHECK(l.blocked);
}

TEST(leg_already_down_when_swing_starts_is_not_blocked)
{
	leg_t l;

	leg_init(&l);
	leg_on_switch(&l, 1, 0);
	CHECK(send(&l, RP_REFLEX_MODE_SWING, 0, 0, 1500, 1500, 1500));
	leg_on_switch(&l, 1, 5);
	CHECK(!l.blocked);
}

TEST(leg_hold_keeps_and_relax_stops_pulses)
{
	leg_t l;
	uint16_t w[3];

	leg_init(&l);
	CHECK(send(&l, RP_REFLEX_MODE_STANCE, 0, 0, 1300, 1400, 1500));
	CHECK(send(&l, RP_REFLEX_MODE_STANCE, 1, 0, 2000, 2000, 2000));
	leg_servo_widths(&l, w);
	CHECK_EQ(w[0], 1300);
	CHECK(send(&l, RP_REFLEX_MODE_STANCE, 0, 1, 2000, 2000, 2000));
	leg_servo_widths(&l, w);
	CHECK_EQ(w[0] | w[1] | w[2], 0);
	CHECK(status(&l) & LL_ST_RELAXED);
	CHECK(send(&l, RP_REFLEX_MODE_STANCE, 0, 0, 1600, 1600, 1600));
	leg_servo_widths(&l, w);
	CHECK_EQ(w[1], 1600);
}

TEST(leg_drops_corrupt_and_short_transfers)
{
	leg_t l;
	uint8_t b[LL_SIZE];
	ll_cmd_t c = {0, 0, 0, {1700, 1700, 1700}};
	uint16_t w[3];

	leg_init(&l);
	CHECK(send(&l, RP_REFLEX_MODE_STANCE, 0, 0, 1500, 1500, 1500));
	ll_pack_cmd(&c, b);
	b[2] ^= 0x40;
	CHECK(!leg_on_transfer(&l, b, LL_SIZE));
	CHECK(status(&l) & LL_ST_RX_ERROR);
	b[2] ^= 0x40;
	CHECK(!leg_on_transfer(&l, b, LL_SIZE - 1));
	CHECK(!leg_on_transfer(&l, b, LL_SIZE + 1));
	leg_servo_widths(&l, w);
	CHECK_EQ(w[0], 1500);
	CHECK(leg_on_transfer(&l, b, LL_SIZE));
	CHECK_EQ(status(&l) & LL_ST_RX_ERROR, 0);
}

TEST(leg_poll_drives_the_hal)
{
	leg_t l;
	ll_cmd_t c = {RP_REFLEX_MODE_SWING, 0, 0, {1200, 1300, 1400}};
	ll_reply_t r;
	int i;

	leg_init(&l);
	host.adc[0] = 100;
	host.adc[1] = 200;
	host.adc[2] = 300;
	for (i = 0; i < 6; i++)
		leg_poll(&l);
	ll_pack_cmd(&c, host.slave_rx);
	host.slave_n = LL_SIZE;
	leg_poll(&l);
	CHECK_EQ(host.servo[0], 1200);
	CHECK_EQ(host.servo[2], 1400);
	CHECK(ll_unpack_reply(host.slave_tx, &r));
	CHECK_EQ(r.pot[0], 100);
	CHECK_EQ(r.pot[2], 300);
	host.foot = 1;
	host.slave_selected = 1;	/* reply update must wait for SS */
	leg_poll(&l);
	CHECK(l.blocked);
	CHECK(ll_unpack_reply(host.slave_tx, &r));
	CHECK_EQ(r.status & LL_ST_BLOCKED, 0);
	host.slave_selected = 0;
	leg_poll(&l);
	CHECK(ll_unpack_reply(host.slave_tx, &r));
	CHECK(r.status & LL_ST_BLOCKED);
}
