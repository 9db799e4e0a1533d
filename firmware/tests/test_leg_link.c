/* The 6-byte master <-> leg SPI transfer: packing, checks, slave engine. */
#include <string.h>
#include "leg_link.h"
#include "ragno_protocol.h"
#include "runner.h"

TEST(leg_cmd_round_trip)
{
	ll_cmd_t c = {RP_REFLEX_MODE_SWING, 1, 0, {500, 2500, 4095}}, d;
	uint8_t b[LL_SIZE];

	ll_pack_cmd(&c, b);
	CHECK(ll_unpack_cmd(b, &d));
	CHECK_EQ(d.mode, RP_REFLEX_MODE_SWING);
	CHECK_EQ(d.hold, 1);
	CHECK_EQ(d.relax, 0);
	CHECK_EQ(d.ref[0], 500);
	CHECK_EQ(d.ref[1], 2500);
	CHECK_EQ(d.ref[2], 4095);
}

TEST(leg_cmd_saturates_refs_beyond_12_bits)
{
	ll_cmd_t c = {0, 0, 1, {65535, 4096, 0}}, d;
	uint8_t b[LL_SIZE];

	ll_pack_cmd(&c, b);
	CHECK(ll_unpack_cmd(b, &d));
	CHECK_EQ(d.ref[0], 4095);	/* never wraps to a small pulse */
	CHECK_EQ(d.ref[1], 4095);
	CHECK_EQ(d.ref[2], 0);
	CHECK_EQ(d.relax, 1);
}

TEST(leg_reply_round_trip)
{
	ll_reply_t r = {LL_ST_FOOT | LL_ST_BLOCKED, {0, 1023, 517}}, s;
	uint8_t b[LL_SIZE];

	ll_pack_reply(&r, b);
	CHECK(ll_unpack_reply(b, &s));
	CHECK_EQ(s.status, LL_ST_FOOT | LL_ST_BLOCKED);
	CHECK_EQ(s.pot[0], 0);
	CHECK_EQ(s.pot[1], 1023);
	CHECK_EQ(s.pot[2], 517);
}

TEST(leg_transfers_reject_every_single_bit_flip)
{
	ll_cmd_t c = {RP_REFLEX_MODE_RELEASE, 0, 0, {1500, 1200, 1800}}, d;
	ll_reply_t r = {LL_ST_RELAXED, {100, 200, 300}}, s;
	uint8_t b[LL_SIZE], q[LL_SIZE];
	unsigned i, bit;

	ll_pack_cmd(&c, b);
	ll_pack_reply(&r, q);
	for (i = 0; i < LL_SIZE; i++)
		for (bit = 0; bit < 8; bit++) {
			b[i] ^= (uint8_t)(1u << bit);
			q[i] ^= (uint8_t)(1u << bit);
			CHECK(!ll_unpack_cmd(b, &d));
			CHECK(!ll_unpack_reply(q, &s));
			b[i] ^= (uint8_t)(1u << bit);
			q[i] ^= (uint8_t)(1u << bit);
		}
}

TEST(leg_dead_bus_patterns_are_rejected)
{
	uint8_t z[LL_SIZE], o[LL_SIZE];
	ll_cmd_t d;
	ll_reply_t s;

	memset(z, 0x00, sizeof(z));
	memset(o, 0xFF, sizeof(o));
	CHECK(!ll_unpack_cmd(z, &d));
	CHECK(!ll_unpack_cmd(o, &d));
	CHECK(!ll_unpack_reply(z, &s));
	CHECK(!ll_unpack_reply(o, &s));
}

TEST(leg_cmd_mode_3_is_rejected)
{
	ll_cmd_t c = {3, 0, 0, {1500, 1500, 1500}}, d;
	uint8_t b[LL_SIZE];

	ll_pack_cmd(&c, b);
	CHECK(!ll_unpack_cmd(b, &d));
}

TEST(leg_slave_engine_shifts_reply_and_marks_overlong)
{
	ll_slave_t s;
	uint8_t i, out[LL_SIZE];

	memset(&s, 0, sizeof(s));
	for (i = 0; i < LL_SIZE; i++)
		s.tx[0][i] = (uint8_t)(0xB0 + i);
	/* SPDR held tx[0] before the window; each byte loads the next. */
	for (i = 0; i < LL_SIZE; i++)
		out[i] = ll_slave_byte(&s, (uint8_t)(0x10 + i));
	for (i = 0; i + 1u < LL_SIZE; i++)
		CHECK_EQ(out[i], 0xB1 + i);
	CHECK_EQ(out[LL_SIZE - 1], 0xFF);
	CHECK_EQ(s.idx, LL_SIZE);
	CHECK_EQ(s.rx[0], 0x10);
	CHECK_EQ(s.rx[LL_SIZE - 1], 0x10 + LL_SIZE - 1);
	ll_slave_byte(&s, 0x99);
	CHECK_EQ(s.idx, LL_SIZE + 1);
	CHECK_EQ(s.rx[LL_SIZE - 1], 0x10 + LL_SIZE - 1);
}
