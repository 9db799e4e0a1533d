/* Packing and checking of the 6-byte leg SPI transfers (layout: leg_link.h). */
#include "leg_link.h"
#include "rp_crc.h"

/* 12-bit reference field; out-of-range values saturate so a bad input can
 * never wrap into a small pulse. */
static uint16_t ref12(uint16_t v)
{
	return v > 0x0FFFu ? 0x0FFFu : v;
}

void ll_pack_cmd(const ll_cmd_t *c, uint8_t out[LL_SIZE])
{
	ll_fill_cmd(c, out);
	ll_seal(out);
}

void ll_fill_cmd(const ll_cmd_t *c, uint8_t out[LL_SIZE])
{
	uint16_t r0 = ref12(c->ref[0]), r1 = ref12(c->ref[1]);
	uint16_t r2 = ref12(c->ref[2]);
	uint8_t cmd = (uint8_t)(c->mode & LL_CMD_MODE_MASK);

	if (c->hold)
		cmd |= LL_CMD_HOLD;
	if (c->relax)
		cmd |= LL_CMD_RELAX;
	out[0] = (uint8_t)(cmd | (r0 >> 8) << 4);
	out[1] = (uint8_t)r0;
	out[2] = (uint8_t)r1;
	out[3] = (uint8_t)r2;
	out[4] = (uint8_t)((r1 >> 8) | (r2 >> 8) << 4);
}

uint8_t ll_unpack_cmd(const uint8_t in[LL_SIZE], ll_cmd_t *c)
{
	if (rp_crc8(in, LL_PAYLOAD) != in[5])
		return 0;
	if ((in[0] & LL_CMD_MODE_MASK) == LL_CMD_MODE_MASK)
		return 0;
	c->mode = in[0] & LL_CMD_MODE_MASK;
	c->hold = (in[0] & LL_CMD_HOLD) != 0;
	c->relax = (in[0] & LL_CMD_RELAX) != 0;
	c->ref[0] = (uint16_t)((in[0] >> 4) << 8 | in[1]);
	c->ref[1] = (uint16_t)((in[4] & 0x0F) << 8 | in[2]);
	c->ref[2] = (uint16_t)((in[4] >> 4) << 8 | in[3]);
	return 1;
}

void ll_pack_reply(const ll_reply_t *r, uint8_t out[LL_SIZE])
{
	uint16_t p0 = r->pot[0] & 0x3FFu, p1 = r->pot[1] & 0x3FFu;
	uint16_t p2 = r->pot[2] & 0x3FFu;

	out[0] = r->status & LL_ST_MASK;
	out[1] = (uint8_t)p0;
	out[2] = (uint8_t)p1;
	out[3] = (uint8_t)p2;
	out[4] = (uint8_t)((p0 >> 8) | (p1 >> 8) << 2 | (p2 >> 8) << 4);
	out[5] = rp_crc8(out, LL_PAYLOAD);
}

uint8_t ll_check_reply(const uint8_t in[LL_SIZE])
{
	return rp_crc8(in, LL_PAYLOAD) == in[5] &&
		!(in[0] & (uint8_t)~LL_ST_MASK) && !(in[4] & 0xC0u);
}

void ll_read_reply(const uint8_t in[LL_SIZE], ll_reply_t *r)
{
	r->status = in[0];
	r->pot[0] = (uint16_t)((in[4] & 0x03u) << 8 | in[1]);
	r->pot[1] = (uint16_t)((in[4] >> 2 & 0x03u) << 8 | in[2]);
	r->pot[2] = (uint16_t)((in[4] >> 4 & 0x03u) << 8 | in[3]);
}

uint8_t ll_unpack_reply(const uint8_t in[LL_SIZE], ll_reply_t *r)
{
	if (!ll_check_reply(in))
		return 0;
	ll_read_reply(in, r);
	return 1;
}
