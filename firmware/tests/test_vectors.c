/* The firmware's C code against the shared vectors in tests/vectors/serial. */
#include <string.h>
#include "fake_legs.h"
#include "hal_host.h"
#include "master.h"
#include "ragno_protocol.h"
#include "rp_crc.h"
#include "rp_parser.h"
#include "runner.h"
#include "vectors.h"

#include "vectors.inc"

#define N_OF(a) (sizeof(a) / sizeof((a)[0]))

static const rp_field_t *field(uint8_t type, const char *name)
{
	unsigned i;

	for (i = 0; i < RP_NUM_FIELDS; i++)
		if (rp_fields[i].type == type &&
		    strcmp(rp_fields[i].name, name) == 0)
			return &rp_fields[i];
	return 0;
}

static uint8_t elem_size(uint8_t kind)
{
	return kind == RP_K_U16 || kind == RP_K_I16 ? 2 :
		kind == RP_K_U32 ? 4 : 1;
}

/* Writes one field of a vector into the payload; 0 when it is unknown,
 * of the wrong length or out of its range. */
static int put_field(uint8_t *pl, uint8_t type, const vec_field_t *vf)
{
	const rp_field_t *f = field(type, vf->name);
	unsigned i;
	uint8_t packed = 0;

	if (!f || vf->count != (f->count ? f->count : 1))
		return 0;
	for (i = 0; i < vf->count; i++) {
		int64_t v = vf->v[i];
		uint8_t *p = pl + f->offset + i * elem_size(f->kind);

		if (v < f->lo || v > f->hi)
			return 0;
		if (f->flags_mask && (v & ~(int64_t)f->flags_mask))
			return 0;
		switch (f->kind) {
		case RP_K_BITS:
			packed = (uint8_t)(packed | (v ? 1u << i : 0u));
			break;
		case RP_K_U8:
			*p = (uint8_t)v;
			break;
		case RP_K_U16:
		case RP_K_I16:
			rp_put_u16(p, (uint16_t)v);
			break;
		default:
			rp_put_u32(p, (uint32_t)v);
		}
	}
	if (f->kind == RP_K_BITS)
		pl[f->offset] = packed;
	return 1;
}

static int64_t get_elem(const uint8_t *pl, const rp_field_t *f, unsigned i)
{
	const uint8_t *p = pl + f->offset + i * elem_size(f->kind);

	switch (f->kind) {
	case RP_K_BITS:
		return (pl[f->offset] >> i) & 1;
	case RP_K_U8:
		return *p;
	case RP_K_U16:
		return rp_get_u16(p);
	case RP_K_I16:
		return rp_get_i16(p);
	default:
		return rp_get_u32(p);
	}
}

TEST(vectors_match_this_spec)
{
	CHECK_EQ(VEC_SCHEMA_CRC, RP_SCHEMA_CRC);
	CHECK(N_OF(vec_frames) >= 14);
}

TEST(vectors_encode_byte_for_byte)
{
	unsigned i, j;

	for (i = 0; i < N_OF(vec_frames); i++) {
		const vec_frame_t *v = &vec_frames[i];
		uint8_t buf[RP_MAX_FRAME];
		uint8_t size;

		memset(buf, 0xEE, sizeof(buf));
		for (j = 0; j < v->nfields; j++)
			CHECK(put_field(buf + RP_OFF_PAYLOAD, v->type,
					&v->fields[j]));
		size = rp_frame_seal(buf, v->type, v->seq);
		if (size != v->size || memcmp(buf, v->bytes, size) != 0)
			printf("  vector %s\n", v->name);
		CHECK_EQ(size, v->size);
		CHECK(memcmp(buf, v->bytes, size) == 0);
	}
}

