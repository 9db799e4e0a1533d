/* CRCs, the streaming parser's edge cases and frame sealing. */
#include <string.h>
#include "ragno_protocol.h"
#include "rp_crc.h"
#include "rp_parser.h"
#include "runner.h"

static const uint8_t check_input[] = "123456789";

TEST(crc16_is_ccitt_false)
{
	CHECK_EQ(rp_crc16(check_input, 9), RP_CRC_CHECK);
	CHECK_EQ(rp_crc16(check_input, 0), 0xFFFF);
}

TEST(crc8_is_i432_1)
{
	static const uint8_t zeros[5];

	CHECK_EQ(rp_crc8(check_input, 9), 0xA1);
	/* xorout: an all-zero transfer never carries a valid CRC of 0 */
	CHECK(rp_crc8(zeros, 5) != 0);
}

static unsigned feed(rp_parser_t *p, const uint8_t *b, unsigned n,
		     const uint8_t **last)
{
	unsigned i, frames = 0;
	const uint8_t *f;

	for (i = 0; i < n; i++) {
		rp_parser_push(p, b[i]);
		while ((f = rp_parser_next(p)) != 0) {
			frames++;
			if (last)
				*last = f;
		}
	}
	return frames;
}

TEST(seal_then_parse_every_type)
{
	uint8_t buf[RP_MAX_FRAME];
	unsigned t;
	rp_parser_t p;

	rp_parser_init(&p);
	for (t = 0; t < 256; t++) {
		int16_t len = rp_payload_len((uint8_t)t);
		const uint8_t *f = 0;
		uint8_t size;

		memset(buf, (int)t, sizeof(buf));
		size = rp_frame_seal(buf, (uint8_t)t, (uint8_t)(t * 7));
		if (len < 0) {
			CHECK_EQ(size, 0);
			continue;
		}
		CHECK_EQ(size, len + RP_OVERHEAD);
		CHECK_EQ(feed(&p, buf, size, &f), 1);
		CHECK(f != 0);
		CHECK(memcmp(f, buf, size) == 0);
	}
	CHECK_EQ(p.garbage_bytes, 0);
}

TEST(parser_keeps_buffer_bounded_on_contract_violation)
{
	rp_parser_t p;
	unsigned i;

	/* Pushing without draining must not overflow the buffer. */
	rp_parser_init(&p);
	for (i = 0; i < 1000; i++)
		rp_parser_push(&p, (uint8_t)(i & 1 ? RP_SYNC1 : RP_SYNC0));
	CHECK(p.n <= RP_MAX_FRAME);
}

TEST(parser_finds_frame_after_every_prefix_of_another)
{
	uint8_t a[RP_MAX_FRAME], b[RP_MAX_FRAME];
	uint8_t sa, sb, cut;

	memset(a + RP_OFF_PAYLOAD, 0x11, RP_LEN_CONFIG);
	sa = rp_frame_seal(a, RP_T_CONFIG, 1);
	b[RP_OFF_PAYLOAD] = 0x42;
	b[RP_OFF_PAYLOAD + 1] = 0x43;
	b[RP_OFF_PAYLOAD + 2] = 0x44;
	b[RP_OFF_PAYLOAD + 3] = 0x45;
	sb = rp_frame_seal(b, RP_T_PING, 2);
	for (cut = 0; cut < sa; cut++) {
		rp_parser_t p;
		const uint8_t *f = 0;
		unsigned got;

		rp_parser_init(&p);
		got = feed(&p, a, cut, 0);
		CHECK_EQ(got, 0);
		/* a truncated CONFIG, then PINGs until one is found */
		got = feed(&p, b, sb, &f);
		got += feed(&p, b, sb, &f);
		got += feed(&p, b, sb, &f);
		got += feed(&p, b, sb, &f);
		got += feed(&p, b, sb, &f);
		got += feed(&p, b, sb, &f);
		got += feed(&p, b, sb, &f);
		got += feed(&p, b, sb, &f);
		got += feed(&p, b, sb, &f);
		got += feed(&p, b, sb, &f);
		got += feed(&p, b, sb, &f);
		/* 11 PINGs = 121 bytes > the CONFIG's 117: every PING after
		 * the truncated frame's window, and those inside it on
		 * rescan, come out; none is lost. */
		CHECK_EQ(got, 11);
		CHECK(memcmp(f, b, sb) == 0);
	}
}

TEST(parser_single_bit_flips_never_pass)
{
	uint8_t a[RP_MAX_FRAME];
	uint8_t size, i, bit;

	for (i = 0; i < RP_LEN_SET_REFS; i++)
		a[RP_OFF_PAYLOAD + i] = (uint8_t)(i * 37 + 5);
	size = rp_frame_seal(a, RP_T_SET_REFS, 9);
	for (i = 0; i < size; i++)
		for (bit = 0; bit < 8; bit++) {
			rp_parser_t p;

			rp_parser_init(&p);
			a[i] ^= (uint8_t)(1u << bit);
			CHECK_EQ(feed(&p, a, size, 0), 0);
			a[i] ^= (uint8_t)(1u << bit);
		}
}