TEST(vectors_decode_field_for_field)
{
	unsigned i, j, k;

	for (i = 0; i < N_OF(vec_frames); i++) {
		const vec_frame_t *v = &vec_frames[i];
		const uint8_t *f = 0;
		rp_parser_t p;

		rp_parser_init(&p);
		for (k = 0; k < v->size; k++) {
			const uint8_t *got;

			rp_parser_push(&p, v->bytes[k]);
			while ((got = rp_parser_next(&p)) != 0) {
				CHECK(f == 0);
				CHECK_EQ(k, v->size - 1u);
				f = got;
				for (j = 0; j < v->nfields; j++) {
					const vec_field_t *vf = &v->fields[j];
					const rp_field_t *fd =
						field(v->type, vf->name);
					unsigned e;

					CHECK(fd != 0);
					for (e = 0; e < vf->count; e++)
						CHECK_EQ(get_elem(f + 5, fd, e),
							 vf->v[e]);
				}
				CHECK_EQ(f[RP_OFF_TYPE], v->type);
				CHECK_EQ(f[RP_OFF_SEQ], v->seq);
				CHECK(memcmp(f, v->bytes, v->size) == 0);
			}
		}
		CHECK(f != 0);
		CHECK_EQ(p.frames_ok, 1);
	}
}

/* Feeds a stream byte at a time, draining after each byte (the parser's
 * contract); 1 when frames, counters and leftover match the vector. */
static int run_stream(const vec_stream_t *s)
{
	rp_parser_t p;
	unsigned i, n = 0;

	rp_parser_init(&p);
	for (i = 0; i < s->size; i++) {
		const uint8_t *f;

		rp_parser_push(&p, s->bytes[i]);
		while ((f = rp_parser_next(&p)) != 0) {
			uint8_t size = rp_frame_size(f);

			if (n >= s->nframes ||
			    size != rp_frame_size(s->frames[n]) ||
			    memcmp(f, s->frames[n], size) != 0)
				return 0;
			n++;
		}
	}
	return n == s->nframes && p.frames_ok == s->c.frames_ok &&
		p.crc_errors == s->c.crc_errors &&
		p.garbage_bytes == s->c.garbage_bytes &&
		p.length_errors == s->c.length_errors &&
		p.type_errors == s->c.type_errors && p.n == s->pending;
}

TEST(vectors_streams_resync_and_count_like_python)
{
	unsigned i;

	for (i = 0; i < N_OF(vec_streams); i++) {
		int ok = run_stream(&vec_streams[i]);

		if (ok != 1)
			printf("  stream %s\n", vec_streams[i].name);
		CHECK_EQ(ok, 1);
	}
}

/* The master NAKs every CRC-valid order with a bad field, and nothing of
 * it reaches a leg. */
TEST(vectors_rejected_orders_are_naked)
{
	unsigned i;
	static master_t m;

	for (i = 0; i < N_OF(vec_rejected); i++) {
		const vec_rejected_t *r = &vec_rejected[i];
		uint8_t out[64];
		size_t n;
		unsigned long spi_before;

		host_reset();
		fake_legs_init();
		master_init(&m);
		spi_before = host.spi_bytes;
		host_uart_feed(r->bytes, r->size);
		while (host.rx_pos < host.rx_len)
			master_poll(&m);
		n = host_uart_take(out, sizeof(out));
		if (n != RP_SIZE_NAK)
			printf("  rejected %s\n", r->name);
		CHECK_EQ(n, RP_SIZE_NAK);
		CHECK_EQ(out[RP_OFF_TYPE], RP_T_NAK);
		CHECK_EQ(out[RP_OFF_SEQ], r->bytes[RP_OFF_SEQ]);
		CHECK_EQ(out[RP_OFF_PAYLOAD + RP_NAK_ORDER_OFF], r->nak_order);
		CHECK_EQ(out[RP_OFF_PAYLOAD + RP_NAK_CODE_OFF], r->nak_code);
		CHECK_EQ(host.spi_bytes, spi_before);
		CHECK(!m.have_refs);
		CHECK_EQ(m.cfg.source, RP_CONFIG_SOURCE_DEFAULTS);
	}
}
